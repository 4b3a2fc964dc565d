"""``footstep-opt calibrate``: identify the MuJoCo loop's model on randomised flat walking.

The robot walks flat ground (:func:`footstep_opt.sim.calibration.calibration_course`:
commanded step lengths, lateral offsets and durations drawn uniformly from
``CAL_L``, ``CAL_W``, ``CAL_T``) with the MPC and the current model; every constant of
the model (:class:`~footstep_opt.sim.calibration.LoopModel`: the planner's ALIP height,
the estimator's DCM heights, the in-step offset profile of the first step's map) is fitted
from the walked steps by least squares (:func:`~footstep_opt.sim.calibration.fit_step_model`),
and the walk is repeated with the fitted model (a fixed-point iteration: the data depend
on the model that walks). No scored course (Profiles I-IV, the push test) is used.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.alip import ALIPParams
from footstep_opt.planner import make_planner
from footstep_opt.sim.calibration import (
    CAL_L,
    CAL_T,
    CAL_W,
    MASS,
    CommandedTimingPlanner,
    LoopModel,
    StepSample,
    calibration_course,
    fit_step_model,
    samples_from_ticks,
    write_model,
)
from footstep_opt.sim.loop import MujocoOptions, run_mujoco_episode

PRIOR = LoopModel(alip_height=0.88, dcm_height=(0.87, 0.97))
"""Starting model of the iteration (no in-step offset): a first fit of the two DCM gains
and the ALIP height on flat-ground walking (L = 0.2 and 0.4 m) of the earlier loop."""

TOLERANCE = {"alip_height_m": 0.03, "dcm_height_m": 0.05, "offset_m": 0.008}
"""How far a re-run calibration (another seed, one walk of 24 steps from the shipped model)
may land from the shipped model: ALIP height and DCM heights (m), and the first-step map's
deviation from the ALIP for a 0.3 x 0.28 m step at any phase (m). Written into the model
file; ``tests/test_calibration.py`` re-runs such a calibration and checks them."""


def collect(
    model: LoopModel, seed: int, n_steps: int, backend: str = "ipopt"
) -> tuple[list[StepSample], dict[str, Any]]:
    """Walk the calibration course of ``seed`` in MuJoCo with ``model``; the step samples.

    (The walk lives here, in the driver, and the model and its fit in
    :mod:`footstep_opt.sim.calibration`, which the MuJoCo loop reads: no import circle.)

    The first two steps from standing and the last step before a fall are left out.

    Returns
    -------
    samples : list of StepSample
    info : dict
        ``steps`` walked, ``failure`` (None or the reason).
    """
    course, T_cmd = calibration_course(seed, n_steps)
    params = ALIPParams(mass=MASS, height=model.alip_height)
    mpc = make_planner("mpc", backend, 4, params=params, approach="self", step_model=model)
    planner = CommandedTimingPlanner(mpc, T_cmd)
    ticks: list[tuple[int, float, np.ndarray, np.ndarray]] = []

    def on_tick(w) -> None:
        e = w.estimate
        if e is None or not w.walking:
            return
        rel = e.com[:2] - e.stance_pos[:2]
        Lp = e.L_contact
        ticks.append((w.step_idx, w.t_step, rel.copy(), np.array([Lp[1], -Lp[0]])))

    opts = MujocoOptions(alip=params, dcm_height=model.dcm_height)
    res = run_mujoco_episode(course, planner, seed, options=opts, tick_hook=on_tick)
    samples = samples_from_ticks(res.steps, ticks, period=0.04, lock=0.08)
    fail = res.summary["failure"]
    if fail is not None and samples:
        samples = samples[:-1]
    return samples[2:], {"steps": len(res.steps), "failure": fail and fail["reason"]}


def calibrate(
    seed: int,
    steps: int = 36,
    episodes: int = 2,
    iterations: int = 2,
    prior: LoopModel | None = None,
    progress: bool = False,
) -> tuple[LoopModel, dict[str, Any]]:
    """Fit the model; returns ``(model, stats)`` (``stats`` as written in ``[fit]``).

    Parameters
    ----------
    seed : int
        Episode ``e`` of the calibration walk uses course seed ``1000 seed + e``.
    steps : int
        Commanded steps per walk (after the 6 approach steps).
    episodes : int
        Walks per iteration (their steps are pooled).
    iterations : int
        Walk-and-fit rounds, each walking with the previous round's model.
    prior : LoopModel, optional
        The model of the first walk (default :data:`PRIOR`).
    """
    model = prior or PRIOR
    history = []
    for it in range(iterations):
        samples, walks = [], []
        for e in range(episodes):
            s, info = collect(model, 1000 * seed + e, steps)
            samples += s
            walks.append(info)
            if progress:
                print(
                    f"calibrate: round {it + 1}/{iterations}, walk {e + 1}/{episodes}: "
                    f"{info['steps']} steps, {len(s)} used"
                    + (f" (ended: {info['failure']})" if info["failure"] else ""),
                    file=sys.stderr,
                )
        if len(samples) < 10:
            raise RuntimeError(f"calibration: only {len(samples)} usable steps in round {it + 1}")
        model, stats = fit_step_model(samples)
        history.append({"alip_height_m": model.alip_height, "walk_failures": sum(
            1 for w in walks if w["failure"])})  # fmt: skip
    stats.update(
        seed=int(seed),
        walks_per_round=int(episodes),
        steps_per_walk=int(steps),
        rounds=int(iterations),
        commanded_L_m=list(CAL_L),
        commanded_W_m=list(CAL_W),
        commanded_T_s=list(CAL_T),
        walk_failures_last_round=history[-1]["walk_failures"],
        alip_height_by_round_m=[h["alip_height_m"] for h in history],
        tolerance_alip_height_m=TOLERANCE["alip_height_m"],
        tolerance_dcm_height_m=TOLERANCE["dcm_height_m"],
        tolerance_offset_m=TOLERANCE["offset_m"],
    )
    return replace(model, fit=stats), stats


def run_calibrate(seed: int, out: str | Path, progress: bool = False, **kw: Any) -> Path:
    """:func:`calibrate` and write the model file ``out``."""
    model, _ = calibrate(seed, progress=progress, **kw)
    cmd = f"footstep-opt calibrate --seed {seed} --out {Path(out).name}"
    if kw:
        cmd += " (" + ", ".join(f"{k}={v}" for k, v in kw.items()) + ")"
    return write_model(out, model, header=f"written by {cmd}\nsee footstep_opt/sim/calibration.py")


def compare_models(a: LoopModel, b: LoopModel) -> dict[str, float]:
    """Largest differences between two models (m): ALIP height, DCM heights, offsets."""
    t = np.union1d(a.offset_phase, b.offset_phase)
    da = np.array([a.offset(x, 1) for x in t])
    db = np.array([b.offset(x, 1) for x in t])
    ga = np.array([a.u_gain(x) for x in t])
    gb = np.array([b.u_gain(x) for x in t])
    return {
        "alip_height_m": abs(a.alip_height - b.alip_height),
        "dcm_height_m": float(np.max(np.abs(np.subtract(a.dcm_height, b.dcm_height)))),
        # the first-step map's deviation from the ALIP for a 0.3 m, 0.28 m step
        "offset_m": float(np.max(np.abs(da - db + (ga - gb) * [0.3, 0.28]))),
    }
