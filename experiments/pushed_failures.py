"""What the failing steps of pushed MuJoCo episodes look like (docs/mujoco.md, round 8).

Walks Profile II episodes with random pushes (the ALIP-MPC on IPOPT, the shipped model and
loop settings) and records per step the stance foot's least normal force after 30 ms, the
pelvis rise over the step, and the trailing (swing) leg's reach at lift-off: the largest
distance from the pelvis to the swing foot in the first 0.1 s. It then compares the last
steps of the episodes that failed otherwise than on the viability check with every other
step. Meant for the tuning seeds (default 1000-1019); it fits nothing.

Usage: ``python experiments/pushed_failures.py [--seeds 1000:1020] [--pushes
random:2:25:100] [--out steps.json]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from footstep_opt.experiments.spec import (
    EpisodeSpec,
    course_for,
    loop_model,
    planner_for,
    planner_params,
)
from footstep_opt.sim.loop import MujocoOptions, run_mujoco_episode

REACH_S = 0.1
"""Lift-off window of the reach measurement, s."""
LOAD_AFTER_S = 0.03
"""The stance force is read after this much of the step (the touchdown transient), s."""
UNLOADED_N = 50.0
"""A stance foot below this normal force counts as unloaded, N."""
FULL_REACH_M = 0.97
"""A pelvis-to-swing-foot distance at or above this counts as a leg at full reach, m."""


def walk(seed: int, pushes: str) -> tuple[list[dict], dict]:
    """One pushed episode: the per-step records and the summary."""
    spec = EpisodeSpec(
        sim="mujoco", profile="II", planner="mpc", backend="ipopt", seed=seed, pushes=pushes
    )
    model = loop_model(spec)
    params = planner_params(spec.sim, model)
    per_step: dict[int, dict] = {}

    def hook(w) -> None:
        if not w.walking or w.cmd is None or w.cmd.swing_side is None:
            return
        d, sw = w.dm.data, w.cmd.swing_side
        stance = 1 if sw == "left" else 0  # index of the stance foot (left 0, right 1)
        z = d.qpos[2] - w.dm.ground_z
        s = per_step.setdefault(w.step_idx, {"z0": z, "zmax": z, "fmin": np.inf, "reach": 0.0})
        s["zmax"] = max(s["zmax"], z)
        if w.t_step < REACH_S:
            reach = np.linalg.norm(w.dm.foot_pos(sw) - d.xpos[w.dm.pelvis_body])
            s["reach"] = max(s["reach"], float(reach))
        if w.t_step > LOAD_AFTER_S:
            s["fmin"] = min(s["fmin"], float(w.est.foot_force[stance]))

    opts = MujocoOptions(alip=params, dcm_height=model.dcm_height)
    res = run_mujoco_episode(
        course_for(spec), planner_for(spec, model), seed, options=opts, tick_hook=hook
    )
    fail = res.summary["failure"]
    rows = []
    for i, r in enumerate(res.steps):
        s = per_step.get(r.course_step)
        if s is None:
            continue
        rows.append(
            {
                "seed": seed,
                "step": r.course_step,
                "last": i == len(res.steps) - 1,
                "failure": fail and fail["reason"],
                "T": r.planned_T,
                "miss_m": float(np.hypot(r.touchdown_x - r.planned_x, r.touchdown_y - r.planned_y)),
                "pelvis_rise_m": float(s["zmax"] - s["z0"]),
                "stance_force_min_n": float(s["fmin"]),
                "reach_m": s["reach"],
            }
        )
    return rows, res.summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1000:1020", help="A:B (B exclusive), Profile II")
    ap.add_argument("--pushes", default="random:2:25:100")
    ap.add_argument("--out", default=None, help="write the per-step records (JSON)")
    a = ap.parse_args()
    lo, hi = (int(x) for x in a.seeds.split(":"))
    rows, done = [], []
    for seed in range(lo, hi):
        r, summary = walk(seed, a.pushes)
        rows += r
        if summary["completed"]:
            done.append(seed)
        print(seed, summary["completed"], summary["steps_completed"], summary["failure"],
              flush=True)  # fmt: skip
    failing = [r for r in rows if r["last"] and r["failure"] and "viability" not in r["failure"]]
    others = [r for r in rows if not r["last"]]

    def share(rs: list[dict], key: str, pred) -> str:
        return f"{sum(pred(r[key]) for r in rs)}/{len(rs)}"

    print(f"completed {len(done)}/{hi - lo}: {done}")
    for name, rs in (("failing last steps (not viability)", failing), ("other steps", others)):
        print(
            f"{name}: stance unloaded (< {UNLOADED_N:.0f} N) "
            f"{share(rs, 'stance_force_min_n', lambda v: v < UNLOADED_N)}, "
            f"trailing leg at full reach (>= {FULL_REACH_M} m) "
            f"{share(rs, 'reach_m', lambda v: v >= FULL_REACH_M)}, "
            f"pelvis rise > 3 cm {share(rs, 'pelvis_rise_m', lambda v: v > 0.03)}"
        )
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
