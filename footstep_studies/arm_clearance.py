"""How close Digit's actuated arms come to its legs and torso while walking (tuning courses).

The scene's robot geoms collide only with the floor and, through explicit pairs, leg with
leg (``footstep_opt/sim/digit.xml``). With ``arms = "actuated"`` and the centroidal
angular-momentum task swinging them, an arm could pass through a thigh or the torso
unnoticed. This study walks tuning courses with the arms actuated and records, every
``--every`` ticks, the signed distance (``mujoco.mj_geomDistance``, m; negative: overlap)
between every arm geom and every leg geom and the torso, to decide whether arm contact
pairs are needed.

Usage: ``python -m footstep_studies.arm_clearance [--angmom 0.3] [--seeds 1000:1004]
[--every 10]``: flat L = 0.5 and Profile II tuning seeds with ``random:2:25:100``. Prints per
pair the least distance and the share of sampled ticks below 0. Feeds docs/loops.md (the
arm contact pairs of ``footstep_opt/sim/model.py``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import mujoco
import numpy as np

import footstep_opt.sim.loop as loop
import footstep_opt.sim.settings as settings
from footstep_opt.alip import ALIPParams
from footstep_opt.experiments.spec import EpisodeSpec, course_for
from footstep_opt.experiments.sweep import parse_seeds
from footstep_opt.planner import make_planner
from footstep_opt.sim.calibration import MASS, LoopModel, load_model
from footstep_opt.sim.model import ARM_GEOMS, SIDES

ARMS = tuple(f"{s}_{p}" for s in SIDES for p in ARM_GEOMS)
BODY_GEOMS = ("torso", *(f"{s}_{p}" for s in SIDES for p in ("thigh", "shin", "foot")))


def clearance(
    model: LoopModel, profile: str, seed: int, L: float | None, pushes: str | None, every: int
) -> dict:
    """Least arm-to-body distance per pair (m) over one episode with ``model``, and the
    episode's outcome."""
    params = ALIPParams(mass=MASS, height=model.alip_height)
    opts = loop.MujocoOptions(alip=params, dcm_height=model.dcm_height, arms="actuated")
    course = course_for(EpisodeSpec(sim="mujoco", profile=profile, seed=seed, L=L, pushes=pushes))
    planner = make_planner("mpc", "ipopt", 4, params=params, step_model=model)
    least: dict[tuple[str, str], float] = {}
    below: dict[tuple[str, str], int] = {}
    ids: list[tuple[tuple[str, str], int, int]] = []
    count = [0]
    fromto = np.zeros(6)

    def hook(w) -> None:
        m, d = w.dm.model, w.dm.data
        if not ids:
            for a in ARMS:
                for b in BODY_GEOMS:
                    ga = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, a)
                    gb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, b)
                    # an upper arm touches the torso at its shoulder by construction
                    if b == "torso" and a.endswith("upper_arm"):
                        continue
                    ids.append(((a, b), ga, gb))
        count[0] += 1
        if count[0] % every:
            return
        for key, ga, gb in ids:
            dist = mujoco.mj_geomDistance(m, d, ga, gb, 1.0, fromto)
            least[key] = min(least.get(key, np.inf), dist)
            below[key] = below.get(key, 0) + (dist < 0.0)

    s = loop.run_mujoco_episode(course, planner, seed, options=opts, tick_hook=hook).summary
    samples = count[0] // every
    return {
        "case": (profile, seed, L, pushes),
        "completed": bool(s["completed"]),
        "failure": s["failure"],
        "least": least,
        "share_below": {k: v / max(samples, 1) for k, v in below.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--angmom", type=float, default=0.3, help="LoopSettings.angmom_weight")
    ap.add_argument("--seeds", default="1000:1004", help="pushed Profile II tuning seeds A:B")
    ap.add_argument("--every", type=int, default=10, help="sample every N ticks (1 ms each)")
    a = ap.parse_args()
    seeds = parse_seeds(a.seeds)
    if not seeds or min(seeds) < 1000:
        ap.error("--seeds: tuning seeds only (at or above 1000)")
    if a.every < 1:
        ap.error("--every: a positive number of ticks")
    # the gains read it; the arms are an option
    settings.LOOP = replace(settings.LOOP, angmom_weight=a.angmom)
    model = load_model()
    cases = [("flat", 0, 0.5, None)] + [("II", s, None, "random:2:25:100") for s in seeds]
    overall: dict[tuple[str, str], float] = {}
    for case in cases:
        r = clearance(model, *case, every=a.every)
        worst = min(r["least"], key=r["least"].get)
        print(case, "completed" if r["completed"] else r["failure"],
              f"least {r['least'][worst]:+.3f} m ({worst[0]}-{worst[1]})", flush=True)  # fmt: skip
        for k, v in r["least"].items():
            overall[k] = min(overall.get(k, np.inf), v)
    print("least distance per pair over all episodes (m):")
    for k, v in sorted(overall.items(), key=lambda kv: kv[1]):
        print(f"  {k[0]:16s} {k[1]:12s} {v:+.3f}")


if __name__ == "__main__":
    main()
