#!/usr/bin/env python3
"""Set up and run footstep_opt from a fresh clone, with nothing installed by hand.

Usage::

    python3 dev.py compare [OPTIONS]   # the main job: footstep-opt compare (MuJoCo, MPC vs QP)
    python3 dev.py test [PYTEST ARGS]  # the tests: python -m pytest -q -n auto --dist loadgroup
    python3 dev.py docs                # build the docs site: mkdocs build --strict
    python3 dev.py shell               # print the environment's activate command
    python3 dev.py run ARGS...         # any footstep-opt command in the environment

Each command creates or reuses the pinned virtual environment ``.venv`` beside this file
(``python -m venv`` and ``pip install -c constraints.txt -e ".[all]"``; set
``FOOTSTEP_OPT_VENV`` to put it elsewhere). The environment is rebuilt only when
``pyproject.toml`` or ``constraints.txt`` changed since it was installed. Only the
Python standard library is used here, so any Python 3.11 or newer runs it.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = Path(os.environ.get("FOOTSTEP_OPT_VENV", ROOT / ".venv"))
STAMP = "footstep-opt-install.txt"
"""Records the fingerprint of the install and its extras, inside the environment."""


def _python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _fingerprint() -> str:
    h = hashlib.sha256()
    for name in ("pyproject.toml", "constraints.txt"):
        h.update((ROOT / name).read_bytes())
    return h.hexdigest()


def ensure_env(*extras: str) -> Path:
    """The environment's Python, after creating or updating ``VENV`` if needed.

    ``extras`` are the pyproject extras the command needs (``all`` always); the install is
    redone only when the project files changed or an extra is missing.
    """
    if sys.version_info < (3, 11):  # noqa: UP036 (dev.py may be run by any python3)
        sys.exit(f"dev.py: footstep_opt needs Python 3.11 or newer, not {sys.version.split()[0]}")
    stamp = VENV / STAMP
    want = _fingerprint()
    have = stamp.read_text().split() if stamp.exists() else []
    need = {"all", *extras}
    if have[:1] == [want] and need <= set(have[1:]) and _python().exists():
        return _python()
    if have[:1] == [want]:
        need |= set(have[1:])
    extras_arg = ",".join(sorted(need))
    if not _python().exists():
        print(f"dev.py: creating the virtual environment {VENV}", file=sys.stderr)
        venv.EnvBuilder(with_pip=True).create(VENV)
    print(f"dev.py: installing footstep_opt[{extras_arg}] pinned by constraints.txt",
          file=sys.stderr)  # fmt: skip
    pip = [str(_python()), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    subprocess.run([*pip, "--upgrade", "pip"], check=True)
    subprocess.run([*pip, "-c", str(ROOT / "constraints.txt"), "-e", f"{ROOT}[{extras_arg}]"],
                   check=True)  # fmt: skip
    stamp.write_text(" ".join([want, *sorted(need)]) + "\n")
    return _python()


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display
    if cmd == "compare":
        py = ensure_env()
        if "--out" not in rest:
            rest = [*rest, "--out", "runs/compare"]
        args = [str(py), "-m", "footstep_opt.cli", "compare", *rest]
    elif cmd == "test":
        py = ensure_env()
        args = [str(py), "-m", "pytest", "-q", "-n", "auto", "--dist", "loadgroup", *rest]
    elif cmd == "docs":
        py = ensure_env("docs")
        args = [str(py), "-m", "mkdocs", "build", "--strict", *rest]
    elif cmd == "run":
        py = ensure_env()
        args = [str(py), "-m", "footstep_opt.cli", *rest]
    elif cmd == "shell":
        ensure_env()
        print(f"source {VENV / 'bin' / 'activate'}")
        return 0
    else:
        print(f"dev.py: unknown command {cmd!r}; use compare, test, docs, run or shell",
              file=sys.stderr)  # fmt: skip
        return 2
    return subprocess.run(args, cwd=ROOT, env=env).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
