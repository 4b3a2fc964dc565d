"""Where a tick of the MuJoCo loop goes: the per-tick profile of one flat-ground walk.

Usage::

    python -m footstep_studies.tick_profile --out DIR [--rounds R (3)] [--L 0.3]

Runs ``footstep-opt run --sim mujoco --profile flat --planner mpc --backend ipopt`` (the
command of the real-time criterion, docs/loops.md) ``R`` times, each in its own process,
and prints per part of ``summary.json``'s ``timing_us_per_tick`` the median wall time per
1 ms tick over the runs (min-max) and its share of the total: MuJoCo's step (``sim``),
the contact checks, the estimator, the phase command (swing reference), the whole-body
controller's assembly (``qp_build``) and QP (``qp_solve``), the planner (amortized over
the ticks), the log and fall checks, the monitor (pushes, trace, video) and the rest. Writes
``DIR/tick_profile.json``. Run it alone on the machine: other work inflates every part.
Feeds docs/loops.md#speed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from footstep_studies.loop_speed import PARTS, run_once


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--rounds", type=int, default=3, help="runs (default 3)")
    ap.add_argument("--L", type=float, default=None, help="step length, m (default: flat's)")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for r in range(args.rounds):
        s = run_once(None, out / f"run_{r}", args.L)
        runs.append({"realtime_factor": s["realtime_factor"], **s["timing_us_per_tick"]})
        print(f"run {r + 1}/{args.rounds}: real-time factor {s['realtime_factor']:.2f}",
              file=sys.stderr, flush=True)  # fmt: skip
    med = {p: float(np.median([x.get(p, np.nan) for x in runs])) for p in PARTS}
    rtf = np.array([x["realtime_factor"] for x in runs])
    print(f"real-time factor {np.median(rtf):.2f} ({rtf.min():.2f}-{rtf.max():.2f}), "
          f"{args.rounds} runs")  # fmt: skip
    print("| part | us per tick, median (min-max) | share |")
    print("|---|---|---|")
    for p in PARTS:
        v = [x.get(p, np.nan) for x in runs]
        share = med[p] / med["total"] if p != "total" else 1.0
        print(f"| {p} | {med[p]:.0f} ({min(v):.0f}-{max(v):.0f}) | {share:.0%} |")
    doc = {"rounds": args.rounds, "L": args.L, "realtime_factor": rtf.tolist(),
           "us_per_tick_median": med, "runs": runs}  # fmt: skip
    (out / "tick_profile.json").write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
