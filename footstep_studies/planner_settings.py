"""Planner options for the MuJoCo robot, measured on the tuning set.

The MuJoCo robot's pushed failures land a few millimetres outside the stone on the fastest
steps after a push, from plans on the box corner, where the ROM lands on every target
(docs/loops.md). Each study varies one
:class:`~footstep_opt.planner.PlannerOptions` field (:data:`STUDIES`), the shipped model
and loop otherwise:

``--study reach``
    ``swing_reach_acc``: step 1 bounded to where the swing foot can still come to rest by
    the planned touchdown time, with a per-axis acceleration ``a``
    (:func:`footstep_opt.planner.swing_reach`; inf: no bound, shipped).
``--study tube``
    ``z_tube``: the z bounds (17) tightened by a multiple of the model's calibrated
    step-to-step residual RMS (0: none, shipped), so that plans keep room for the robot's
    departure from the model.

Every candidate walks the tuning episodes of :mod:`footstep_studies.controller_settings`: flat
ground L = 0.2-0.5, Profile II seeds 1000-1009 unpushed, and seeds ``--pushed-seeds``
(default 1000-1019) with ``random:2:25:100`` (``controller_settings.evaluate``). Rule
(fixed before running): the most completed episodes; ties go to the shipped value (the
first candidate), then to the smaller change from it. No scored course is used. Prints one
line per episode; writes ``OUT.json``.

Usage: ``python -m footstep_studies.planner_settings OUT.json [I,J,...]
[--study reach|tube] [--pushed-seeds 1000:1020]`` (indices into the study's candidates;
about 15 min per candidate on one core). Feeds docs/decisions.md: neither option was kept
(the shipped ``swing_reach_acc = inf``, ``z_tube = 0``).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable

from footstep_opt.sim.calibration import load_model
from footstep_studies.controller_settings import (
    evaluate,
    parse_pushed_seeds,
    pushed_seeds_arg,
)

STUDIES: dict[str, tuple[str, list[float]]] = {
    "reach": ("swing_reach_acc", [math.inf, 40.0, 20.0, 10.0]),
    "tube": ("z_tube", [0.0, 1.0, 2.0]),
}
"""The option each study varies and its candidates (the first is shipped): swing
accelerations of the reach bound, m/s^2 (inf: off); z-bound tightenings in multiples of the
model's residual RMS (0: off)."""


def main(
    path: str, only: list[int] | None, pushed_seeds: Iterable[int], study: str = "reach"
) -> None:
    option, values = STUDIES[study]
    results = []
    model = load_model()
    for i, value in enumerate(values):
        if only is not None and i not in only:
            continue
        eps = evaluate(model, pushed=True, pushed_seeds=pushed_seeds, **{option: value})
        row = {
            option: value if math.isfinite(value) else "inf",
            "completed": sum(e["completed"] for e in eps),
            "pushed_completed": sum(e["completed"] for e in eps if e["pushes"]),
            "episodes": len(eps),
            "episodes_detail": eps,
        }
        results.append(row)
        print(f"{option} {value}: {row['completed']}/{row['episodes']}", flush=True)
        with open(path, "w") as f:
            json.dump(results, f, indent=1, default=str)


def parse_args(argv: list[str] | None = None) -> tuple[str, list[int] | None, list[int], str]:
    """``(out, only, pushed seeds, study)`` from the command line (one argparse error for a
    bad argument)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", help="results file (JSON), rewritten after every candidate")
    ap.add_argument("only", nargs="?", help="candidate indices, e.g. 1,2 (default: all)")
    ap.add_argument("--study", choices=tuple(STUDIES), default="reach")
    pushed_seeds_arg(ap)
    a = ap.parse_args(argv)
    seeds = parse_pushed_seeds(ap, a.pushed_seeds)
    n = len(STUDIES[a.study][1])
    try:
        only = [int(i) for i in a.only.split(",")] if a.only else None
    except ValueError:
        ap.error(f"candidate indices: comma-separated integers, got {a.only!r}")
    if only is not None and any(not 0 <= i < n for i in only):
        ap.error(f"candidate indices: 0..{n - 1}, got {a.only!r}")
    return a.out, only, seeds, a.study


if __name__ == "__main__":
    out, only, seeds, study = parse_args()
    main(out, only, seeds, study)
