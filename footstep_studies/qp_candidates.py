"""The ALIP-QP tuning protocol's objective for candidates run by hand on any courses.

Usage::

    python -m footstep_studies.qp_candidates DIR_OR_CSV [...] [--by-course]

Reads the ``episodes.csv`` of one or more ``footstep-opt sweep --planner qp --qp-weights
A,B,...`` runs and scores each candidate (``--qp-weights`` / ``--qp-target``) as ``footstep-opt
tune`` does (:func:`footstep_opt.experiments.tune.score`: episodes completed, mean fraction
of stones reached, mean RMSE of the completed ones), best first by the protocol's rank.
``--by-course`` adds one line per candidate and course. Used to check the protocol's
selection on tuning-type courses beyond its own confirmation set: the check that led to
the tuning set's sideways courses (docs/baseline.md, "Tuning protocol").
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

from footstep_opt.experiments.sweep import completed
from footstep_opt.experiments.sweep import read_rows as sweep_rows
from footstep_opt.experiments.tune import rank_key, score


def read_rows(paths: list[Path]) -> list[dict]:
    """Rows of every ``episodes.csv`` given (a file or a sweep directory holding one)."""
    rows = []
    for p in paths:
        f = p / "episodes.csv" if p.is_dir() else p
        if not f.is_file():
            raise SystemExit(f"{p}: no episodes.csv")
        rows += [r for r in sweep_rows(f) if r.get("planner") == "qp"]
    return rows


def course(r: dict) -> str:
    """A course's label: the profile with its L, W or seed."""
    if r["profile"] in ("II", "III", "IV"):
        return f"{r['profile']} seed {r['seed']}"
    parts = [r["profile"]]
    parts += [f"{k}={r[k + '_m']}" for k in ("L", "W") if r.get(k + "_m")]
    return " ".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("paths", nargs="+", type=Path)
    ap.add_argument("--by-course", action="store_true")
    args = ap.parse_args(argv)
    rows = read_rows(args.paths)
    if not rows:
        ap.error("no ALIP-QP episodes in the files given")
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups[f"{r['qp_weights'] or 'tuned'} / {r['qp_target'] or 'default'}"].append(r)
    scored = sorted(((rank_key(score(g)), k, score(g)) for k, g in groups.items()))
    print("| candidate | episodes | completed | stones reached (mean) | RMSE of completed (m) |")
    print("|---|---|---|---|---|")
    for _, k, sc in scored:
        rmse = sc["rmse_completed_mean_m"]
        print(
            f"| {k} | {sc['episodes']} | {sc['completed']} | {sc['progress_mean']:.3f} | "
            f"{'-' if rmse is None else f'{rmse:.4f}'} |"
        )
    if args.by_course:
        print("\n| candidate | course | completed | stones | failure |")
        print("|---|---|---|---|---|")
        for _, k, _ in scored:
            for r in sorted(groups[k], key=course):
                fail = r.get("failure_reason") or ""
                if fail:
                    fail = f"step {r['failure_step']}: {fail}".replace("|", "/")[:60]
                print(
                    f"| {k} | {course(r)} | {completed(r)} | "
                    f"{r['steps_completed']}/{r['steps_total']} | {fail} |"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
