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
from footstep_opt.planner import PAPER_BETA_BASE, make_planner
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
from footstep_opt.sim.settings import loop_settings

PRIOR = LoopModel(alip_height=0.88, dcm_height=(0.87, 0.97))
"""Starting model of the iteration (no in-step offset): a first fit of the two DCM gains
and the ALIP height on flat-ground walking (L = 0.2 and 0.4 m) of the earlier loop."""

TOLERANCE = {
    "alip_height_m": 0.03,
    "dcm_height_m": 0.05,
    "offset_m": 0.008,
    "placement_margin_m": 0.005,
}
"""How far a re-run calibration (another seed, one walk of 24 steps from the shipped model)
may land from the shipped model: ALIP height and DCM heights (m), the first-step map's
deviation from the ALIP for a 0.3 x 0.28 m step at any phase (m), and the placement margin
per axis (m). Written into the model file; ``tests/test_calibration.py`` re-runs such a
calibration and checks them."""

TRACK_PUSHES = "random:4:25:150"
"""Pushes of the tracking walks (:func:`track`): four per walk, 25-150 N (the range of the
paper's pushes), 0.1 s each, at random steps and directions."""

TRACK_QUANTILE = 0.99
"""The placement margin per axis is this quantile of the touchdown tracking error
``|touchdown - last plan|`` over the tracking walks' steps."""

CAL_BETA_BASE = PAPER_BETA_BASE
"""Step weight base of the calibration's planners (the commanded walk and the tracking
walks): the paper's 10, which the shipped model was calibrated with, fixed so that a
change of the planner's default does not move the model (``calibrate --beta-base``)."""

TRACK_DROP = 2
"""Steps before the end of a tracking walk that ended early (a fall or the viability
check) that are left out: they belong to the failure, not to the controller's tracking."""


def collect(
    model: LoopModel,
    seed: int,
    n_steps: int,
    backend: str = "ipopt",
    beta_base: float = CAL_BETA_BASE,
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
    mpc = make_planner(
        "mpc", backend, 4, params=params, approach="self", step_model=model, beta_base=beta_base
    )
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


def track(
    model: LoopModel,
    seed: int,
    n_steps: int,
    pushes: str = TRACK_PUSHES,
    backend: str = "ipopt",
    beta_base: float = CAL_BETA_BASE,
) -> tuple[np.ndarray, dict[str, Any]]:
    """A tracking walk: how far the controller lands from the planner's last plan.

    The calibration course of ``seed`` (flat ground, random commanded L and W) walked by
    the plain MPC (the paper's weights, :data:`CAL_BETA_BASE`, the course's 0.2 x 0.1 m
    boxes, which bind after
    a push) with ``model`` and the random ``pushes`` of ``seed``: the perturbed, short and
    fast steps where a plan sits on its box edge. No scored course is used.

    Returns
    -------
    errors : (n, 2) array
        ``touchdown - last plan`` (x, y) per step, m, without the last :data:`TRACK_DROP`
        steps of a walk that ended early.
    info : dict
        ``steps`` walked, ``failure`` (None or the reason).
    """
    from footstep_opt.terrain import with_random_pushes

    course, _ = calibration_course(seed, n_steps)
    course = with_random_pushes(course, pushes, seed)
    params = ALIPParams(mass=MASS, height=model.alip_height)
    mpc = make_planner("mpc", backend, 4, params=params, step_model=model, beta_base=beta_base)
    opts = MujocoOptions(alip=params, dcm_height=model.dcm_height)
    res = run_mujoco_episode(course, mpc, seed, options=opts)
    e = np.array(
        [[r.touchdown_x - r.planned_x, r.touchdown_y - r.planned_y] for r in res.steps]
    ).reshape(-1, 2)
    fail = res.summary["failure"]
    if fail is not None:
        e = e[: max(len(e) - TRACK_DROP, 0)]
    return e, {"steps": len(res.steps), "failure": fail and fail["reason"]}


def placement_margin_fit(errors: np.ndarray) -> tuple[tuple[float, float], dict[str, Any]]:
    """The placement margin (x, y), m: the :data:`TRACK_QUANTILE` quantile of the absolute
    touchdown tracking errors per axis, and its statistics for ``[fit]``."""
    a = np.abs(np.asarray(errors, dtype=float).reshape(-1, 2))
    if len(a) == 0:
        return (0.0, 0.0), {"placement_steps": 0}
    q = np.quantile(a, TRACK_QUANTILE, axis=0)
    stats = {
        "placement_steps": int(len(a)),
        "placement_quantile": TRACK_QUANTILE,
        "placement_pushes": TRACK_PUSHES,
        "placement_tracking_rms_m": [float(v) for v in np.sqrt((a**2).mean(axis=0))],
        "placement_tracking_p95_m": [float(v) for v in np.quantile(a, 0.95, axis=0)],
        "placement_tracking_max_m": [float(v) for v in a.max(axis=0)],
    }
    return (float(q[0]), float(q[1])), stats


def calibrate(
    seed: int,
    steps: int = 36,
    episodes: int = 2,
    iterations: int = 2,
    prior: LoopModel | None = None,
    progress: bool = False,
    track_walks: int = 4,
    beta_base: float = CAL_BETA_BASE,
) -> tuple[LoopModel, dict[str, Any]]:
    """Fit the model; returns ``(model, stats)`` (``stats`` as written in ``[fit]``).

    After the rounds, ``track_walks`` pushed tracking walks (:func:`track`, course seeds
    ``1000 seed + 500 + w``) with the fitted model give the placement margin
    (:func:`placement_margin_fit`; 0 walks: the margin of ``prior``).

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
    beta_base : float
        Step weight base of the calibration's planners (default :data:`CAL_BETA_BASE`).
    """
    model = prior or PRIOR
    history = []
    for it in range(iterations):
        samples, walks = [], []
        for e in range(episodes):
            s, info = collect(model, 1000 * seed + e, steps, beta_base=beta_base)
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
        margin = model.placement_margin
        model, stats = fit_step_model(samples)
        model = replace(model, placement_margin=margin)
        history.append({"alip_height_m": model.alip_height, "walk_failures": sum(
            1 for w in walks if w["failure"])})  # fmt: skip
    if track_walks > 0:
        errs, fails = [], 0
        for w in range(track_walks):
            e, info = track(model, 1000 * seed + 500 + w, steps, beta_base=beta_base)
            errs.append(e)
            fails += info["failure"] is not None
            if progress:
                print(
                    f"calibrate: tracking walk {w + 1}/{track_walks}: {info['steps']} steps, "
                    f"{len(e)} used" + (f" (ended: {info['failure']})" if info["failure"] else ""),
                    file=sys.stderr,
                )
        margin, mstats = placement_margin_fit(np.vstack(errs))
        model = replace(model, placement_margin=margin)
        stats.update(mstats, placement_walks=int(track_walks), placement_walks_ended=fails)
    stats.update(
        **loop_settings(),
        seed=int(seed),
        planner_beta_base=float(beta_base),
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
        tolerance_placement_margin_m=TOLERANCE["placement_margin_m"],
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
        "placement_margin_m": float(
            np.max(np.abs(np.subtract(a.placement_margin, b.placement_margin)))
        ),
    }
