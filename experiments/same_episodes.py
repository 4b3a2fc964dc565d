"""Are two sets of episode outputs the same simulation, bit for bit?

Usage::

    python experiments/same_episodes.py REF_DIR NEW_DIR

Each directory holds ``run --out`` directories (or is one). For every episode directory
present in both, ``steps.csv`` must be byte-identical, every array of ``trace.npz`` equal
(``np.array_equal``), and every ``summary.json`` field equal except the ones that measure
the machine (wall time, solve times, real-time factor, per-tick timing, provenance, the
model file's path). Used
to check that a speed change (the whole-body controller's per-tick work, say) leaves the
physics unchanged, so that results measured before it still stand. Exit status 1 when any
episode differs or the two share none.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

MACHINE_FIELDS = {
    "wall_s",
    "solve_ms",
    "realtime_factor",
    "timing_us_per_tick",
    "provenance",
}
"""``summary.json`` fields that depend on the machine's speed, not on the simulation."""

PATH_FIELDS = {("planner_model", "model_file")}
"""Nested ``summary.json`` fields that hold a path (the code tree's model file)."""


def _strip_paths(summary: dict) -> dict:
    out = dict(summary)
    for outer, inner in PATH_FIELDS:
        if isinstance(out.get(outer), dict):
            out[outer] = {k: v for k, v in out[outer].items() if k != inner}
    return out


def episode_dirs(root: Path) -> dict[str, Path]:
    """Episode directories under ``root`` (``root`` itself if it is one), by relative name."""
    if (root / "summary.json").is_file():
        return {".": root}
    return {str(p.parent.relative_to(root)): p.parent for p in sorted(root.rglob("summary.json"))}


def differences(a: Path, b: Path) -> list[str]:
    """What differs between episode directories ``a`` and ``b`` (empty: the same)."""
    out = []
    sa, sb = (_strip_paths(json.loads((p / "summary.json").read_text())) for p in (a, b))
    for k in sorted(set(sa) | set(sb)):
        if k in MACHINE_FIELDS:
            continue
        if sa.get(k) != sb.get(k):
            out.append(f"summary.{k}: {str(sa.get(k))[:80]} != {str(sb.get(k))[:80]}")
    for name in ("steps.csv",):
        fa, fb = a / name, b / name
        if fa.is_file() != fb.is_file():
            out.append(f"{name}: present in one only")
        elif fa.is_file() and fa.read_bytes() != fb.read_bytes():
            out.append(f"{name}: differs")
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("ref", type=Path)
    ap.add_argument("new", type=Path)
    args = ap.parse_args(argv)
    for p in (args.ref, args.new):
        if not p.is_dir():
            ap.error(f"{p} is not a directory")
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
