"""The MPC's step weight base ``beta^k = base^(4-k)``, chosen on ROM tuning courses.

The paper weighs the N = 4 steps of the horizon by ``beta^k = 10^(4-k)``: the first step a
thousand times the last. After a push that makes the MPC myopic: in the ROM the push test
without its -150 N push is lost at stone 24 for every horizon 3-8 (docs/results.md),
though the oracle recovers both lateral pushes from the nominal gait; the step times then
alternate between the bounds while the errors grow. This study measures the base on
courses that no result uses (docs/decisions.md, "The step weight base"):

* ``pushed``: Profile II, tuning seeds 1000-1039, ``random:2:25:100`` (the push sweep's
  pushes, drawn from the tuning seeds);
* ``straight``: Profile I at L = 0.4, W = 0 (not a Table I case), seeds 1000-1039,
  ``random:2:50:100`` (the push test's straight course with random pushes);
* ``unpushed``: Profile II seeds 1000-1039 without pushes;

the ALIP-MPC on IPOPT in the ROM, every other option at its default. Rule (fixed before
running): the most completed of the 120 episodes; ties go to the smaller median RMSE of
the unpushed episodes. The study fits nothing else and reads no scored course.

Usage: ``python -m footstep_studies.planner_beta OUT.json [--bases 10,5,3,2,1,0.5,0.25,0.1]
[--workers 2]`` (about 1.5 min per base on 2 cores). Its choice, 0.5, is the planner's
default (``planner.BEST_BETA_BASE``); the script sets each candidate base explicitly, so it
reproduces the study unchanged. Feeds docs/decisions.md, "The step weight base";
:mod:`footstep_studies.plot_beta` draws it.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from footstep_opt.experiments.spec import EpisodeSpec, run_spec

BASES = (10.0, 5.0, 3.0, 2.0, 1.0, 0.5, 0.25, 0.1)
"""Candidate bases; the first is the paper's. 0.25 and 0.1 were added after the first six
had run, because the best of those (0.5) lay at the edge of the grid."""

SEEDS = range(1000, 1040)

SETS: dict[str, dict] = {
    "pushed": {"profile": "II", "pushes": "random:2:25:100"},
    "straight": {"profile": "I", "L": 0.4, "W": 0.0, "pushes": "random:2:50:100"},
    "unpushed": {"profile": "II"},
}


def _episode(args: tuple[float, str, int]) -> tuple[float, str, int, bool, float]:
    base, name, seed = args
    spec = EpisodeSpec(
        sim="rom", planner="mpc", backend="ipopt", seed=seed, beta_base=base, **SETS[name]
    )
    s = run_spec(spec).summary
    return base, name, seed, bool(s["completed"]), float(s["rmse_m"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", help="JSON file for the per-base results")
    ap.add_argument("--bases", default=",".join(f"{b:g}" for b in BASES))
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    try:
        bases = [float(b) for b in a.bases.split(",")]
    except ValueError:
        ap.error(f"--bases: expected a comma list of numbers, got {a.bases!r}")
    if not all(b > 0 for b in bases):
        ap.error("--bases: every base must be positive")
    jobs = [(b, name, seed) for b in bases for name in SETS for seed in SEEDS]
    done: dict[float, dict[str, list]] = {b: {n: [] for n in SETS} for b in bases}
    with ProcessPoolExecutor(max_workers=max(a.workers, 1)) as pool:
        for i, (b, name, seed, ok, rmse) in enumerate(pool.map(_episode, jobs, chunksize=4)):
            done[b][name].append((seed, ok, rmse))
            if (i + 1) % 40 == 0:
                print(f"{i + 1}/{len(jobs)} episodes", flush=True)
    rows = []
    for b in bases:
        row = {"beta_base": b}
        for name in SETS:
            row[name] = sum(ok for _, ok, _ in done[b][name])
        row["total"] = sum(row[n] for n in SETS)
        row["unpushed_rmse_median_m"] = float(np.median([r for _, _, r in done[b]["unpushed"]]))
        row["completed_seeds"] = {n: [s for s, ok, _ in done[b][n] if ok] for n in SETS}
        rows.append(row)
    best = max(rows, key=lambda r: (r["total"], -r["unpushed_rmse_median_m"]))
    n = len(SEEDS)
    print(f"| base | pushed II ({n}) | straight ({n}) | unpushed II ({n}) | total | "
          "unpushed RMSE median (m) |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for r in rows:
        mark = " (chosen)" if r is best else ""
        print(f"| {r['beta_base']:g}{mark} | {r['pushed']} | {r['straight']} | "
              f"{r['unpushed']} | {r['total']} | {r['unpushed_rmse_median_m']:.4f} |")  # fmt: skip
    with open(a.out, "w") as f:
        json.dump({"rows": rows, "chosen": best["beta_base"]}, f, indent=1)


if __name__ == "__main__":
    main()
