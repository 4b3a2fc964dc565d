"""Output folders and files, checked before any work.

Every command that writes checks its ``--out`` (or ``--json``) before it computes
anything (:func:`check_outputs`, called by :func:`footstep_opt.cli.main`):

* the path must be a folder (a file) that can be created and written: a file where a
  folder is expected, a folder under a file, or a folder that refuses a new file (read-only,
  no space) is one error line, exit status 2;
* a file that the command would write and that already exists must be one that
  footstep-opt wrote (recognised by its content: a JSON document with the keys this tool
  writes, a CSV file with this tool's header, a PNG/PDF/MP4 by its signature, a Markdown
  table by its first line). A file of that name that footstep-opt did not write (an
  ``episodes.csv`` with the header ``a,b``, a ``summary.json`` that is not a run's) is
  refused, with the folder left untouched. Other files in the folder are never read,
  written or removed. An empty file holds nothing to lose and is accepted. So a sweep
  folder this tool wrote resumes as before.
"""

from __future__ import annotations

import argparse
import csv
import errno
import json
import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

from footstep_opt.cli.errors import UserError

_MAX_SNIFF = 1 << 16  # bytes read of an existing file to recognise it


def _head(path: Path, n: int = _MAX_SNIFF) -> bytes:
    with path.open("rb") as fh:
        return fh.read(n)


def _json_with(*keys: str) -> Callable[[Path], bool]:
    """A JSON object holding every one of ``keys``."""

    def ok(path: Path) -> bool:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            return False
        return isinstance(doc, dict) and all(k in doc for k in keys)

    return ok


def _csv_with(*columns: str) -> Callable[[Path], bool]:
    """A CSV file whose header holds every one of ``columns``."""

    def ok(path: Path) -> bool:
        try:
            first = _head(path).decode("utf-8").splitlines()[:1]
        except (OSError, UnicodeDecodeError):
            return False
        header = next(csv.reader(first), []) if first else []
        return all(c in header for c in columns)

    return ok


def _starts(*prefixes: bytes, at: int = 0) -> Callable[[Path], bool]:
    def ok(path: Path) -> bool:
        try:
            head = _head(path, 64)
        except OSError:
            return False
        return any(head[at:].startswith(p) for p in prefixes)

    return ok


def _npz(path: Path) -> bool:
    return _starts(b"PK")(path)


def _first_line(pattern: str) -> Callable[[Path], bool]:
    """A text file whose first line matches ``pattern`` (a regular expression)."""
    rx = re.compile(pattern)

    def ok(path: Path) -> bool:
        try:
            first = _head(path, 4096).decode("utf-8", "replace").splitlines()[:1]
        except OSError:
            return False
        return bool(first) and rx.match(first[0]) is not None

    return ok


_PNG = _starts(b"\x89PNG")
_PDF = _starts(b"%PDF")
_MP4 = _starts(b"ftyp", at=4)
_TABLE = _starts(b"| ")

FIGURES = ("footprints", "timing", "tracking", "push", "success", "rmse")
"""Figure names the commands write (``NAME.png`` and ``NAME.pdf``)."""

RECOGNISE: dict[str, Callable[[Path], bool]] = {
    "summary.json": _json_with("sim", "completed"),
    "steps.csv": _csv_with("step", "stone_x", "touchdown_x"),
    "trace.npz": _npz,
    "episode.mp4": _MP4,
    "mpc.mp4": _MP4,
    "episodes.csv": _csv_with("sim", "profile", "planner", "backend", "seed"),
    "aggregate.json": _json_with("groups"),
    "aggregate.md": _TABLE,
    "bench.json": _json_with("instances", "horizon"),
    "bench.txt": _first_line(r"\d+ instances, N = "),
    "certify.json": _json_with("instances", "horizon"),
    "certify.txt": _first_line(r"\d+ instances \(seed "),
    "instances.csv": _csv_with("instance"),
    "viability.csv": _csv_with("seed", "viable"),
    "viability.json": _json_with("profile", "seeds"),
    "compare.md": _starts(b"rom, ", b"mujoco, "),
    "trials.csv": _csv_with("planner", "trial"),
    "study.json": _json_with("command"),
    "spec.json": _json_with("sim", "profile", "planner", "backend"),
    "calls.csv": _csv_with("step", "t"),
    "shard.json": _json_with("shard", "shards", "sweep_id"),
    "recover.csv": _csv_with("sim", "profile", "planner", "backend", "seed"),
    "recover.json": _json_with("from", "groups"),
    "bench_instances.csv": _csv_with("instance", "backend"),
    "episodes.parquet": _starts(b"PAR1"),
    **{f"{f}.png": _PNG for f in FIGURES},
    **{f"{f}.pdf": _PDF for f in FIGURES},
}
"""How an existing output file is recognised as one footstep-opt wrote, by file name."""

