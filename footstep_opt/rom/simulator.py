"""Reduced-order closed loop: the ALIP (1) walking a :class:`~footstep_opt.terrain.Course`.

Model
-----
State ``s = [x_c, y_c, L_x, L_y]`` in the contact frame (world-aligned, origin at the
stance foot centre; m and kg m^2/s). Between touchdowns (1) is integrated exactly: a
horizontal force ``F = (F_x, F_y)`` (N) on the CoM at constant height ``z_0`` adds the
torque ``r x F`` about the contact point, ``dL_x/dt += -z_0 F_y`` and
``dL_y/dt += z_0 F_x`` (from ``L = m r x v``: ``L_x = -m z_0 ydot``, ``L_y = m z_0 xdot``).
With ``F`` constant over an interval of ``k`` ticks,
``s <- Phi_k s + Gamma_k F`` where ``Phi_k = exp(A k dt)`` (closed form,
:func:`footstep_opt.alip.alip_flow`) and ``Gamma_k`` is the input block of the matrix
exponential of the augmented system ``[[A, B], [0, 0]]``; both are precomputed once.

Touchdown and reset (5)
-----------------------
The swing foot lands at the latest planned ``touchdown_world`` (plus optional Gaussian
tracking noise) when the step time reaches the latest planned ``T`` rounded to a 1 ms tick.
The CoM position and velocity are continuous. The angular momentum about the new contact
point ``p'`` is ``L' = L + m (p - p') x v``; ``p - p'`` and ``v`` are horizontal (constant
height), so their cross product is vertical and ``L_x, L_y`` are unchanged: only
``x_c, y_c`` shift by ``-u``, and the DCM resets as (5): ``xi0+ = xi_T- - u``.

Loop
----
The planner is called at ``t = 0, 40 ms, 80 ms, ...`` of every step (step-relative), with
the measured DCM in the current contact frame. The initial state is standing at rest on
the right foot, the CoM shifted toward the swing (left) side by ``w / (sigma_des + 1)``
(the nominal in-place offset (7) a double-support weight shift would produce), zero
angular momentum; it is the same for every planner.

Exit: after the last stone the course's exit steps (two, onto wide boxes) are
walked like the others; the episode is completed only if the initial DCM of each exit step
and the DCM after the last exit touchdown are inside the (expanded) viability bounds; a
failure there has ``step = n_stones + j`` (exit step ``j``). ``summary["exit"]`` records
``steps``, ``reached`` (exit touchdowns) and ``ok``.

Failures: a stone touchdown outside its box beyond 1 mm (``"outside stone"``;
not checked on approach targets nor on continuous ground; on a stone field, outside every
stone and strip, or ``"beyond reach"`` of the legs from the stance foot:
:meth:`FieldCourse.landing <footstep_opt.stone_field.FieldCourse.landing>`), a non-finite state
(``"non-finite state"``), an initial DCM outside ``viability_factor`` times the viability
bounds (24)-(26) expanded about their centre (``"DCM outside viability bound"``), the CoM
farther than ``max_com_distance`` from the stance foot (``"fell: ..."``), or a step longer
than ``max_step_time`` (``"step too long"``). A planner call returning ``ok = False``, a
non-finite plan (:func:`~footstep_opt.closed_loop.plan_is_finite`: finite touchdown and
``T > 0``) or raising is a solver failure: counted, the last valid plan of the step is
kept (the nominal target centre and ``T_des`` if there is none yet), never fatal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import expm

from footstep_opt.alip import (
    ANKLE_BAND,
    COP_LIMIT,
    ALIPParams,
    alip_flow,
    alip_matrix,
    plan_cop_offset,
    z_bounds_x,
    z_bounds_y,
)
from footstep_opt.closed_loop import (
    BOX_TOL,
    VIABILITY_FACTOR,
    Perturbation,
    PlannerCalls,
    PlannerLike,
    expand_bounds,
    push_windows,
    trial_of,
)
from footstep_opt.episode import EpisodeResult, StepRecord, build_summary, planner_model
from footstep_opt.terrain import Course
from footstep_opt.types import PlannerInput, StepPlan


@dataclass(frozen=True)
class ROMOptions:
    """Options of the reduced-order loop.

    Attributes
    ----------
    dt : float
        Simulation tick, s (1 kHz).
    planner_period : float
        Planner period, s (40 ms); must be a multiple of ``dt``.
    touchdown_noise_std : float
        Std of the Gaussian touchdown tracking noise per axis, m (0 = off). Seeded by the
        episode seed.
    trace_dt : float or None
        Decimation of the time trace, s (None: no trace); a multiple of ``dt``.
    viability_factor : float
        Initial-DCM bounds (24)-(26) are expanded by this factor about their centre before
        they count as a failure (:data:`~footstep_opt.closed_loop.VIABILITY_FACTOR`).
    max_com_distance : float
        Horizontal CoM distance from the stance foot counted as a fall, m.
    max_step_time : float
        Longest allowed step, s.
    box_tol : float
        Tolerance of the stone-box check, m (:data:`~footstep_opt.closed_loop.BOX_TOL`).
    ankle_strategy : bool
        Centre-of-pressure offsets from :func:`~footstep_opt.alip.ankle_cop_offset` at every
        planner call (the MuJoCo walker's ankle strategy, ``WalkerConfig.ankle_strategy``);
        a CoP offset ``d`` acts on the ALIP as the horizontal CoM force ``-(m g / H) d``.
        False: point foot (the paper's model).
    ankle_band, cop_limit : (float, float)
        Dead band and CoP limit of the ankle strategy, m (as in ``WalkerConfig``).
    """

    dt: float = 1e-3
    planner_period: float = 0.04
    touchdown_noise_std: float = 0.0
    trace_dt: float | None = 0.01
    viability_factor: float = VIABILITY_FACTOR
    max_com_distance: float = 1.0
    max_step_time: float = 3.0
    box_tol: float = BOX_TOL
    ankle_strategy: bool = False
    ankle_band: tuple[float, float] = ANKLE_BAND
    cop_limit: tuple[float, float] = COP_LIMIT


@dataclass
class _Episode:
    """The mutable state of one ROM episode."""

    state: np.ndarray
    """ALIP state ``[x_c, y_c, L_x, L_y]`` about the stance foot (m, kg m^2/s)."""
    stance: np.ndarray
    """World position of the stance foot, m."""
    side: int
    """Swing side of the current step."""
    rng: np.random.Generator | None
    """Touchdown noise (None: no noise)."""
    total_ticks: int = 0
    records: list[StepRecord] = field(default_factory=list)
    calls: PlannerCalls = field(default_factory=PlannerCalls)
    failure: dict[str, Any] | None = None
    tr_t: list[float] = field(default_factory=list)
    tr_com: list[np.ndarray] = field(default_factory=list)
    tr_dcm: list[np.ndarray] = field(default_factory=list)
    tr_st: list[np.ndarray] = field(default_factory=list)
    tr_step: list[int] = field(default_factory=list)


class ROMSimulator:
    """Reduced-order ALIP closed loop; reuse one instance for many episodes.

    Parameters
    ----------
    params : ALIPParams, optional
        Model parameters (default Digit-like :class:`~footstep_opt.alip.ALIPParams`).
    options : ROMOptions, optional
        Loop options.
    """

    def __init__(self, params: ALIPParams | None = None, options: ROMOptions | None = None):
        self.params = params or ALIPParams()
        self.options = options or ROMOptions()
        o = self.options
        self._P = _ticks(o.planner_period, o.dt, "planner_period")
        self._trace_ticks = None if o.trace_dt is None else _ticks(o.trace_dt, o.dt, "trace_dt")
        self._max_ticks = _ticks(o.max_step_time, o.dt, "max_step_time", exact=False)
        self._Phi, self._Gam = transition_matrices(self.params, o.dt, self._P)
        p = self.params
        self._kdcm = 1.0 / (p.lam * p.mass * p.height)
        zx = z_bounds_x(p)
        self._zx = expand_bounds(zx, o.viability_factor)
        self._zy = {s: expand_bounds(z_bounds_y(p, s), o.viability_factor) for s in (1, -1)}

    # -----------------------------------------------------------------------------------

    def initial_state(self, course: Course, perturbation: Perturbation | None = None) -> np.ndarray:
        """Initial ALIP state in the initial stance frame: at rest, weight shifted (m);
        with a trial's ``perturbation``, the CoM moved by its ``position`` and moving at its
        ``velocity`` (``L_x = -m H v_y``, ``L_y = m H v_x``)."""
        p = self.params
        side = course.first_swing_side
        state = np.array([0.0, side * course.step_width / (p.sigma_des + 1.0), 0.0, 0.0])
        if perturbation is not None:
            dx, dy = perturbation.position
            vx, vy = perturbation.velocity
            mh = p.mass * p.height
            state += np.array([dx, dy, -mh * vy, mh * vx])
        return state

    def dcm(self, state: np.ndarray) -> np.ndarray:
        """DCM (2) of ``state`` in its contact frame, m."""
        k = self._kdcm
        return np.array([state[0] + k * state[3], state[1] - k * state[2]])

    def run(
        self,
        course: Course,
        planner: PlannerLike,
        seed: int = 0,
        perturbation: Perturbation | None = None,
    ) -> EpisodeResult:
        """Run one episode.

        Parameters
        ----------
        course : Course
            The course (approach targets, stones, pushes).
        planner : PlannerLike
            Object with ``reset(course)`` and ``plan(PlannerInput) -> StepPlan``.
        seed : int
            Episode seed (tracking noise); recorded in the summary.
        perturbation : Perturbation, optional
            A trial's offset of the initial state (:meth:`initial_state`); None: trial 0.

        Returns
        -------
        EpisodeResult
            Summary (fields documented in docs/outputs.md), step records (approach
            included), trace.
        """
        wall0 = time.perf_counter()
        noise = self.options.touchdown_noise_std
        planner.reset(course)
        ep = _Episode(
            state=self.initial_state(course, perturbation),
            stance=np.array(course.initial_stance, dtype=float),
            side=int(course.first_swing_side),
            rng=np.random.default_rng([int(seed), 0x524F4D]) if noise > 0 else None,
        )
        for step in range(course.n_steps):
            if not self._step(ep, course, planner, step):
                break
        if ep.failure is None and course.exit_steps > 0:
            # the exit: after the last exit step the DCM must still be inside its bounds
            reason = self._check_initial(self.dcm(ep.state), ep.side)
            if reason is None:
                tds = [np.array([r.touchdown_x, r.touchdown_y]) for r in ep.records]
                reason = course.goal_failure(tds)
            if reason is not None:
                ep.failure = {"step": course.failure_step(course.n_steps), "reason": reason}
        if self._trace_ticks is not None and ep.failure is None:
            self._trace(ep, course.n_steps)
        return self._result(ep, course, planner, seed, wall0, trial_of(perturbation))

    def _step(self, ep: _Episode, course: Course, planner: PlannerLike, step: int) -> bool:
        """Course step ``step`` from its start to the touchdown; False when it failed."""
        fail_step = course.failure_step(step)
        z0 = self.dcm(ep.state)
        t_start = ep.total_ticks * self.options.dt
        if self._trace_ticks is not None:
            self._trace(ep, step)
        reason = self._check_initial(z0, ep.side)
        if reason is not None:
            ep.failure = {"step": fail_step, "reason": reason}
            return False
        swing = self._swing(ep, course, planner, step, fail_step)
        if swing is None:
            return False
        td_plan, T_plan, j = swing
        return self._touchdown(ep, course, step, td_plan, T_plan, j, z0, t_start)

    def _swing(
        self, ep: _Episode, course: Course, planner: PlannerLike, step: int, fail_step: int
    ) -> tuple[np.ndarray, float, int] | None:
        """Integrate the step until the latest plan's touchdown tick, calling the planner
        every planner period; the plan's touchdown (world, m), duration (s) and the step's
        ticks, or None after a failure (``ep.failure``)."""
        o, p = self.options, self.params
        dt, P, kd = o.dt, self._P, self._kdcm
        Phi, Gam = self._Phi, self._Gam
        trace_ticks = self._trace_ticks
        windows = push_windows(course.pushes_at(step), dt)
        edges = sorted({e for w in windows for e in w[:2]})
        cop_force = None  # ankle strategy: equivalent CoM force of the CoP offset, N
        td_plan = np.array(course.targets[step].center, dtype=float)  # fallback: nominal
        T_plan = p.T_des
        j = 0
        n_td = max(round(T_plan / dt), 1)
        while True:
            if j > 0 and j >= n_td:
                break  # the latest plan says: touch down now
            if j % P == 0:
                state = ep.state
                xi = np.array([state[0] + kd * state[3], state[1] - kd * state[2]])
                inp = PlannerInput(step, j * dt, ep.stance.copy(), xi, ep.side)
                plan = ep.calls.call(planner, inp)
                if plan is not None:
                    td_plan = np.asarray(plan.touchdown_world, dtype=float)[0:2].copy()
                    T_plan = float(plan.T)
                    n_td = max(round(T_plan / dt), j, 1)
                    if o.ankle_strategy:
                        cop_force = self._cop_force(plan, T_plan - j * dt)
            if j >= n_td:
                break
            if j >= self._max_ticks:
                ep.failure = {"step": fail_step, "reason": "step too long"}
                return None
            nxt = min((j // P + 1) * P, n_td)
            if trace_ticks is not None:
                nxt = min(nxt, (j // trace_ticks + 1) * trace_ticks)
            for e in edges:
                if j < e < nxt:
                    nxt = e
                    break
            seg = nxt - j
            F = None
            for a, b, f in windows:
                if a <= j < b:
                    F = f if F is None else F + f
            if cop_force is not None:
                F = cop_force if F is None else F + cop_force
            ep.state = Phi[seg] @ ep.state
            if F is not None:
                ep.state = ep.state + Gam[seg] @ F
            j = nxt
            ep.total_ticks += seg
            reason = self._check_state(ep.state)
            if reason is not None:
                ep.failure = {"step": fail_step, "reason": reason}
                return None
            if trace_ticks is not None and j % trace_ticks == 0 and j < n_td:
                self._trace(ep, step)
        return td_plan, T_plan, j

    def _check_state(self, state: np.ndarray) -> str | None:
        """The failure reason of an integrated state (non-finite, fallen), or None."""
        if not np.all(np.isfinite(state)):
            return "non-finite state"
        d = self.options.max_com_distance
        if math.hypot(state[0], state[1]) > d:
            return f"fell: CoM more than {d:g} m from stance foot"
        return None

    def _touchdown(
        self,
        ep: _Episode,
        course: Course,
        step: int,
        td_plan: np.ndarray,
        T_plan: float,
        j: int,
        z0: np.ndarray,
        t_start: float,
    ) -> bool:
        """Land the swing foot (plus tracking noise), record the step, check the stone and
        reset the state (5) to the new stance foot; False when the foot missed its stone."""
        o = self.options
        td = td_plan.copy()
        if ep.rng is not None:
            td = td + ep.rng.normal(0.0, o.touchdown_noise_std, 2)
        ref, reason = course.landing(step, td, o.box_tol, ep.stance)
        failed = reason is not None
        err = float(np.hypot(*(td - ref)))
        stance = ep.stance
        ep.records.append(
            StepRecord(
                course_step=step,
                stone=course.stone_index(step),
                side=ep.side,
                stone_x=float(ref[0]),
                stone_y=float(ref[1]),
                touchdown_x=float(td[0]),
                touchdown_y=float(td[1]),
                planned_x=float(td_plan[0]),
                planned_y=float(td_plan[1]),
                planned_T=T_plan,
                actual_T=j * o.dt,
                z0_x=float(z0[0]),
                z0_y=float(z0[1]),
                err_m=err,
                failed=failed,
                stance_x=float(stance[0]),
                stance_y=float(stance[1]),
                t_start=t_start,
            )
        )
        if failed:
            ep.failure = {"step": course.failure_step(step), "reason": reason}
            return False
        ep.state = touchdown_reset(ep.state, stance, td)
        ep.stance = td
        ep.side = -ep.side
        return True

    def _trace(self, ep: _Episode, step: int) -> None:
        """Append one trace sample (world CoM, DCM and stance, m) of course step ``step``."""
        state, kd = ep.state, self._kdcm
        xi = (state[0] + kd * state[3], state[1] - kd * state[2])
        ep.tr_t.append(ep.total_ticks * self.options.dt)
        ep.tr_com.append(ep.stance + state[0:2])
        ep.tr_dcm.append(ep.stance + xi)
        ep.tr_st.append(ep.stance.copy())
        ep.tr_step.append(step)

    def _result(
        self,
        ep: _Episode,
        course: Course,
        planner: PlannerLike,
        seed: int,
        wall0: float,
        trial: int = 0,
    ) -> EpisodeResult:
        """The episode's summary, records and trace."""
        records, failure = ep.records, ep.failure
        n_exit = sum(1 for r in records if course.exit_index(r.course_step) is not None)
        sim_s = ep.total_ticks * self.options.dt
        wall_s = time.perf_counter() - wall0
        summary = build_summary(
            sim="rom",
            profile=course.name,
            planner=planner,
            seed=seed,
            trial=trial,
            records=records,
            steps_total=course.n_stones,
            failure=failure,
            solve_ms=ep.calls.solve_ms,
            solver_failures=ep.calls.n_fail,
            sim_s=sim_s,
            wall_s=wall_s,
            model=planner_model(planner, self.params),
            exit_info={
                "steps": int(course.exit_steps),
                "reached": int(n_exit),
                "ok": bool(failure is None and course.exit_steps > 0),
            },
        )
        tr = None
        if self._trace_ticks is not None:
            tr = {
                "t": np.asarray(ep.tr_t),
                "com": np.asarray(ep.tr_com).reshape(-1, 2),
                "dcm": np.asarray(ep.tr_dcm).reshape(-1, 2),
                "stance": np.asarray(ep.tr_st).reshape(-1, 2),
                "step": np.asarray(ep.tr_step, dtype=int),
            }
        return EpisodeResult(
            summary=summary,
            steps=records,
            trace=tr,
            errors=ep.calls.errors,
            calls=ep.calls.log,
            planner_calls=len(ep.calls.solve_ms),
        )

    def _cop_force(self, plan: StepPlan, t_remaining: float) -> np.ndarray | None:
        """Equivalent CoM force (N) of the ankle strategy's CoP offset for ``plan``."""
        o, p = self.options, self.params
        d = plan_cop_offset(
            getattr(plan, "extra", {}),
            t_remaining,
            p.lam,
            np.asarray(o.ankle_band, dtype=float),
            np.asarray(o.cop_limit, dtype=float),
        )
        if not np.any(d):
            return None
        return -(p.mass * p.g / p.height) * d

    def _check_initial(self, z0: np.ndarray, side: int) -> str | None:
        if not np.all(np.isfinite(z0)):
            return "non-finite state"
        lo, hi = self._zx
        ylo, yhi = self._zy[side]
        if not (lo <= z0[0] <= hi and ylo <= z0[1] <= yhi):
            return "DCM outside viability bound"
        return None


def run_episode(
    course: Course,
    planner: PlannerLike,
    seed: int = 0,
    params: ALIPParams | None = None,
    options: ROMOptions | None = None,
    perturbation: Perturbation | None = None,
) -> EpisodeResult:
    """Run one ROM episode (see :meth:`ROMSimulator.run`); caches the precomputation."""
    key = (params or ALIPParams(), options or ROMOptions())
    sim = _CACHE.get(key)
    if sim is None:
        sim = _CACHE[key] = ROMSimulator(*key)
    return sim.run(course, planner, seed, perturbation)


_CACHE: dict[tuple[ALIPParams, ROMOptions], ROMSimulator] = {}


def transition_matrices(
    params: ALIPParams, dt: float, max_ticks: int
) -> tuple[np.ndarray, np.ndarray]:
    """Exact transition over ``k`` ticks, ``k = 0..max_ticks``.

    Returns
    -------
    Phi : (max_ticks + 1, 4, 4) array
        ``exp(A k dt)``, from the closed form :func:`~footstep_opt.alip.alip_flow`.
    Gamma : (max_ticks + 1, 4, 2) array
        ``int_0^{k dt} exp(A s) ds B`` with ``B`` mapping a horizontal CoM force (N) to
        ``dL/dt``: ``dL_x/dt = -z_0 F_y``, ``dL_y/dt = z_0 F_x``.
    """
    A = alip_matrix(params)
    B = force_matrix(params)
    M = np.zeros((6, 6))
    M[:4, :4] = A
    M[:4, 4:] = B
    eye = np.eye(4)
    Phi = np.empty((max_ticks + 1, 4, 4))
    Gam = np.empty((max_ticks + 1, 4, 2))
    for k in range(max_ticks + 1):
        tk = k * dt
        Phi[k] = np.column_stack([alip_flow(params, eye[:, i], tk) for i in range(4)])
        Gam[k] = expm(M * tk)[:4, 4:]
    return Phi, Gam


def touchdown_reset(
    state: np.ndarray, stance_old: np.ndarray, stance_new: np.ndarray
) -> np.ndarray:
    """Contact switch (5): the ALIP state about the new stance foot.

    Parameters
    ----------
    state : (4,) array
        ``[x_c, y_c, L_x, L_y]`` relative to ``stance_old`` (m, kg m^2/s).
    stance_old, stance_new : (2,) arrays
        World positions of the old and new contact points, m.

    Returns
    -------
    (4,) array
        The state relative to ``stance_new``: the CoM shifts by ``-(stance_new -
        stance_old)``; ``L_x, L_y`` are unchanged because ``(p - p') x m v`` is vertical
        for horizontal ``p - p'`` and ``v`` (constant height). Hence the DCM shifts by the
        step too: ``xi+ = xi- - u``.
    """
    out = np.array(state, dtype=float)
    out[0:2] -= np.asarray(stance_new, dtype=float) - np.asarray(stance_old, dtype=float)
    return out


def force_matrix(params: ALIPParams) -> np.ndarray:
    """``B`` (4, 2): state derivative per unit horizontal CoM force (F_x, F_y), N."""
    B = np.zeros((4, 2))
    B[2, 1] = -params.height
    B[3, 0] = params.height
    return B


def _ticks(t: float, dt: float, name: str, exact: bool = True) -> int:
    n = round(t / dt)
    if n < 1 or (exact and abs(n * dt - t) > 1e-9):
        raise ValueError(f"{name} = {t} s must be a positive multiple of dt = {dt} s")
    return int(n)
