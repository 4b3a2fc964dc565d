"""Walking controller for the MuJoCo Digit: standing, weight shift, ALIP stepping.

The walker composes the estimator, the phase variable (19), (20), the swing trajectory and
the whole-body QP. Foot placement is delegated to a planner
(:class:`~footstep_opt.closed_loop.PlannerLike`, the protocol of both loops):

* ``plan(inp: PlannerInput) -> StepPlan``: called at the start of every step and then every
  ``planner_period`` (40 ms) of step time; its ``touchdown_world`` and ``T`` (duration of the
  current step from its start) drive the swing foot and the phase;
* ``reset(course)``: called once at the start of :meth:`Walker.run` with the walker's
  ``course``.

While walking, the stance ankle pitch and roll torques are constrained to zero (the ALIP
assumption: the contact wrench has no moment about the ankle), so the CoM moves freely as an
ALIP about the stance foot and is controlled through foot placement only. In double support
(standing, weight shift) the ankles are torque controlled.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from footstep_opt.alip import (
    ALIPParams,
    plan_cop_offset,
)
from footstep_opt.closed_loop import PlannerLike
from footstep_opt.sim.estimation import StateEstimator, TouchdownDetector
from footstep_opt.sim.model import WARNING_NAMES, DigitModel, WarningReader, side_name
from footstep_opt.sim.phase import PhaseVariable
from footstep_opt.sim.settings import WalkerConfig, WBCGains
from footstep_opt.sim.swing import SwingTrajectory
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController
from footstep_opt.terrain import Course
from footstep_opt.types import PlannerInput, StepPlan


@dataclass
class WalkStep:
    """One completed step (world frame, m, s)."""

    step: int
    swing_side: int
    stance_world: np.ndarray
    touchdown_world: np.ndarray
    planned_world: np.ndarray
    planned_T: float
    actual_T: float
    z0: np.ndarray
    """Initial DCM of the step in its stance frame (measured at its first tick), m."""


@dataclass
class WalkResult:
    """Outcome of :meth:`Walker.run`.

    Attributes
    ----------
    steps : list[WalkStep]
        Completed steps in order.
    fell : bool
        True when a fall (or a non-foot contact or a too long step) ended the run.
    failure : str or None
        Reason of the failure.
    sim_time : float
        Simulated time, s.
    wall_time : float
        Wall time of the loop, s.
    timing : dict[str, float]
        Wall time per part, s: ``sim`` (mj_step1 + mj_step2), ``estimator``, ``wbc_build``,
        ``wbc_solve``, ``planner``, ``other``.
    ticks : int
        Control ticks (1 kHz).
    log : dict[str, np.ndarray]
        ``t`` (s), ``pelvis`` (x, y, z, m), ``tilt`` (rad), ``com`` (m), ``xi`` (stance
        frame, m; zeros in double support), ``phase`` (0: stand, 1: shift, 2: walk).
    wbc_failures : int
        QP solves without a usable solution.
    unstable_tick : int or None
        The tick (1-based) at which MuJoCo raised a warning (bad ``qpos``/``qvel``/``qacc``,
        a full contact or constraint buffer ...): the run ended there with failure
        ``"simulation unstable: ..."``; None otherwise.
    """

    steps: list[WalkStep]
    fell: bool
    failure: str | None
    sim_time: float
    wall_time: float
    timing: dict[str, float]
    ticks: int
    log: dict[str, np.ndarray] = field(default_factory=dict)
    wbc_failures: int = 0
    unstable_tick: int | None = None

    @property
    def realtime_factor(self) -> float:
        """Simulated time over wall time."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else float("inf")


