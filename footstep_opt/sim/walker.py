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
from footstep_opt.closed_loop import Perturbation, PlannerLike
from footstep_opt.sim.active_set import equalities_only, state_from_multipliers
from footstep_opt.sim.estimation import StateEstimator, TouchdownDetector
from footstep_opt.sim.model import WARNING_NAMES, DigitModel, WarningReader, side_name
from footstep_opt.sim.phase import PhaseVariable
from footstep_opt.sim.settings import WalkerConfig, WBCGains
from footstep_opt.sim.swing import SwingTrajectory
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController
from footstep_opt.sim.wbc_kernels import all_finite, mark_equalities
from footstep_opt.terrain import Course
from footstep_opt.types import PlannerInput, StepPlan

TIMING_PARTS = ("sim", "contacts", "estimator", "command", "planner", "checks", "monitor")
"""The walker's timed parts of a tick (:attr:`WalkResult.timing`, s), besides the
controller's ``wbc_build`` and ``wbc_solve`` and the remainder ``other``."""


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
        Wall time per part, s: ``sim`` (mj_step1 + mj_step2), ``contacts`` (the contact
        forces and checks after a step), ``estimator``, ``command`` (the phase's task
        references: swing trajectory, CoM shift), ``planner``, ``wbc_build``, ``wbc_solve``,
        ``checks`` (the log and the fall checks), ``monitor`` (the per-tick callback:
        pushes, the initial-DCM check, trace, video) and ``other`` (the rest).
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
    perturbation : Perturbation, optional
        A trial's offset of the standing state (:class:`footstep_opt.closed_loop.Perturbation`):
        :meth:`run` shifts the standing robot horizontally by its ``position`` and gives the
        pelvis its ``velocity``; None: the unperturbed start (trial 0).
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
        perturbation: Perturbation | None = None,
    ) -> None:
        self.dm = dm
        self.perturbation = perturbation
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
            ``callback(walker, phase_id)`` every tick after the physics step (``phase_id``
            0: standing, 1: weight shift, 2: walking, as in the log; for pushes:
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
        s = self._start(n_steps, stand_time)
        while True:
            self._command(s)
            self._physics(s)
            # the current step as the callback sees it
            self.walking, self.t_step, self.step_idx = s.walking, s.t_step, s.step_idx
            self.side, self.cop = s.side, s.cop
            if callback is not None:
                tm = time.perf_counter()
                stop = callback(self, s.phase_id)
                s.timing["monitor"] += time.perf_counter() - tm
                if stop:
                    break
            if s.fell:
                break
            if s.final:
                self.final_stand_s = s.t - s.t_final0
                if self.final_stand_s >= final_stand - 1e-9:
                    break
                continue
            if not s.walking:
                if s.t >= s.t_total - 1e-9:
                    if n_steps == 0:
                        break
                    self._start_walking(s)
                continue
            if self._advance(s, n_steps, on_touchdown, final_stand):
                break
        return self._result(s)

    def _start(self, n_steps: int, stand_time: float | None) -> _WalkState:
        """Reset the robot to the standing pose and build the run's controller state."""
        cfg, dm = self.cfg, self.dm
        d = dm.data
        dm.reset_standing(com_height=cfg.com_height, stance_width=cfg.stance_width)
        if self.perturbation is not None:  # a trial: the whole robot moved, pelvis moving
            d.qpos[0:2] += self.perturbation.position
            d.qvel[0:2] += self.perturbation.velocity
            mujoco.mj_forward(dm.model, d)
        q0 = d.qpos.copy()
        wbc = WholeBodyController(dm, gains=self.gains, q_nominal=q0)
        self.wbc = wbc
        self.cmd = None
        est = StateEstimator(dm, self.params, self.dcm_height)
        self.est = est
        self.planner.reset(self.course)
        s = _WalkState()
        s.wbc, s.est = wbc, est
        s.h0 = float(d.qpos[2])
        s.drop = 0.0  # long-step pelvis lowering (m)
        torso_R = np.eye(3)
        s.flat_R = np.eye(3)
        s.com0 = d.subtree_com[dm.pelvis_body][:2].copy()
        s.detector = TouchdownDetector(dm.mass * dm.g)

        s.timing = dict.fromkeys(TIMING_PARTS, 0.0)
        s.steps = []
        self.steps = s.steps
        self.walking, self.t_step, self.step_idx, self.side = False, 0.0, 0, cfg.first_swing
        self.final = False
        self.final_stand_s = 0.0
        s.final, s.t_final0 = False, 0.0
        self.z0 = np.zeros(2)
        s.logs = {k: [] for k in ("t", "pelvis", "tilt", "com", "xi", "phase", "cop")}
        s.cop = np.zeros(2)  # ankle-strategy CoP offset of the current step (world, m)
        s.band = np.asarray(cfg.ankle_band, dtype=float)
        s.cop_lim = np.asarray(cfg.cop_limit, dtype=float)
        self.ankle_ticks = 0
        """Single-support ticks with the ankle strategy's CoP offset active."""
        self.ankle_limit_ticks = 0
        """Single-support ticks on which the stance ankle's joint limit carried a moment
        (with zero ankle torque the only way the stance ankle pushes)."""
        self.cop = s.cop
        """The current CoP offset of the ankle strategy (world x, y from the sole centre), m."""
        s.fell, s.failure = False, None
        s.unstable_tick = None
        s.warnings = WarningReader(d)  # MuJoCo's warnings, read every tick (autoreset off)
        s.warn0 = s.warnings.counts()
        # MjData's fixed-size arrays, viewed once (each attribute access builds a new view)
        s.qpos, s.qvel, s.pelvis_xmat = d.qpos, d.qvel, d.xmat[dm.pelvis_body]

        # first stance foot and the CoM target of the weight shift
        side = cfg.first_swing  # swing side
        s.side = side
        s.stance = side_name(-side)
        s.swing = side_name(side)
        p_st = dm.foot_pos(s.stance).copy()
        s.p_sw = dm.foot_pos(s.swing).copy()
        s.shift_target = p_st[:2] + np.array([0.0, side * cfg.shift_offset])
        s.shift_target[0] = s.com0[0]

        s.n_steps = n_steps
        if n_steps > 0:
            s.t_total = cfg.t_settle + cfg.t_shift + cfg.t_unload
        else:
            s.t_total = float(stand_time or 0.0)
        s.walking = False
        s.t = 0.0
        s.t_step = 0.0
        s.next_plan = 0.0
        s.step_idx = 0
        s.phase = PhaseVariable(0.5)
        s.traj = None
        s.plan = None
        s.z0 = np.zeros(2)
        s.v_lift = np.zeros(2)
        s.stance_world = p_st.copy()
        s.xi = np.zeros(2)
        s.ticks = 0
        s.phase_id = 0
        s.wall0 = time.perf_counter()
        s.f_load = cfg.stance_load * dm.mass * dm.g  # N, stance foot in single support
        s.cmd = WBCCommand(
            contact=np.array([True, True]),
            zero_ankle=np.array([False, False]),
            pelvis_height=s.h0,
            torso_R=torso_R,
            com_xy=s.com0.copy(),
            com_xy_vel=np.zeros(2),
        )
        return s

    def _command(self, s: _WalkState) -> None:
        """First half of the physics step, then the whole-body command of the phase."""
        dm = self.dm
        ta = time.perf_counter()
        mujoco.mj_step1(dm.model, dm.data)
        tb = time.perf_counter()
        tm = s.timing
        tm["sim"] += tb - ta
        inner = tm["estimator"] + tm["planner"]
        s.phase_id = 2 if s.walking else (0 if s.t < self.cfg.t_settle else 1)
        if s.final:
            self._final_command(s)
        elif not s.walking:
            self._double_support_command(s)
        else:
            self._single_support_command(s)
        # the command's own time, without the estimator and planner calls it made
        tm["command"] += time.perf_counter() - tb - (tm["estimator"] + tm["planner"] - inner)

    def _final_command(self, s: _WalkState) -> None:
        """Standing after the last step: the CoM to the middle of the feet, at rest."""
        dm, cmd = self.dm, s.cmd
        cmd.com_xy = 0.5 * (dm.foot_pos("left")[:2] + dm.foot_pos("right")[:2])
        cmd.com_xy_vel = np.zeros(2)
        cmd.f_max = _F_MAX_FREE
        cmd.f_min[:] = 0.0
        cmd.contact[:] = True
        cmd.zero_ankle[:] = False
        cmd.cop_active[:] = False
        cmd.swing_side = None

    def _double_support_command(self, s: _WalkState) -> None:
        """Standing start: settle, shift the CoM over the first stance foot, unload the
        first swing foot."""
        cfg, dm, cmd = self.cfg, self.dm, s.cmd
        t, n_steps, com0, shift_target = s.t, s.n_steps, s.com0, s.shift_target
        sm, ds = _smooth((t - cfg.t_settle) / cfg.t_shift)
        cmd.com_xy = com0 + sm * (shift_target - com0) if n_steps > 0 else com0
        cmd.com_xy_vel = (ds / cfg.t_shift) * (shift_target - com0) if n_steps else None
        fmax = np.array([2000.0, 2000.0])
        t_unl0 = cfg.t_settle + cfg.t_shift
        if n_steps > 0 and t > t_unl0:
            r = min((t - t_unl0) / cfg.t_unload, 1.0)
            fmax[0 if s.swing == "left" else 1] = (1.0 - r) * dm.mass * dm.g + 1.0
        cmd.f_max = fmax
        cmd.f_min[:] = 0.0
        cmd.contact[:] = True
        cmd.zero_ankle[:] = False
        cmd.cop_active[:] = False
        cmd.swing_side = None

    def _single_support_command(self, s: _WalkState) -> None:
        """Single support (ALIP): estimate, re-plan when due, the swing-foot reference and
        the stance foot's contact command."""
        cfg, dm, cmd, t_step = self.cfg, self.dm, s.cmd, s.t_step
        tc = time.perf_counter()
        e = s.est.estimate(s.stance)
        self.estimate = e
        s.xi = e.xi
        td_ = time.perf_counter()
        s.timing["estimator"] += td_ - tc
        if t_step == 0.0:
            s.z0 = s.xi.copy()
            self.z0 = s.z0
            s.v_lift = cfg.swing_follow * np.asarray(e.com_vel, dtype=float)[:2]
        # plan lock: the planner is not called in the last ``plan_lock`` s before the
        # planned touchdown time (the swing foot cannot follow late changes of target
        # and T), nor once T is reached (as in the ROM loop, a touchdown due at a
        # planner tick happens first); if the foot is still in the air
        # ``late_replan`` after T, planning resumes
        lock = max(cfg.plan_lock, 0.5 * dm.dt)
        plan = s.plan
        due = plan is not None and plan.T - lock <= t_step < plan.T + cfg.late_replan
        if t_step >= s.next_plan - 1e-9 and not due:
            self._replan(s)
            s.timing["planner"] += time.perf_counter() - td_
        plan, phase, traj = s.plan, s.phase, s.traj
        tau = phase.tau(t_step)
        taud = phase.rate()
        pos, vel, acc = traj.evaluate(tau, taud)
        if tau > 1.0:
            late = (tau - 1.0) / taud
            v_late = max(cfg.late_descent_speed, -cfg.td_slope * taud)
            pos[2] = traj.z_td - v_late * late
            vel[2] = -v_late
        stance = s.stance
        cmd.swing_side = s.swing
        cmd.swing_pos, cmd.swing_vel, cmd.swing_acc = pos, vel, acc
        cmd.swing_R = s.flat_R
        cmd.com_xy = None
        cmd.contact[0] = stance == "left"
        cmd.contact[1] = stance == "right"
        cmd.zero_ankle[:] = True
        ist = 0 if stance == "left" else 1
        cmd.cop_active[:] = False
        cop = s.cop
        if cfg.ankle_strategy and np.any(cop != 0.0):
            cmd.cop_active[ist] = True
            cmd.cop[ist] = cop
            self.ankle_ticks += 1
        cmd.f_max = _F_MAX_FREE
        cmd.f_min[:] = 0.0
        cmd.f_min[ist] = s.f_load
        if cfg.long_step_drop > 0.0:
            ux = abs(float(plan.touchdown_world[0]) - float(s.stance_world[0]))
            want = min(cfg.long_step_drop * max(ux - cfg.long_step, 0.0), cfg.long_step_drop_max)
            rate = (want - s.drop) / cfg.long_step_tc
            s.drop += rate * dm.dt
            cmd.pelvis_height = s.h0 - s.drop
            cmd.pelvis_height_vel = -rate

    def _replan(self, s: _WalkState) -> None:
        """Call the planner and follow its plan: retarget the swing foot, re-slope the
        phase, update the ankle strategy's CoP offset."""
        cfg, dm, t_step = self.cfg, self.dm, s.t_step
        # the swing foot's state, for a planner that bounds step 1 by its reach
        # (Jfoot of the last WBC tick: one tick old)
        inp = PlannerInput(
            step=s.step_idx,
            t=t_step,
            stance_world=s.stance_world[:2].copy(),
            xi=s.xi.copy(),
            swing_side=s.side,
            swing_world=dm.foot_pos(s.swing)[:2].copy(),
            swing_vel=s.wbc.Jfoot[s.swing][:2] @ dm.data.qvel,
        )
        new_plan = self.planner.plan(inp)
        if new_plan is not None and np.all(np.isfinite(new_plan.touchdown_world)):
            s.plan = new_plan
        plan = s.plan
        if plan is None:
            raise RuntimeError("planner gave no usable first plan")
        target = np.array([plan.touchdown_world[0], plan.touchdown_world[1], dm.ground_z])
        phase = s.phase
        if s.traj is None:
            phase.reset(plan.T)
            s.traj = SwingTrajectory(
                s.p_sw,
                target,
                apex=cfg.apex,
                z_td_offset=-cfg.td_depth,
                td_slope=cfg.td_slope,
                v0_tau=s.v_lift * plan.T,
                xy_end=cfg.swing_xy_end,
            )
        else:
            # past tau = 1 (late foot) the phase keeps its last rate: an update
            # from tau > 1 would give a negative rate (19), (20) and a swing
            # target running back up (or to -inf in the late descent)
            if phase.tau(t_step) < 1.0:
                phase.update(t_step, plan.T)
            s.traj.retarget(phase.tau(t_step), target)
        if cfg.ankle_strategy:
            s.cop = plan_cop_offset(plan.extra, plan.T - t_step, self.params.lam, s.band, s.cop_lim)
        s.next_plan += cfg.planner_period

    def _physics(self, s: _WalkState) -> None:
        """The whole-body torques, the second half of the physics step, the log and the
        fall checks."""
        cfg, dm = self.cfg, self.dm
        d = dm.data
        self.cmd = s.cmd
        tau_cmd = s.wbc.compute(s.cmd)
        d.ctrl[:] = tau_cmd
        te = time.perf_counter()
        mujoco.mj_step2(dm.model, d)
        tf = time.perf_counter()
        s.est.read_contacts()
        if s.walking and dm.ankle_limit_active(s.stance):
            self.ankle_limit_ticks += 1
        tg = time.perf_counter()
        s.timing["sim"] += tf - te
        s.timing["contacts"] += tg - tf
        s.ticks += 1
        s.t += dm.dt
        t, ticks, walking = s.t, s.ticks, s.walking

        # torso tilt from the pelvis z axis (logged, and a fall criterion below)
        tilt = math.acos(min(max(float(s.pelvis_xmat[8]), -1.0), 1.0))
        if ticks % cfg.log_every == 0:
            logs = s.logs
            logs["t"].append(t)
            logs["pelvis"].append(d.qpos[:3].copy())
            logs["tilt"].append(tilt)
            logs["com"].append(d.subtree_com[dm.pelvis_body].copy())
            logs["xi"].append(s.xi.copy() if walking else np.zeros(2))
            logs["phase"].append(s.phase_id)
            logs["cop"].append(s.cop.copy() if walking else np.zeros(2))

        # ---------------- events ----------------
        qpos = s.qpos
        hz = qpos[2] - dm.ground_z
        warnings, warn0, est = s.warnings, s.warn0, s.est
        if warnings.any_above(warn0) or not all_finite(qpos, s.qvel):
            warn = warnings.counts()
            names = [WARNING_NAMES[i] for i in np.flatnonzero(warn > warn0)]
            s.fell, s.unstable_tick = True, ticks
            s.failure = (
                f"simulation unstable: {', '.join(names) or 'non-finite state'} at tick "
                f"{ticks} (t = {t:.3f} s)"
            )
        elif hz < cfg.fall_height:
            s.fell, s.failure = True, f"fell: pelvis height {hz:.3f} m < {cfg.fall_height} m"
        elif tilt > cfg.fall_tilt:
            s.fell, s.failure = True, f"fell: torso tilt {tilt:.3f} rad > {cfg.fall_tilt} rad"
        elif est.self_contact:
            s.fell, s.failure = True, "fell: self-collision"
        elif est.other_contact:
            s.fell, s.failure = True, "fell: non-foot contact"
        s.timing["checks"] += time.perf_counter() - tg

    def _start_walking(self, s: _WalkState) -> None:
        """End of the standing start: the first step begins."""
        dm = self.dm
        s.walking = True
        s.t_step = 0.0
        s.next_plan = 0.0
        s.traj = None
        s.p_sw = dm.foot_pos(s.swing).copy()
        s.stance_world = dm.foot_pos(s.stance).copy()
        s.detector.reset(in_contact=s.est.foot_force[0 if s.swing == "left" else 1] > 0)

    def _advance(self, s: _WalkState, n_steps: int, on_touchdown, final_stand: float) -> bool:
        """One tick of step time: detect the touchdown and switch the stance foot, or the
        final stand after the last step; True ends the run."""
        dm = self.dm
        s.t_step += dm.dt
        t_step = s.t_step
        fsw = s.est.foot_force[0 if s.swing == "left" else 1]
        if not s.detector.update(fsw, s.phase.tau(t_step)):
            if t_step > self.cfg.max_step_time:
                s.fell = True
                s.failure = f"step too long: no touchdown after {t_step:.2f} s"
                return True
            return False
        td = dm.foot_pos(s.swing).copy()
        plan = s.plan
        s.steps.append(
            WalkStep(
                step=s.step_idx,
                swing_side=s.side,
                stance_world=s.stance_world[:2].copy(),
                touchdown_world=td[:2].copy(),
                planned_world=np.asarray(plan.touchdown_world, dtype=float)[:2].copy(),
                planned_T=float(plan.T),
                actual_T=t_step,
                z0=s.z0.copy(),
            )
        )
        s.step_idx += 1
        if on_touchdown is not None:
            why = on_touchdown(self, s.steps[-1])
            if why:
                s.fell, s.failure = False, str(why)
                return True
        if s.step_idx >= n_steps:
            if final_stand <= 0.0:
                return True
            s.walking, s.final, s.t_final0 = False, True, s.t
            self.walking, self.final = False, True
            return False
        # new step: the old swing foot is the stance foot
        s.side = -s.side
        s.stance, s.swing = s.swing, s.stance
        s.stance_world = td.copy()
        s.p_sw = dm.foot_pos(s.swing).copy()
        s.t_step = 0.0
        s.next_plan = 0.0
        s.traj = None
        s.plan = None
        s.cop = np.zeros(2)
        s.detector.reset(in_contact=True)
        return False

    def _result(self, s: _WalkState) -> WalkResult:
        """The run's outcome, timing and log."""
        wbc, timing = s.wbc, s.timing
        wall = time.perf_counter() - s.wall0
        timing["wbc_build"] = wbc.timing["build"]
        timing["wbc_solve"] = wbc.timing["solve"]
        timing["other"] = wall - sum(timing.values())
        log = {k: np.asarray(v) for k, v in s.logs.items()}
        return WalkResult(
            steps=s.steps,
            fell=s.fell,
            failure=s.failure,
            sim_time=s.t,
            wall_time=wall,
            timing=timing,
            ticks=s.ticks,
            log=log,
            wbc_failures=wbc.fail_count,
            unstable_tick=s.unstable_tick,
        )


class _WalkState:
    """The controller state of one :meth:`Walker.run` (set by ``Walker._start``)."""

    wbc: WholeBodyController
    est: StateEstimator
    detector: TouchdownDetector
    cmd: WBCCommand
    timing: dict[str, float]
    logs: dict[str, list]
    steps: list[WalkStep]
    phase: PhaseVariable
    traj: SwingTrajectory | None
    """Swing trajectory of the current step (None before its first plan)."""
    plan: StepPlan | None
    """The latest usable plan of the current step."""
    n_steps: int
    t: float
    """Time since the start of the run, s."""
    t_step: float
    """Time since the start of the current step, s."""
    t_total: float
    """Length of the standing start, s."""
    next_plan: float
    """Step time of the next planner call, s."""
    step_idx: int
    side: int
    """Swing side of the current step."""
    stance: str
    swing: str
    stance_world: np.ndarray
    """The stance foot at the start of the step, world, m."""
    p_sw: np.ndarray
    """The swing foot at the start of the step, world, m."""
    z0: np.ndarray
    xi: np.ndarray
    v_lift: np.ndarray
    cop: np.ndarray
    band: np.ndarray
    cop_lim: np.ndarray
    h0: float
    drop: float
    flat_R: np.ndarray
    com0: np.ndarray
    shift_target: np.ndarray
    f_load: float
    walking: bool
    final: bool
    t_final0: float
    fell: bool
    failure: str | None
    unstable_tick: int | None
    warnings: WarningReader
    warn0: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    pelvis_xmat: np.ndarray
    """Views of MjData's ``qpos``, ``qvel`` and the pelvis row of ``xmat``."""
    ticks: int
    phase_id: int
    wall0: float


_KERNELS_LOADED = False


_F_MAX_FREE = np.array([2000.0, 2000.0])
"""The foot force bounds of a command that does not unload a foot (N; never written: a
read-only flag would give numba's kernels another signature to compile)."""


def load_kernels() -> None:
    """Load the loop's compiled kernels once per process (numba's on-disk cache; about
    0.5 s, several seconds the first time they are compiled), by running one tick of each
    on a standing robot. The MuJoCo loop calls it before an episode's clock starts, so that
    an episode's real-time factor measures the loop, not the process's start."""
    global _KERNELS_LOADED
    if _KERNELS_LOADED:
        return
    dm = DigitModel()
    dm.reset_standing()
    mujoco.mj_forward(dm.model, dm.data)
    wbc = WholeBodyController(dm, gains=WBCGains(angmom_w=1.0), q_nominal=dm.data.qpos.copy())
    p = dm.foot_pos("right").copy()
    for swing in (None, "right"):
        wbc.compute(
            WBCCommand(
                contact=np.array([True, swing is None]),
                zero_ankle=np.array([True, True]),
                pelvis_height=float(dm.data.qpos[2]),
                torso_R=np.eye(3),
                com_xy=None if swing else dm.data.subtree_com[dm.pelvis_body][:2].copy(),
                swing_side=swing,
                swing_pos=p,
                swing_vel=np.zeros(3),
                swing_acc=np.zeros(3),
                swing_R=np.eye(3),
                cop_active=np.array([swing is not None, False]),
            )
        )
    for _ in range(20):  # onto the ground: contacts and limit rows to read
        mujoco.mj_step(dm.model, dm.data)
    est = StateEstimator(dm)
    est.read_contacts()
    est.estimate("left")
    dm.ankle_limit_active("left")
    all_finite(dm.data.qpos, dm.data.qvel)
    qp = wbc.qps[(True, True)]
    mark_equalities(qp.bl, qp.bu, qp.sense)  # the relaxed re-solve's
    equalities_only(qp.sense, qp.work.state)
    state_from_multipliers(qp.work.lam, qp.sense, qp.nf, qp.work.state)
    SwingTrajectory(p, p[:2] + 0.1).evaluate(0.5, 2.0)
    _KERNELS_LOADED = True
