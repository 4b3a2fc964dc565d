"""Do a sweep's perturbed trials keep the outcome of trial 0? The check that the trials'
initial-state offsets (docs/loops.md#trials) do not change the task.

Usage::

    footstep-opt sweep --sim rom --profile II --planner mpc,qp --seeds 1000:1020 \\
        --trials 5 --out runs/trials_II
    python -m footstep_studies.trial_agreement runs/trials_II

For every (planner, backend, profile case, options, seed) of the sweep's ``episodes.csv``
with trial 0 and trials ``t > 0``: how many trials have trial 0's outcome (completed or
not), the same failure step (or none), a failure step within one stone of it, and how
many seeds have every trial agree. Feeds docs/results.md (Trials) and docs/loops.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from footstep_opt.experiments.report_kinds import trial_agreement
from footstep_opt.experiments.sweep import read_rows

agreement = trial_agreement
"""Per planner label: ``trials`` (t > 0), ``same_outcome``, ``same_step``,
``step_within_1``, ``seeds``, ``seeds_all_agree``
(:func:`footstep_opt.experiments.report_kinds.trial_agreement`, which ``footstep-opt report``
tabulates for every sweep study with trials)."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="a sweep directory (or its episodes.csv)")
    args = ap.parse_args(argv)
    p = Path(args.sweep)
    p = p / "episodes.csv" if p.is_dir() else p
    rows = read_rows(p)
    res = agreement(rows)
    if not res:
        print(f"{p}: no episode with trial 0 and further trials")
        return 1
    for label, c in res.items():
        n = c["trials"]
        print(
            f"{label}: {n} trials t > 0 of {c['seeds']} episodes: outcome of trial 0 "
            f"{c['same_outcome']}/{n} ({c['same_outcome'] / n:.0%}), same failure step "
            f"{c['same_step']}/{n}, failure step within 1 {c['step_within_1']}/{n}; "
            f"episodes whose trials all agree {c['seeds_all_agree']}/{c['seeds']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
