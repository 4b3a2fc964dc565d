"""The footprint figure of a stone field: candidates, chosen stones and plan switches.

Runs one episode per backend on the same field (ROM or MuJoCo, optional random pushes),
records every planner call's chosen stones and draws them side by side
(:func:`footstep_opt.analysis.field_figures.plot_field_plans`)::

    python -m footstep_studies.field_footprints --seed 5 --pushes random:2:25:100 \\
        --backends bnb,ipopt --out runs/field_footprints

``bnb`` chooses stones and timing jointly; ``ipopt`` plans on the greedy stones. Writes
``DIR/field_footprints.png`` / ``.pdf`` and prints each episode's outcome and its number of
plan switches. Feeds the stone-field figure of docs/results.md
(``docs/img/field_footprints.png``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from footstep_opt import api
from footstep_opt.analysis.field_figures import PlanRecorder, plan_switches, plot_field_plans
from footstep_opt.terrain import make_course, with_random_pushes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="field seed (profile field)")
    ap.add_argument("--pushes", default=None, help="random:K:FMIN:FMAX (default: none)")
    ap.add_argument("--backends", default="bnb,ipopt", help="comma list of MPC backends")
    ap.add_argument("--sim", choices=("rom", "mujoco"), default="rom")
    ap.add_argument("--out", required=True, help="output directory")
    a = ap.parse_args(argv)
    course = make_course("field", seed=a.seed)
    if a.pushes:
        course = with_random_pushes(course, a.pushes, a.seed)
    results, choices, labels = [], [], []
    for b in a.backends.split(","):
        rec = PlanRecorder(api.make_planner(b.strip(), sim=a.sim))
        res = api.run_episode(course, sim=a.sim, planner=rec, seed=a.seed)
        results.append(res)
        choices.append(rec.choices)
        labels.append(f"mpc/{b.strip()}")
        s = res.summary
        print(
            f"{b}: completed={s['completed']} failure={s['failure']} "
            f"plan switches={len(plan_switches(rec.choices))}"
        )
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = plot_field_plans(course, results, out / "field_footprints", choices, labels)
    print("->", ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
