"""``provenance``: the code and stack behind a result, in ``summary.json`` and
``aggregate.json``."""

import json
import platform
import re
import subprocess
from importlib import metadata
from pathlib import Path

import pytest

import footstep_opt
from footstep_opt.provenance import PACKAGES, provenance


def test_provenance_names_the_installed_stack() -> None:
    p = provenance()
    assert p["footstep_opt"] == footstep_opt.__version__
    assert p["python"] == platform.python_version()
    for name in PACKAGES:
        try:
            want = metadata.version(name)
        except metadata.PackageNotFoundError:
            want = None
        assert p["packages"][name] == want
    # the core dependencies are installed, so their versions are known
    assert all(p["packages"][n] for n in ("numpy", "casadi", "osqp", "mujoco"))


def test_provenance_gives_the_checkout_commit() -> None:
    root = Path(footstep_opt.__file__).resolve().parent.parent
    p = provenance()
    if not (root / ".git").exists():  # an installed copy: no commit to name
        assert p["git_commit"] is None and p["git_dirty"] is None
        return
    head = subprocess.run(
        ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert re.fullmatch(r"[0-9a-f]{40}", p["git_commit"])
    assert p["git_commit"] == head
    assert isinstance(p["git_dirty"], bool)


@pytest.mark.closed_loop
def test_run_and_sweep_files_carry_it(tmp_path: Path) -> None:
    from footstep_opt.cli import main

    run = tmp_path / "run"
    main(["run", "--sim", "rom", "--profile", "II", "--seed", "0", "--out", str(run)])
    s = json.loads((run / "summary.json").read_text())
    assert s["provenance"] == json.loads(json.dumps(provenance()))
    sweep = tmp_path / "sweep"
    main(["sweep", "--sim", "rom", "--profile", "II", "--seeds", "0:1", "--out", str(sweep)])
    agg = json.loads((sweep / "aggregate.json").read_text())
    assert agg["provenance"]["packages"] == provenance()["packages"]


def test_provenance_names_the_cpu_and_the_blas_kernel(monkeypatch) -> None:
    from footstep_opt.provenance import blas, cpu_model

    p = provenance()
    assert p["cpu_model"] == cpu_model() and p["cpu_model"]
    assert p["blas"]["library"]  # numpy's BLAS, found by threadpoolctl
    assert p["blas"]["openblas_coretype"] is None or isinstance(p["blas"]["openblas_coretype"], str)
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    assert blas()["openblas_coretype"] == "Haswell"
