"""Would Digit's legs reach the ROM's footholds? (docs/results.md)

Walks ROM episodes (the ALIP-MPC on IPOPT, Profile II, optional random pushes) and, at
every touchdown, measures the horizontal distance from each hip to its foot: the landing
foot from the hip on its side, the trailing foot from the other hip, with the hips
``HIP_Y`` to either side of the CoM. Digit's straight leg spans ``LEG`` m from the hip-pitch
joint to the sole and the hips walk about ``HIP_Z`` m above the ground, so a foot more than
``sqrt(LEG^2 - HIP_Z^2)`` (0.39 m) from its hip is out of reach. ``--height H`` walks the
ROM as the ALIP of height H (m) and Digit's mass (the calibrated robot: 0.822 m) instead of
the ROM's default ALIP. Fits nothing; meant for tuning seeds, or for scored seeds as a
measurement.

Usage: ``python -m footstep_studies.rom_reach_audit [--seeds 1000:1020] [--pushes
random:2:25:100|none] [--height 0.822]``. Feeds docs/results.md ("The ROM does not cross
by steps Digit could not take", "The ROM as the robot's ALIP").
"""

from __future__ import annotations

import argparse

import numpy as np

from footstep_opt.alip import ALIPParams
from footstep_opt.experiments.spec import EpisodeSpec, course_for
from footstep_opt.planner import make_planner
from footstep_opt.rom import run_episode

HIP_Y = 0.091
"""Lateral offset of Digit's hip-pitch joints from the pelvis centre, m (digit.xml)."""
HIP_Z = 0.81
"""Height of the hips above the ground while walking, m (the MuJoCo loop on tuning seeds
1000 and 1038 with pushes: 0.80-0.83 m)."""
LEG = 0.90
"""Hip-pitch joint to sole with the knee at its straight limit (0.91 m) less 1 cm, m."""
MASS = 47.96
"""Digit's mass in the project's model, kg."""


def reach_per_touchdown(trace: dict) -> list[tuple[int, float, float]]:
    """``(step, landing-foot distance, trailing-foot distance)`` (m, horizontal) at every
    touchdown of a ROM trace (its first sample of each step)."""
    stance, step, com = trace["stance"], trace["step"], trace["com"]
    out, prev = [], None
    for s in np.unique(step):
        i = int(np.argmax(step == s))
        foot, c = stance[i], com[i]
        if prev is not None and np.linalg.norm(foot - prev) > 1e-6:
            side = 1.0 if foot[1] > prev[1] else -1.0  # the landing foot is the left one
            hip = np.array([0.0, side * HIP_Y])
            out.append(
                (int(s), float(np.hypot(*(foot - c - hip))), float(np.hypot(*(prev - c + hip))))
            )
        prev = foot
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1000:1020", help="A:B (B exclusive), Profile II")
    ap.add_argument("--pushes", default="random:2:25:100", help="random:K:FMIN:FMAX or none")
    ap.add_argument("--height", type=float, default=0.0, help="ALIP height, m (0: default)")
    a = ap.parse_args()
    try:
        lo, hi = (int(x) for x in a.seeds.split(":"))
    except ValueError:
        ap.error(f"--seeds: expected A:B, got {a.seeds!r}")
    if a.height < 0:
        ap.error("--height: must be positive (or 0 for the ROM's default ALIP)")
    params = ALIPParams(mass=MASS, height=a.height) if a.height > 0 else ALIPParams()
    limit = float(np.sqrt(LEG**2 - HIP_Z**2))
    pushes = None if a.pushes == "none" else a.pushes
    done, within, worst = [], [], []
    for seed in range(lo, hi):
        spec = EpisodeSpec(
            sim="rom", profile="II", planner="mpc", backend="ipopt", seed=seed, pushes=pushes
        ).normalized()
        planner = make_planner("mpc", "ipopt", spec.horizon, params=params, approach=spec.approach)
        res = run_episode(course_for(spec), planner, seed, params=params)
        rows = reach_per_touchdown(res.trace)
        w = max(max(r[1], r[2]) for r in rows)
        worst.append(w)
        ok = bool(res.summary["completed"])
        done += [seed] if ok else []
        within += [seed] if ok and w <= limit else []
        print(f"{seed} completed={ok} largest hip-to-foot {w:.3f} m", flush=True)
    worst_done = max(
        (w for s, w in zip(range(lo, hi), worst, strict=True) if s in done), default=np.nan
    )
    print(
        f"completed {len(done)}/{hi - lo} {done}; of them within reach ({limit:.3f} m) at "
        f"every touchdown: {len(within)}; largest hip-to-foot, median over episodes "
        f"{np.median(worst):.3f} m, over the completed ones {worst_done:.3f} m"
    )


if __name__ == "__main__":
    main()
