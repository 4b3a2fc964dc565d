"""The MuJoCo walker's CoM height and swing follow, chosen on flat ground and tuning courses.

``MUJOCO_COM_HEIGHT`` (the CoM height the walker holds) and ``MUJOCO_SWING_FOLLOW`` (the
swing foot's lift-off velocity as a fraction of the CoM velocity) are controller settings
of ``footstep_opt/sim/loop.py``. This study makes their choice a declared procedure on
courses that are not scored (docs/mujoco.md, round 7):

* for every candidate pair, calibrate the model with it (``footstep-opt calibrate``'s
  fit: the model depends on the gait; ``--walks 1 --rounds 2``, no tracking walks: the
  shipped placement margin is kept for all candidates), then walk with that model
  * flat ground, L = 0.2, 0.3, 0.4, 0.5 (20 steps each), and
  * Profile II seeds 1000-1009 (tuning seeds, no pushes);
* rule (fixed before running): the most completed episodes of those 14; ties go to the
  smaller median model residual (the larger axis of ``model_residual_rms_m``).

Usage: ``PYTHONPATH=. python experiments/controller_settings.py OUT.json [I,J,...]`` (the
candidates' indices; default all; about 7 min per candidate on the shared 2-core machine).
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np

import footstep_opt.sim.loop as loop
from footstep_opt.alip import ALIPParams
from footstep_opt.experiments.calibrate import calibrate
from footstep_opt.planner import make_planner
from footstep_opt.sim.calibration import MASS, load_model
from footstep_opt.terrain import make_course

CANDIDATES = [(0.85, 1.0), (0.80, 1.0), (0.90, 1.0), (0.85, 0.5)]
"""(CoM height m, swing follow) pairs; the first is the shipped setting."""

FLAT_L = (0.2, 0.3, 0.4, 0.5)
TUNING_SEEDS = range(1000, 1010)


def evaluate(model) -> list[dict]:
    """The 14 tuning episodes with ``model`` (the loop's current settings)."""
    params = ALIPParams(mass=MASS, height=model.alip_height)
    opts = loop.MujocoOptions(alip=params, dcm_height=model.dcm_height)
    out = []
    cases = [("flat", 0, L) for L in FLAT_L] + [("II", s, None) for s in TUNING_SEEDS]
    for prof, seed, L in cases:
        course = make_course(prof, seed, L, None)
        planner = make_planner("mpc", "ipopt", 4, params=params, step_model=model)
        s = loop.run_mujoco_episode(course, planner, seed, options=opts).summary
        out.append(
            {
                "profile": prof,
                "seed": seed,
                "L": L,
                "completed": bool(s["completed"]),
                "steps_completed": s["steps_completed"],
                "failure": s["failure"],
                "rmse_m": s["rmse_m"],
                "model_residual_rms_m": s["model_residual_rms_m"],
            }
        )
        print(prof, seed, L, s["completed"], s["steps_completed"], s["failure"], flush=True)
    return out


def _worst(residual) -> float:
    """The larger axis of ``model_residual_rms_m`` (nan for an episode without steps)."""
    v = [x for x in (residual or []) if x is not None]
    return max(v) if v else float("nan")


def main(path: str, only: list[int] | None = None) -> None:
    shipped = load_model()
    results = []
    for i, (H, follow) in enumerate(CANDIDATES):
        if only is not None and i not in only:
            continue
        loop.MUJOCO_COM_HEIGHT, loop.MUJOCO_SWING_FOLLOW = H, follow
        try:
            model, stats = calibrate(seed=0, episodes=1, iterations=2, track_walks=0)
        except (RuntimeError, ValueError) as e:  # a candidate that cannot be calibrated
            results.append({"com_height": H, "swing_follow": follow, "error": str(e)})
            continue
        model = replace(model, placement_margin=shipped.placement_margin)
        eps = evaluate(model)
        res = [_worst(e["model_residual_rms_m"]) for e in eps]
        row = {
            "com_height": H,
            "swing_follow": follow,
            "alip_height": model.alip_height,
            "dcm_height": list(model.dcm_height),
            "fit_residual_rms_m": stats["residual_rms_m"],
            "completed": sum(e["completed"] for e in eps),
            "episodes": len(eps),
            "residual_median_m": float(np.nanmedian(res)),
            "episodes_detail": eps,
        }
        results.append(row)
        print(f"H={H} follow={follow}: {row['completed']}/{row['episodes']}", flush=True)
        with open(path, "w") as f:
            json.dump(results, f, indent=1, default=str)
    ok = [r for r in results if "error" not in r]
    best = max(ok, key=lambda r: (r["completed"], -r["residual_median_m"]))
    print(f"chosen: com_height {best['com_height']}, swing_follow {best['swing_follow']}")


if __name__ == "__main__":
    main(sys.argv[1], [int(i) for i in sys.argv[2].split(",")] if len(sys.argv) > 2 else None)
