"""The MuJoCo loop's controller settings, chosen on flat ground and tuning courses.

``LoopSettings.com_height`` (the CoM height the walker holds) and ``LoopSettings.swing_follow`` (the
swing foot's lift-off velocity as a fraction of the CoM velocity) are controller settings
of ``footstep_opt/sim/settings.py``. This study makes their choice a declared procedure on
courses that are not scored (docs/decisions.md, the MuJoCo controller settings):

* for every candidate pair, calibrate the model with it (``footstep-opt calibrate``'s
  fit: the model depends on the gait; one walk per round and two rounds, no tracking walks: the
  shipped placement margin is kept for all candidates), then walk with that model
  * flat ground, L = 0.2, 0.3, 0.4, 0.5 (20 steps each), and
  * Profile II seeds 1000-1009 (tuning seeds, no pushes);
* rule (fixed before running): the most completed episodes of those 14; ties go to the
  smaller median model residual (the larger axis of ``model_residual_rms_m``).

``--study height`` chooses ``LoopSettings.height_weight`` (the whole-body QP's pelvis-height
weight, :data:`HEIGHT_CANDIDATES`) the same way, at the shipped CoM height and follow, on
the 14 episodes above plus the pushed tuning set, Profile II seeds 1000-1019 with
``random:2:25:100`` (the pushes of the MuJoCo push sweep, drawn from the tuning seeds):
the weight acts where a stance foot unloads, which unpushed courses rarely show
(docs/decisions.md). Rule (fixed before running): the most completed of the 34;
ties go to the smaller median model residual of the unpushed episodes (a pushed step's
residual holds the push).

``--study load`` chooses ``LoopSettings.stance_load`` (the stance foot's least normal force in
single support, :data:`LOAD_CANDIDATES`) on the same 34 episodes and by the same rule, at
the chosen height weight.

``--study swing`` measures ``LoopSettings.swing_weight`` (the swing-foot task's position weight,
:data:`SWING_CANDIDATES`) on the same 34 episodes and by the same rule, at the chosen height
weight and load.

``--study frame`` measures ``LoopSettings.swing_frame`` (the swing-foot position task in the world
or relative to the pelvis, :data:`FRAME_CANDIDATES`) on the same 34 episodes and by the same
rule, at the shipped weights and load.

``--study arms`` measures ``LoopSettings.arms`` (Digit's arms as fixed bodies or actuated, four
joints each) together with ``LoopSettings.angmom_weight``, whose task the actuated arms can serve
(:data:`ARMS_CANDIDATES`), the same way.

``--study arrival`` measures ``LoopSettings.swing_xy_end`` (the phase at which the swing foot's
horizontal reference reaches its target, :data:`ARRIVAL_CANDIDATES`) the same way, and
``--study angmom`` ``LoopSettings.angmom_weight`` (a centroidal angular-momentum task in the
whole-body QP, :data:`ANGMOM_CANDIDATES`).

Usage: ``python -m footstep_studies.controller_settings OUT.json [I,J,...]
[--study gait|arms|height|load|swing|frame|arrival|angmom] [--pushed-seeds 1000:1020]`` (the
candidates' indices; default all; ``--pushed-seeds``: a larger pushed tuning set; about 7 min per
candidate on a 2-core machine, 15 min with ``--study height``, ``load``,
``swing``, ``frame``, ``arrival`` or ``angmom``).

Feeds docs/decisions.md: the shipped CoM height and swing follow, height weight, stance
load, swing weight and the actuated arms with the momentum task; the swing frame, the
earlier arrival and the momentum task alone were measured and not kept.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

import footstep_opt.sim.loop as loop
import footstep_opt.sim.settings as settings
from footstep_opt.alip import ALIPParams
from footstep_opt.experiments.calibrate import calibrate
from footstep_opt.experiments.spec import EpisodeSpec, course_for
from footstep_opt.experiments.sweep import parse_seeds
from footstep_opt.planner import make_planner
from footstep_opt.sim.calibration import MASS, load_model

CANDIDATES = [(0.85, 1.0), (0.80, 1.0), (0.90, 1.0), (0.85, 0.5)]
"""(CoM height m, swing follow) pairs; the first is the shipped setting."""

HEIGHT_CANDIDATES = [100.0, 300.0, 1000.0, 3000.0]
"""Pelvis-height weights of the whole-body QP (``--study height``); the first was shipped."""

LOAD_CANDIDATES = [0.0, 0.2, 0.4]
"""Stance loads (fractions of the weight, ``--study load``); the first was shipped."""

ANGMOM_CANDIDATES = [0.0, 0.3, 1.0]
"""Weights of the whole-body QP's centroidal angular-momentum task (``--study angmom``); the
second (0.3, with the actuated arms) is shipped, the first (off) was before."""

ARRIVAL_CANDIDATES = [1.0, 0.9, 0.8]
"""Phases at which the swing foot's horizontal reference reaches its target (``--study
arrival``); the first is shipped."""

ARMS_CANDIDATES = [("fixed", 0.0), ("actuated", 0.0), ("actuated", 0.3), ("actuated", 1.0)]
"""(arms, angular-momentum weight) pairs (``--study arms``): Digit's actuated arms, alone and
with the momentum task that can now swing them; the third is shipped (the first was
before)."""

FRAME_CANDIDATES = ["world", "pelvis"]
"""Frames of the swing-foot position task (``--study frame``); the first is shipped."""

SWING_CANDIDATES = [100.0, 300.0, 1000.0, 30.0, 50.0]
"""Swing-task position weights (``--study swing``); the first is shipped. 30 and 50 were
added after 300 and 1000 had lost to 100 (and the planner's default step weight base had
become 0.5: the shipped 100 is re-run with it)."""


FLAT_L = (0.2, 0.3, 0.4, 0.5)
TUNING_SEEDS = range(1000, 1010)
PUSHED_SEEDS = range(1000, 1020)
PUSHES = "random:2:25:100"


def evaluate(
    model, pushed: bool = False, pushed_seeds: Iterable[int] = PUSHED_SEEDS, **planner_options
) -> list[dict]:
    """The 14 tuning episodes with ``model`` (the loop's current settings).

    ``pushed``: also Profile II seeds ``pushed_seeds`` (default :data:`PUSHED_SEEDS`) with
    :data:`PUSHES`. ``planner_options``: :class:`~footstep_opt.planner.PlannerOptions`
    fields for the MPC (default: the shipped planner).
    """
    params = ALIPParams(mass=MASS, height=model.alip_height)
    opts = loop.MujocoOptions(alip=params, dcm_height=model.dcm_height)
    out = []
    cases = [("flat", 0, L, None) for L in FLAT_L] + [("II", s, None, None) for s in TUNING_SEEDS]
    if pushed:
        cases += [("II", s, None, PUSHES) for s in pushed_seeds]
    for prof, seed, L, pushes in cases:
        course = course_for(EpisodeSpec(sim="mujoco", profile=prof, seed=seed, L=L, pushes=pushes))
        planner = make_planner(
            "mpc", "ipopt", 4, params=params, step_model=model, **planner_options
        )
        s = loop.run_mujoco_episode(course, planner, seed, options=opts).summary
        out.append(
            {
                "profile": prof,
                "seed": seed,
                "L": L,
                "pushes": pushes,
                "completed": bool(s["completed"]),
                "steps_completed": s["steps_completed"],
                "failure": s["failure"],
                "rmse_m": s["rmse_m"],
                "model_residual_rms_m": s["model_residual_rms_m"],
            }
        )
        print(prof, seed, L, pushes, s["completed"], s["steps_completed"], s["failure"], flush=True)
    return out


def _worst(residual) -> float:
    """The larger axis of ``model_residual_rms_m`` (nan for an episode without steps)."""
    v = [x for x in (residual or []) if x is not None]
    return max(v) if v else float("nan")


LOOP_ATTRS = {
    "com_height": "com_height",
    "swing_follow": "swing_follow",
    "height_w": "height_weight",
    "stance_load": "stance_load",
    "swing_w": "swing_weight",
    "swing_frame": "swing_frame",
    "swing_xy_end": "swing_xy_end",
    "angmom_w": "angmom_weight",
    "arms": "arms",
}
"""The loop settings of a candidate: its key and the field of
:class:`footstep_opt.sim.settings.LoopSettings`."""

KEYS = tuple(LOOP_ATTRS)
"""The order of a candidate tuple's entries."""

STUDY_SETTINGS: dict[str, tuple[tuple[str, ...], list]] = {
    "gait": (("com_height", "swing_follow"), CANDIDATES),
    "arms": (("arms", "angmom_w"), ARMS_CANDIDATES),
    "height": (("height_w",), HEIGHT_CANDIDATES),
    "load": (("stance_load",), LOAD_CANDIDATES),
    "swing": (("swing_w",), SWING_CANDIDATES),
    "frame": (("swing_frame",), FRAME_CANDIDATES),
    "arrival": (("swing_xy_end",), ARRIVAL_CANDIDATES),
    "angmom": (("angmom_w",), ANGMOM_CANDIDATES),
}
"""The settings each study varies (:data:`KEYS` entries) and its candidates: a value each
for a one-setting study, a tuple of values in the settings' order otherwise."""

STUDIES = tuple(STUDY_SETTINGS)


def shipped_settings() -> dict:
    """The loop's current settings, by :data:`KEYS`."""
    return {k: getattr(settings.LOOP, attr) for k, attr in LOOP_ATTRS.items()}


def candidates(study: str) -> list[tuple]:
    """The candidate settings of ``study`` (the others at the loop's current values)."""
    shipped = shipped_settings()
    keys, values = STUDY_SETTINGS[study]
    changes = [dict(zip(keys, v if len(keys) > 1 else (v,), strict=True)) for v in values]
    return [tuple({**shipped, **c}[k] for k in KEYS) for c in changes]


def pushed_seeds_arg(ap: argparse.ArgumentParser) -> None:
    """Add ``--pushed-seeds A:B`` to ``ap``."""
    ap.add_argument(
        "--pushed-seeds",
        default=f"{PUSHED_SEEDS.start}:{PUSHED_SEEDS.stop}",
        help="A:B, the pushed Profile II tuning seeds (B exclusive; at or above 1000)",
    )


def parse_pushed_seeds(ap: argparse.ArgumentParser, text: str) -> list[int]:
    """``--pushed-seeds``' value as seeds, or one argparse error (tuning seeds only)."""
    try:
        seeds = parse_seeds(text)
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 1000:
        ap.error("--pushed-seeds: A:B with 1000 <= A < B (tuning seeds only)")
    return list(seeds)


def main(
    path: str,
    only: list[int] | None = None,
    study: str = "gait",
    pushed_seeds: Iterable[int] = PUSHED_SEEDS,
) -> None:
    shipped = load_model()
    results = []
    for i, cand in enumerate(candidates(study)):
        if only is not None and i not in only:
            continue
        setting = dict(zip(KEYS, cand, strict=True))
        settings.LOOP = replace(
            settings.LOOP, **{LOOP_ATTRS[k]: v for k, v in setting.items()}
        )
        try:
            model, stats = calibrate(seed=0, episodes=1, iterations=2, track_walks=0)
        except (RuntimeError, ValueError) as e:  # a candidate that cannot be calibrated
            results.append({**setting, "error": str(e)})
            continue
        model = replace(model, placement_margin=shipped.placement_margin)
        eps = evaluate(model, pushed=study != "gait", pushed_seeds=pushed_seeds)
        res = [_worst(e["model_residual_rms_m"]) for e in eps if not e["pushes"]]
        row = {
            **setting,
            "alip_height": model.alip_height,
            "dcm_height": list(model.dcm_height),
            "fit_residual_rms_m": stats["residual_rms_m"],
            "completed": sum(e["completed"] for e in eps),
            "episodes": len(eps),
            "residual_median_m": float(np.nanmedian(res)),
            "episodes_detail": eps,
        }
        results.append(row)
        print(f"{setting}: {row['completed']}/{row['episodes']}", flush=True)
        with open(path, "w") as f:
            json.dump(results, f, indent=1, default=str)
    ok = [r for r in results if "error" not in r]
    best = max(ok, key=lambda r: (r["completed"], -r["residual_median_m"]))
    print("chosen:", {k: best[k] for k in KEYS})


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", help="results file (JSON), rewritten after every candidate")
    ap.add_argument("only", nargs="?", help="candidate indices, e.g. 0,2 (default: all)")
    ap.add_argument("--study", choices=STUDIES, default="gait")
    pushed_seeds_arg(ap)
    a = ap.parse_args()
    pushed_seeds = parse_pushed_seeds(ap, a.pushed_seeds)
    main(a.out, [int(i) for i in a.only.split(",")] if a.only else None, a.study, pushed_seeds)