def _smooth(s: float) -> tuple[float, float]:
    """Quintic blend on [0, 1] and its derivative."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


class Walker:
    """Standing, weight shift and ALIP stepping with externally planned footsteps.

    Parameters
    ----------
    dm : DigitModel
        The robot; :meth:`run` resets it to the standing pose.
    planner : PlannerLike
        Gives ``StepPlan`` (touchdown world position, duration) from ``PlannerInput``.
    params : ALIPParams, optional
        ALIP parameters (default: robot mass, height ``config.com_height``).
    config : WalkerConfig, optional
    gains : WBCGains, optional
    dcm_height : (float, float), optional
        Per-axis heights of the estimator's DCM (:class:`StateEstimator`); None:
        ``params.height``.
    course : Course, optional
        Passed to ``planner.reset`` at the start of :meth:`run` (None: a walk without a
        course, e.g. stepping in place with a planner that needs none).
    """

    def __init__(
        self,
        dm: DigitModel,
        planner: PlannerLike,
        params: ALIPParams | None = None,
        config: WalkerConfig | None = None,
        gains: WBCGains | None = None,
        dcm_height: tuple[float, float] | None = None,
        course: Course | None = None,
    ) -> None:
        self.dm = dm
        self.planner = planner
        self.course = course
        self.cfg = config if config is not None else WalkerConfig()
        self.params = (
            params if params is not None else ALIPParams(mass=dm.mass, height=self.cfg.com_height)
        )
        self.gains = gains
        self.dcm_height = dcm_height
        self.estimate = None
        """The last single-support state estimate (:class:`StateEstimator`), for recording."""

    # ---------------------------------------------------------------------------------
    def run(
        self,
        n_steps: int,
        stand_time: float | None = None,
        callback=None,
        on_touchdown=None,
        final_stand: float = 0.0,
    ) -> WalkResult:
        """Simulate from standing until ``n_steps`` steps are completed or a fall.

        Parameters
        ----------
        n_steps : int
            Steps to take; 0 means only stand for ``stand_time``.
        stand_time : float, optional
            With ``n_steps == 0``: how long to stand, s.
        callback : callable, optional
            ``callback(walker, phase_name)`` every tick after the physics step (for pushes:
            set ``dm.data.xfrc_applied``; for recording). It may return True to stop. The
            walker's attributes ``walking``, ``t_step`` (s), ``step_idx``, ``side`` (swing
            side) and ``steps`` describe the current step.
        on_touchdown : callable, optional
            ``on_touchdown(walker, record) -> str | None`` after each detected touchdown;
            a string ends the run with that failure reason.
        final_stand : float
            After the last step, stand in double support this long (s; 0: end at the last
            touchdown): both feet in contact, ankles torque controlled, the CoM driven to
            the middle of the feet at rest. ``final`` is True meanwhile and
            ``final_stand_s`` is the time stood (s).
        """
        cfg, dm = self.cfg, self.dm
        m, d = dm.model, dm.data
        dt = dm.dt
        dm.reset_standing(com_height=cfg.com_height, stance_width=cfg.stance_width)
        q0 = d.qpos.copy()
        wbc = WholeBodyController(dm, gains=self.gains, q_nominal=q0)
        self.wbc = wbc
        self.cmd = None
        est = StateEstimator(dm, self.params, self.dcm_height)
        self.est = est
        self.planner.reset(self.course)
        h0 = float(d.qpos[2])
        drop = 0.0  # long-step pelvis lowering (m)
        torso_R = np.eye(3)
        flat_R = np.eye(3)
        com0 = d.subtree_com[dm.pelvis_body][:2].copy()
        detector = TouchdownDetector(dm.mass * dm.g)

        timing = dict.fromkeys(("sim", "estimator", "planner", "other"), 0.0)
        steps: list[WalkStep] = []
        self.steps = steps
        self.walking, self.t_step, self.step_idx, self.side = False, 0.0, 0, cfg.first_swing
        self.final = False
        self.final_stand_s = 0.0
        final, t_final0 = False, 0.0
        self.z0 = np.zeros(2)
        logs: dict[str, list] = {
            k: [] for k in ("t", "pelvis", "tilt", "com", "xi", "phase", "cop")
        }
        cop = np.zeros(2)  # ankle-strategy CoP offset of the current step (world, m)
        band = np.asarray(cfg.ankle_band, dtype=float)
        cop_lim = np.asarray(cfg.cop_limit, dtype=float)
        self.ankle_ticks = 0
        """Single-support ticks with the ankle strategy's CoP offset active."""
        self.ankle_limit_ticks = 0
        """Single-support ticks on which the stance ankle's joint limit carried a moment
        (with zero ankle torque the only way the stance ankle pushes)."""
        self.cop = cop
        """The current CoP offset of the ankle strategy (world x, y from the sole centre), m."""
        fell, failure = False, None
        unstable_tick: int | None = None
        warnings = WarningReader(d)  # MuJoCo's warnings, read every tick (autoreset off)
        warn0 = warnings.counts()

        # first stance foot and the CoM target of the weight shift
        side = cfg.first_swing  # swing side
        stance = side_name(-side)
        swing = side_name(side)
        p_st = dm.foot_pos(stance).copy()
        p_sw = dm.foot_pos(swing).copy()
        shift_target = p_st[:2] + np.array([0.0, side * cfg.shift_offset])
        shift_target[0] = com0[0]

        if n_steps > 0:
            t_total = cfg.t_settle + cfg.t_shift + cfg.t_unload
        else:
            t_total = float(stand_time or 0.0)
        walking = False
        t = 0.0
        t_step = 0.0
        next_plan = 0.0
        step_idx = 0
        phase = PhaseVariable(0.5)
        traj: SwingTrajectory | None = None
        plan: StepPlan | None = None
        z0 = np.zeros(2)
        v_lift = np.zeros(2)
        stance_world = p_st.copy()
        xi = np.zeros(2)
        ticks = 0
        wall0 = time.perf_counter()
        f_load = cfg.stance_load * dm.mass * dm.g  # N, stance foot in single support
        cmd = WBCCommand(
            contact=np.array([True, True]),
            zero_ankle=np.array([False, False]),
            pelvis_height=h0,
            torso_R=torso_R,
            com_xy=com0.copy(),
            com_xy_vel=np.zeros(2),
        )
        while True:
            ta = time.perf_counter()
            mujoco.mj_step1(m, d)
            tb = time.perf_counter()
            timing["sim"] += tb - ta
            phase_id = 2 if walking else (0 if t < cfg.t_settle else 1)

            if final:
                # ---------------- standing after the last step ----------------
                cmd.com_xy = 0.5 * (dm.foot_pos("left")[:2] + dm.foot_pos("right")[:2])
                cmd.com_xy_vel = np.zeros(2)
                cmd.f_max = np.array([2000.0, 2000.0])
                cmd.f_min[:] = 0.0
                cmd.contact[:] = True
                cmd.zero_ankle[:] = False
                cmd.cop_active[:] = False
                cmd.swing_side = None
            elif not walking:
                # ---------------- double support ----------------
                s, ds = _smooth((t - cfg.t_settle) / cfg.t_shift)
                cmd.com_xy = com0 + s * (shift_target - com0) if n_steps > 0 else com0
                cmd.com_xy_vel = (ds / cfg.t_shift) * (shift_target - com0) if n_steps else None
                fmax = np.array([2000.0, 2000.0])
                t_unl0 = cfg.t_settle + cfg.t_shift
                if n_steps > 0 and t > t_unl0:
                    r = min((t - t_unl0) / cfg.t_unload, 1.0)
                    fmax[0 if swing == "left" else 1] = (1.0 - r) * dm.mass * dm.g + 1.0
                cmd.f_max = fmax
                cmd.f_min[:] = 0.0
                cmd.contact[:] = True
                cmd.zero_ankle[:] = False
                cmd.cop_active[:] = False
                cmd.swing_side = None
            else:
                # ---------------- single support (ALIP) ----------------
                tc = time.perf_counter()
                e = est.estimate(stance)
                self.estimate = e
                xi = e.xi
                td_ = time.perf_counter()
                timing["estimator"] += td_ - tc
                if t_step == 0.0:
                    z0 = xi.copy()
                    self.z0 = z0
                    v_lift = cfg.swing_follow * np.asarray(e.com_vel, dtype=float)[:2]
                # plan lock: the planner is not called in the last ``plan_lock`` s before the
                # planned touchdown time (the swing foot cannot follow late changes of target
                # and T), nor once T is reached (as in the ROM loop, a touchdown due at a
                # planner tick happens first); if the foot is still in the air
                # ``late_replan`` after T, planning resumes
                lock = max(cfg.plan_lock, 0.5 * dt)
                due = plan is not None and plan.T - lock <= t_step < plan.T + cfg.late_replan
                if t_step >= next_plan - 1e-9 and not due:
                    # the swing foot's state, for a planner that bounds step 1 by its reach
                    # (Jfoot of the last WBC tick: one tick old)
                    inp = PlannerInput(
                        step=step_idx,
                        t=t_step,
                        stance_world=stance_world[:2].copy(),
                        xi=xi.copy(),
                        swing_side=side,
                        swing_world=dm.foot_pos(swing)[:2].copy(),
                        swing_vel=wbc.Jfoot[swing][:2] @ d.qvel,
                    )
                    new_plan = self.planner.plan(inp)
                    if new_plan is not None and np.all(np.isfinite(new_plan.touchdown_world)):
                        plan = new_plan
                    if plan is None:
                        raise RuntimeError("planner gave no usable first plan")
                    target = np.array(
                        [plan.touchdown_world[0], plan.touchdown_world[1], dm.ground_z]
                    )
                    if traj is None:
                        phase.reset(plan.T)
                        traj = SwingTrajectory(
                            p_sw,
                            target,
                            apex=cfg.apex,
                            z_td_offset=-cfg.td_depth,
                            td_slope=cfg.td_slope,
                            v0_tau=v_lift * plan.T,
                            xy_end=cfg.swing_xy_end,
                        )
                    else:
                        # past tau = 1 (late foot) the phase keeps its last rate: an update
                        # from tau > 1 would give a negative rate (19), (20) and a swing
                        # target running back up (or to -inf in the late descent)
                        if phase.tau(t_step) < 1.0:
                            phase.update(t_step, plan.T)
                        traj.retarget(phase.tau(t_step), target)
                    if cfg.ankle_strategy:
                        cop = plan_cop_offset(
                            plan.extra, plan.T - t_step, self.params.lam, band, cop_lim
                        )
                    next_plan += cfg.planner_period
                    timing["planner"] += time.perf_counter() - td_
                tau = phase.tau(t_step)
                taud = phase.rate()
                pos, vel, acc = traj.evaluate(tau, taud)
                if tau > 1.0:
                    late = (tau - 1.0) / taud
                    v_late = max(cfg.late_descent_speed, -cfg.td_slope * taud)
                    pos[2] = traj.z_td - v_late * late
                    vel[2] = -v_late
                cmd.swing_side = swing
                cmd.swing_pos, cmd.swing_vel, cmd.swing_acc = pos, vel, acc
                cmd.swing_R = flat_R
                cmd.com_xy = None
                cmd.contact[0] = stance == "left"
                cmd.contact[1] = stance == "right"
                cmd.zero_ankle[:] = True
                ist = 0 if stance == "left" else 1
                cmd.cop_active[:] = False
                if cfg.ankle_strategy and np.any(cop != 0.0):
                    cmd.cop_active[ist] = True
                    cmd.cop[ist] = cop
                    self.ankle_ticks += 1
                cmd.f_max = np.array([2000.0, 2000.0])
                cmd.f_min[:] = 0.0
                cmd.f_min[ist] = f_load
                if cfg.long_step_drop > 0.0:
                    ux = abs(float(plan.touchdown_world[0]) - float(stance_world[0]))
                    want = min(
                        cfg.long_step_drop * max(ux - cfg.long_step, 0.0), cfg.long_step_drop_max
                    )
                    rate = (want - drop) / cfg.long_step_tc
                    drop += rate * dt
                    cmd.pelvis_height = h0 - drop
                    cmd.pelvis_height_vel = -rate

            self.cmd = cmd
            tau_cmd = wbc.compute(cmd)
            d.ctrl[:] = tau_cmd
            te = time.perf_counter()
            mujoco.mj_step2(m, d)
            est.read_contacts()
            if walking and dm.ankle_limit_active(stance):
                self.ankle_limit_ticks += 1
            tf = time.perf_counter()
            timing["sim"] += tf - te
            ticks += 1
            t += dt

            # torso tilt from the pelvis z axis (logged, and a fall criterion below)
            tilt = float(np.arccos(min(max(float(d.xmat[dm.pelvis_body, 8]), -1.0), 1.0)))
            if ticks % cfg.log_every == 0:
                logs["t"].append(t)
                logs["pelvis"].append(d.qpos[:3].copy())
                logs["tilt"].append(tilt)
                logs["com"].append(d.subtree_com[dm.pelvis_body].copy())
                logs["xi"].append(xi.copy() if walking else np.zeros(2))
                logs["phase"].append(phase_id)
                logs["cop"].append(cop.copy() if walking else np.zeros(2))

            # ---------------- events ----------------
            hz = d.qpos[2] - dm.ground_z
            # a sum is finite exactly when every term is (short of overflow at ~1e308)
            if warnings.any_above(warn0) or not (
                math.isfinite(d.qpos.sum()) and math.isfinite(d.qvel.sum())
            ):
                warn = warnings.counts()
                names = [WARNING_NAMES[i] for i in np.flatnonzero(warn > warn0)]
                fell, unstable_tick = True, ticks
                failure = (
                    f"simulation unstable: {', '.join(names) or 'non-finite state'} at tick "
                    f"{ticks} (t = {t:.3f} s)"
                )
            elif hz < cfg.fall_height:
                fell, failure = True, f"fell: pelvis height {hz:.3f} m < {cfg.fall_height} m"
            elif tilt > cfg.fall_tilt:
                fell, failure = True, f"fell: torso tilt {tilt:.3f} rad > {cfg.fall_tilt} rad"
            elif est.self_contact:
                fell, failure = True, "fell: self-collision"
            elif est.other_contact:
                fell, failure = True, "fell: non-foot contact"
            self.walking, self.t_step, self.step_idx, self.side = walking, t_step, step_idx, side
            self.cop = cop
            if callback is not None and callback(self, phase_id):
                break
            if fell:
                break

            if final:
                self.final_stand_s = t - t_final0
                if self.final_stand_s >= final_stand - 1e-9:
                    break
                continue
            if not walking:
                if t >= t_total - 1e-9:
                    if n_steps == 0:
                        break
                    walking = True
                    t_step = 0.0
                    next_plan = 0.0
                    traj = None
                    p_sw = dm.foot_pos(swing).copy()
                    stance_world = dm.foot_pos(stance).copy()
                    detector.reset(in_contact=est.foot_force[0 if swing == "left" else 1] > 0)
                continue

            t_step += dt
            fsw = est.foot_force[0 if swing == "left" else 1]
            if detector.update(fsw, phase.tau(t_step)):
                td = dm.foot_pos(swing).copy()
                steps.append(
                    WalkStep(
                        step=step_idx,
                        swing_side=side,
                        stance_world=stance_world[:2].copy(),
                        touchdown_world=td[:2].copy(),
                        planned_world=np.asarray(plan.touchdown_world, dtype=float)[:2].copy(),
                        planned_T=float(plan.T),
                        actual_T=t_step,
                        z0=z0.copy(),
                    )
                )
                step_idx += 1
                if on_touchdown is not None:
                    why = on_touchdown(self, steps[-1])
                    if why:
                        fell, failure = False, str(why)
                        break
                if step_idx >= n_steps:
                    if final_stand <= 0.0:
                        break
                    walking, final, t_final0 = False, True, t
                    self.walking, self.final = False, True
                    continue
                # new step: the old swing foot is the stance foot
                side = -side
                stance, swing = swing, stance
                stance_world = td.copy()
                p_sw = dm.foot_pos(swing).copy()
                t_step = 0.0
                next_plan = 0.0
                traj = None
                plan = None
                cop = np.zeros(2)
                detector.reset(in_contact=True)
            elif t_step > cfg.max_step_time:
                fell, failure = True, f"step too long: no touchdown after {t_step:.2f} s"
                break

        wall = time.perf_counter() - wall0
        timing["wbc_build"] = wbc.timing["build"]
        timing["wbc_solve"] = wbc.timing["solve"]
        timing["other"] = wall - sum(timing.values())
        log = {k: np.asarray(v) for k, v in logs.items()}
        return WalkResult(
            steps=steps,
            fell=fell,
            failure=failure,
            sim_time=t,
            wall_time=wall,
            timing=timing,
            ticks=ticks,
            log=log,
            wbc_failures=wbc.fail_count,
            unstable_tick=unstable_tick,
        )
