"""The planner's swing-reach bound (``PlannerOptions.swing_reach_acc``) on the tuning set.

The MuJoCo robot's pushed failures land a few millimetres outside the stone after a push
re-planned the swing target late in a short step, from plans on the box corner
(docs/mujoco.md, round 10); the ROM lands on any target. The bound tells the MPC where the
swing foot can still come to rest by the planned touchdown time (a per-axis acceleration
``a``, :func:`footstep_opt.planner.swing_reach`), so step 1 is planned where the robot
can put it.

For every candidate ``a`` (:data:`CANDIDATES`; inf is the shipped planner, no bound) the
shipped model and loop walk the tuning episodes of ``experiments/controller_settings.py``:
flat ground L = 0.2-0.5, Profile II seeds 1000-1009 unpushed, and seeds ``--pushed-seeds``
(default 1000-1019) with ``random:2:25:100`` (``controller_settings.evaluate``). Rule
(fixed before running): the most completed episodes; ties go to the larger ``a`` (the
smaller change to the paper's planner). No scored course is used. Prints one line per
episode; writes ``OUT.json``.

Usage: ``PYTHONPATH=. python experiments/swing_reach.py OUT.json [I,J,...]
[--pushed-seeds 1000:1020]`` (indices into :data:`CANDIDATES`).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable

from experiments.controller_settings import (
    evaluate,
    parse_pushed_seeds,
    pushed_seeds_arg,
)
from footstep_opt.sim.calibration import load_model

CANDIDATES = [math.inf, 40.0, 20.0, 10.0]
"""Swing accelerations credited to the planner's reach bound, m/s^2 (inf: off)."""


def main(path: str, only: list[int] | None, pushed_seeds: Iterable[int]) -> None:
    results = []
    model = load_model()
    for i, acc in enumerate(CANDIDATES):
        if only is not None and i not in only:
            continue
        eps = evaluate(model, pushed=True, pushed_seeds=pushed_seeds, swing_reach_acc=acc)
        row = {
            "swing_reach_acc": acc if math.isfinite(acc) else "inf",
            "completed": sum(e["completed"] for e in eps),
            "pushed_completed": sum(e["completed"] for e in eps if e["pushes"]),
            "episodes": len(eps),
            "episodes_detail": eps,
        }
        results.append(row)
        print(f"swing_reach_acc {acc}: {row['completed']}/{row['episodes']}", flush=True)
        with open(path, "w") as f:
            json.dump(results, f, indent=1, default=str)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", help="results file (JSON), rewritten after every candidate")
    ap.add_argument("only", nargs="?", help="candidate indices, e.g. 1,2 (default: all)")
    pushed_seeds_arg(ap)
    a = ap.parse_args()
    seeds = parse_pushed_seeds(ap, a.pushed_seeds)
    try:
        only = [int(i) for i in a.only.split(",")] if a.only else None
    except ValueError:
        ap.error(f"candidate indices: comma-separated integers, got {a.only!r}")
    if only is not None and any(not 0 <= i < len(CANDIDATES) for i in only):
        ap.error(f"candidate indices: 0..{len(CANDIDATES) - 1}, got {a.only!r}")
    main(a.out, only, seeds)
