"""Are two sets of episode outputs the same simulation, bit for bit?

Usage::

    python -m footstep_studies.same_episodes REF NEW

``REF`` and ``NEW`` are two ``run --out`` directories, two directories of them, or two
sweep ``episodes.csv`` files (or sweep directories holding one).

- ``run`` outputs: for every episode directory present in both, ``steps.csv`` must be
  byte-identical, every array of ``trace.npz`` equal (``np.array_equal``) and every
  ``summary.json`` field equal;
- sweep outputs: the episodes are matched by their spec columns and ``trial``
  (docs/loops.md#trials; empty or 0: trial 0; files of either ``episodes.csv`` layout,
  docs/outputs.md); every episode of
  ``NEW`` must be in ``REF`` (``NEW`` may be a subset: a few seeds re-run) with every
  column equal.

Fields that measure the machine are left out (wall time, solve times, real-time factor,
per-tick timing, provenance) and so is the model file's path. Used to check that a speed
change (the whole-body controller's per-tick work, say) leaves the physics unchanged, so
that the results measured before it still stand. Exit status 1 when any episode differs
or the two share none. The check of docs/reproducing.md (the same inputs give the same
episodes).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from footstep_opt.experiments.episode_table import PROVENANCE_PATHS
from footstep_opt.experiments.sweep import _row_key, read_rows

MACHINE_FIELDS = {
    "wall_s",
    "solve_ms",
    "solve_ms_median",
    "solve_ms_p99",
    "solve_ms_max",
    "realtime_factor",
    "timing_us_per_tick",
    "provenance",
    *PROVENANCE_PATHS,
    "planner_model_file",
}
"""Fields (``summary.json`` keys, ``episodes.csv`` columns) that depend on the machine's
speed, not on the simulation."""

DEFAULTED_FIELDS = {"trial": (None, "", 0, "0")}
"""Fields added with a default: outputs written before them, which lack the field, hold
the default (trial 0 is the unperturbed episode)."""

PATH_FIELDS = {("planner_model", "model_file")}
"""Nested fields that hold a path (the code tree's model file)."""


def _strip_paths(record: dict) -> dict:
    out = dict(record)
    for outer, inner in PATH_FIELDS:
        value = out.get(outer)
        if isinstance(value, str) and value.startswith("{"):
            value = json.loads(value)  # a JSON column of episodes.csv
        if isinstance(value, dict):
            out[outer] = {k: v for k, v in value.items() if k != inner}
    return out


def _differ(k: str, x: object, y: object) -> bool:
    if k in DEFAULTED_FIELDS and x in DEFAULTED_FIELDS[k] and y in DEFAULTED_FIELDS[k]:
        return False
    return x != y


def _field_diffs(a: dict, b: dict, prefix: str) -> list[str]:
    a, b = _strip_paths(a), _strip_paths(b)
    return [
        f"{prefix}{k}: {str(a.get(k))[:80]} != {str(b.get(k))[:80]}"
        for k in sorted(set(a) | set(b))
        if k not in MACHINE_FIELDS and _differ(k, a.get(k), b.get(k))
    ]


def episode_dirs(root: Path) -> dict[str, Path]:
    """Episode directories under ``root`` (``root`` itself if it is one), by relative name."""
    if (root / "summary.json").is_file():
        return {".": root}
    return {str(p.parent.relative_to(root)): p.parent for p in sorted(root.rglob("summary.json"))}


def differences(a: Path, b: Path) -> list[str]:
    """What differs between episode directories ``a`` and ``b`` (empty: the same)."""
    sa, sb = (json.loads((p / "summary.json").read_text()) for p in (a, b))
    out = _field_diffs(sa, sb, "summary.")
    fa, fb = a / "steps.csv", b / "steps.csv"
    if fa.is_file() != fb.is_file():
        out.append("steps.csv: present in one only")
    elif fa.is_file() and fa.read_bytes() != fb.read_bytes():
        out.append("steps.csv: differs")
    ta, tb = a / "trace.npz", b / "trace.npz"
    if ta.is_file() and tb.is_file():
        with np.load(ta) as za, np.load(tb) as zb:
            for k in sorted(set(za.files) | set(zb.files)):
                if k not in za.files or k not in zb.files:
                    out.append(f"trace.{k}: present in one only")
                elif not np.array_equal(za[k], zb[k]):
                    out.append(f"trace.{k}: differs")
    elif ta.is_file() != tb.is_file():
        out.append("trace.npz: present in one only")
    return out


def _episodes_csv(p: Path) -> Path | None:
    if p.is_file() and p.name.endswith(".csv"):
        return p
    if (p / "episodes.csv").is_file():
        return p / "episodes.csv"
    return None


def _rows(p: Path) -> dict[tuple, dict]:
    """The rows of an ``episodes.csv`` (either layout) by their episode key."""
    return {_row_key(r): r for r in read_rows(p)}


def compare_sweeps(ref: Path, new: Path) -> int:
    """Compare two sweeps' ``episodes.csv``; the number of episodes that differ."""
    ra, rb = _rows(ref), _rows(new)
    bad = 0
    missing = [k for k in rb if k not in ra]
    for key, row in rb.items():
        if key not in ra:
            continue
        diff = _field_diffs(ra[key], row, "")
        spec = {k: v for k, v in key if v and k != "sim"}
        name = " ".join(f"{k}={v}" for k, v in spec.items())
        print(f"{name}: {'same' if not diff else 'DIFFERS'}")
        for line in diff[:10]:
            print(f"    {line}")
        bad += bool(diff)
    n = len(rb) - len(missing)
    if missing:
        print(f"{len(missing)} episode(s) of {new} are not in {ref}")
    print(f"{n - bad}/{n} the same")
    return bad + len(missing) if n else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("ref", type=Path)
    ap.add_argument("new", type=Path)
    args = ap.parse_args(argv)
    for p in (args.ref, args.new):
        if not p.exists():
            ap.error(f"{p} does not exist")
    ca, cb = _episodes_csv(args.ref), _episodes_csv(args.new)
    if ca is not None and cb is not None:
        return 1 if compare_sweeps(ca, cb) else 0
    ra, rb = episode_dirs(args.ref), episode_dirs(args.new)
    common = sorted(set(ra) & set(rb))
    if not common:
        print("no episode in both", file=sys.stderr)
        return 1
    bad = 0
    for name in common:
        diff = differences(ra[name], rb[name])
        print(f"{name}: {'same' if not diff else 'DIFFERS'}")
        for line in diff[:10]:
            print(f"    {line}")
        bad += bool(diff)
    only = sorted(set(ra) ^ set(rb))
    if only:
        print(f"in one only: {', '.join(only)}")
    print(f"{len(common) - bad}/{len(common)} the same")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