RUN_FILES = ("summary.json", "steps.csv", "spec.json", "calls.csv", "trace.npz", "episode.mp4")
RUN_FILES += tuple(
    f"{f}.{e}" for f in ("footprints", "timing", "tracking", "push") for e in ("png", "pdf")
)
WRITES: dict[str, tuple[str, ...]] = {
    "run": RUN_FILES,
    "sweep": ("episodes.csv", "episodes.parquet", "aggregate.json", "aggregate.md", "shard.json"),
    "merge": ("episodes.csv", "episodes.parquet", "aggregate.json", "aggregate.md"),
    "recover": ("recover.csv", "recover.json"),
    "bench": ("bench.json", "bench.txt", "bench_instances.csv"),
    "certify": ("certify.json", "certify.txt", "instances.csv"),
    "viability": ("viability.csv", "viability.json"),
    "plot": tuple(f"{f}.{e}" for f in FIGURES for e in ("png", "pdf")),
    "compare": ("compare.md", "trials.csv", "mpc.mp4")
    + tuple(f"{f}.{e}" for f in ("footprints", "timing") for e in ("png", "pdf")),
}
"""The files each command writes into its ``--out`` folder (``compare`` also writes the
run folders ``mpc/`` and ``qp/``)."""

SUBFOLDERS: dict[str, dict[str, str]] = {"compare": {"mpc": "run", "qp": "run"}}
"""Run folders a command writes inside its ``--out`` (name -> the files of which command)."""

OUT_FOLDER_COMMANDS = (*WRITES, "paper", "tune", "report")
"""Commands whose ``--out`` is a folder."""


def _writable_folder(path: Path, option: str) -> None:
    """``path`` is, or can be made, a folder that takes a new file. Nothing is created: a
    new folder is judged by its nearest existing ancestor, which must take a new file."""
    given = path
    path = Path(os.path.abspath(path))
    try:
        os.stat(path)  # a name too long, a loop of links: one line, not a traceback
    except FileNotFoundError:
        pass
    except OSError as exc:
        if exc.errno != errno.ENOTDIR:
            raise UserError(f"{option}: {given} cannot be used ({exc.strerror or exc})") from None
    if path.exists() and not path.is_dir():
        raise UserError(f"{option}: {given} is a file, not a folder")
    parent = path
    while not parent.exists() and parent.parent != parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"{option}: {parent} is a file, so {given} cannot be a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".footstep-opt-probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError(f"{option}: {given} cannot be written ({exc.strerror or exc})") from None


def foreign_files(folder: Path, command: str) -> list[Path]:
    """The files of ``folder`` that ``command`` would write but footstep-opt did not write
    (:data:`RECOGNISE`); empty files are not counted."""
    out = []
    for name in WRITES.get(command, ()):
        p = folder / name
        if p.is_dir():
            out.append(p)
        elif p.is_file() and p.stat().st_size > 0 and not RECOGNISE[name](p):
            out.append(p)
    for sub, kind in SUBFOLDERS.get(command, {}).items():
        d = folder / sub
        if d.exists() and not d.is_dir():
            out.append(d)
        elif d.is_dir():
            out += foreign_files(d, kind)
    return out


def check_folder(path: str | Path, command: str, option: str = "--out") -> Path:
    """Check the output folder of ``command`` (module docstring); returns it as a Path."""
    p = Path(path)
    if str(path) == "":
        raise UserError(f"{option}: empty path")
    _writable_folder(p, option)
    bad = foreign_files(p, command)
    if bad:
        names = ", ".join(str(b.relative_to(p)) for b in bad[:3]) + (" ..." if len(bad) > 3 else "")
        raise UserError(
            f"{option}: {p} holds files footstep-opt did not write ({names}); they are left "
            "untouched: move them or choose another folder"
        )
    return p


def check_file(path: str | Path, option: str, recognise: Callable[[Path], bool] | None) -> None:
    """Check an output file: not a folder, its folder writable, and when it exists and
    ``recognise`` is given, recognised as one footstep-opt wrote."""
    p = Path(path)
    if str(path) == "":
        raise UserError(f"{option}: empty path")
    if p.is_dir():
        raise UserError(f"{option}: {p} is a folder, not a file")
    _writable_folder(p.parent if str(p.parent) else Path("."), option)
    if p.is_file() and p.stat().st_size > 0 and recognise is not None and not recognise(p):
        raise UserError(
            f"{option}: {p} exists and footstep-opt did not write it; it is left untouched: "
            "move it or choose another file"
        )


SOLUTION = _json_with("backend", "status")


def check_outputs(args: argparse.Namespace) -> None:
    """Check the output paths of a parsed command line before the command runs."""
    cmd = getattr(args, "command", None)
    if cmd == "solve":
        if args.json != "-":
            check_file(args.json, "--json", SOLUTION)
    elif cmd == "calibrate":
        check_file(args.out, "--out", None)
    elif cmd == "compare-runs":
        if args.out is not None:
            check_file(args.out, "--out", None)
    elif cmd in OUT_FOLDER_COMMANDS:
        check_folder(args.out, cmd)
