"""Which code and software stack produced a result: ``summary.json`` and ``aggregate.json``
carry it under ``"provenance"``.

Outcomes of the MuJoCo loop are deterministic on one machine, but a pushed episode's can
differ between machines (the same tuning-set command has counted one pushed episode more
on one machine than on another, docs/reproducing.md), so a number is reproducible only
together with the stack it was measured on.
"""

from __future__ import annotations

import os
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import footstep_opt

PACKAGES = ("numpy", "scipy", "casadi", "osqp", "clarabel", "mujoco", "cvxpy", "qpsolvers")
"""The libraries whose versions are recorded (None when not installed)."""


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            timeout=5.0,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def cpu_model() -> str | None:
    """The CPU's name: ``model name`` of ``/proc/cpuinfo`` (Linux), else
    ``platform.processor()`` (None when neither says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or None


def blas() -> dict[str, Any]:
    """The BLAS that numpy calls: ``library`` (threadpoolctl's ``internal_api``, e.g.
    ``openblas``), ``version``, ``architecture`` (the core type OpenBLAS chose, e.g.
    ``Haswell``), ``threads`` and ``openblas_coretype`` (the ``OPENBLAS_CORETYPE``
    environment variable that forces the core type, None when unset). The kernel changes
    the rounding of the 1 kHz loop (docs/reproducing.md), so runs are comparable file by
    file only on the same one."""
    import numpy  # noqa: F401 - loads numpy's BLAS, which threadpoolctl then finds

    out: dict[str, Any] = {
        "library": None,
        "version": None,
        "architecture": None,
        "threads": None,
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
    }
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return out
    libs = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    if libs:  # numpy's own when scipy brings a second one
        first = next((i for i in libs if "numpy" in str(i.get("filepath"))), libs[0])
        out.update(
            library=first.get("internal_api"),
            version=first.get("version"),
            architecture=first.get("architecture"),
            threads=first.get("num_threads"),
        )
    return out


@lru_cache(maxsize=1)
def provenance() -> dict[str, Any]:
    """The package version, the git commit of its source tree (when it runs from a git
    checkout, as an editable install does; else None), whether tracked files differ from
    that commit, the Python version, the platform, the CPU model (:func:`cpu_model`), the
    BLAS in use (:func:`blas`) and the versions of :data:`PACKAGES`.

    Computed once per process (the git calls cost a few ms).
    """
    root = Path(footstep_opt.__file__).resolve().parent.parent
    commit = dirty = None
    if (root / ".git").exists():
        commit = _git(root, "rev-parse", "HEAD") or None
        status = _git(root, "status", "--porcelain", "--untracked-files=no")
        dirty = None if status is None else bool(status)
    return {
        "footstep_opt": footstep_opt.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "blas": blas(),
        "packages": {name: _version(name) for name in PACKAGES},
    }
