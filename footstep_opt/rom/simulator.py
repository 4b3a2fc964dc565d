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

Exit (DESIGN.md): after the last stone the course's exit steps (two, onto wide boxes) are
walked like the others; the episode is completed only if the initial DCM of each exit step
and the DCM after the last exit touchdown are inside the (expanded) viability bounds; a
failure there has ``step = n_stones + j`` (exit step ``j``). ``summary["exit"]`` records
``steps``, ``reached`` (exit touchdowns) and ``ok``.

Failures (DESIGN.md): a stone touchdown outside its box beyond 1 mm (``"outside stone"``;
not checked on approach targets nor on continuous ground), a non-finite state
(``"non-finite state"``), an initial DCM outside ``viability_factor`` times the viability
bounds (24)-(26) expanded about their centre (``"DCM outside viability bound"``), the CoM
farther than ``max_com_distance`` from the stance foot (``"fell: ..."``), or a step longer
than ``max_step_time`` (``"step too long"``). A planner call returning ``ok = False``, a
non-finite plan or raising is a solver failure: counted, the last valid plan of the step
is kept (the nominal target centre and ``T_des`` if there is none yet), never fatal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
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
    PlannerLike,
    expand_bounds,
    plan_is_finite,
    push_windows,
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
        they count as a failure.
    max_com_distance : float
        Horizontal CoM distance from the stance foot counted as a fall, m.
    max_step_time : float
        Longest allowed step, s.
    box_tol : float
        Tolerance of the stone-box check, m (1 mm).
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

    def initial_state(self, course: Course) -> np.ndarray:
        """Initial ALIP state in the initial stance frame: at rest, weight shifted (m)."""
        p = self.params
        side = course.first_swing_side
        return np.array([0.0, side * course.step_width / (p.sigma_des + 1.0), 0.0, 0.0])

    def dcm(self, state: np.ndarray) -> np.ndarray:
        """DCM (2) of ``state`` in its contact frame, m."""
        k = self._kdcm
        return np.array([state[0] + k * state[3], state[1] - k * state[2]])

    def run(self, course: Course, planner: PlannerLike, seed: int = 0) -> EpisodeResult:
        """Run one episode.

        Parameters
        ----------
        course : Course
            The course (approach targets, stones, pushes).
        planner : PlannerLike
            Object with ``reset(course)`` and ``plan(PlannerInput) -> StepPlan``.
        seed : int
            Episode seed (tracking noise); recorded in the summary.

        Returns
        -------
        EpisodeResult
            Summary (DESIGN.md fields), step records (approach included), trace.
        """
        wall0 = time.perf_counter()
        o, p = self.options, self.params
        dt, P = o.dt, self._P
        Phi, Gam = self._Phi, self._Gam
        trace_ticks = self._trace_ticks
        noise = o.touchdown_noise_std
        rng = np.random.default_rng([int(seed), 0x524F4D]) if noise > 0 else None
        kd = self._kdcm

        planner.reset(course)
        stance = np.array(course.initial_stance, dtype=float)
        side = int(course.first_swing_side)
        state = self.initial_state(course)
        total_ticks = 0
        records: list[StepRecord] = []
        solve_ms: list[float] = []
        errors: list[str] = []
        n_fail = 0
        failure: dict[str, Any] | None = None
        tr_t: list[float] = []
        tr_com: list[np.ndarray] = []
        tr_dcm: list[np.ndarray] = []
        tr_st: list[np.ndarray] = []
        tr_step: list[int] = []

        def trace(step: int) -> None:
            xi = (state[0] + kd * state[3], state[1] - kd * state[2])
            tr_t.append(total_ticks * dt)
            tr_com.append(stance + state[0:2])
            tr_dcm.append(stance + xi)
            tr_st.append(stance.copy())
            tr_step.append(step)

        for step in range(course.n_steps):
            target = course.targets[step]
            stone = course.stone_index(step)
            fail_step = course.failure_step(step)
            z0 = self.dcm(state)
            t_start = total_ticks * dt
            if trace_ticks is not None:
                trace(step)
            reason = self._check_initial(z0, side)
            if reason is not None:
                failure = {"step": fail_step, "reason": reason}
                break
            windows = push_windows(course.pushes_at(step), dt)
            edges = sorted({e for w in windows for e in w[:2]})
            cop_force = None  # ankle strategy: equivalent CoM force of the CoP offset, N
            td_plan = np.array(target.center, dtype=float)  # fallback: nominal
            T_plan = p.T_des
            j = 0
            n_td = max(round(T_plan / dt), 1)
            while True:
                if j > 0 and j >= n_td:
                    break  # the latest plan says: touch down now
                if j % P == 0:
                    xi = np.array([state[0] + kd * state[3], state[1] - kd * state[2]])
                    inp = PlannerInput(step, j * dt, stance.copy(), xi, side)
                    t0 = time.perf_counter()
                    try:
                        plan = planner.plan(inp)
                    except Exception as e:  # noqa: BLE001 - the loop never raises
                        plan = None
                        errors.append(f"step {step} t={j * dt:.3f}: {type(e).__name__}: {e}")
                    wall_ms = (time.perf_counter() - t0) * 1e3
                    valid = plan is not None and plan_is_finite(plan)
                    # Plans of a reference approach planner are not the tested planner's.
                    counted = not (valid and getattr(plan, "extra", {}).get("approach"))
                    if counted and (plan is None or not valid or not plan.ok):
                        n_fail += 1
                    if valid:
                        sm = float(plan.solve_ms)
                        if counted:
                            solve_ms.append(sm if math.isfinite(sm) and sm > 0 else wall_ms)
                        td_plan = np.asarray(plan.touchdown_world, dtype=float)[0:2].copy()
                        T_plan = float(plan.T)
                        n_td = max(round(T_plan / dt), j, 1)
                        if o.ankle_strategy:
                            cop_force = self._cop_force(plan, T_plan - j * dt)
                    else:
                        solve_ms.append(wall_ms)
                if j >= n_td:
                    break
                if j >= self._max_ticks:
                    failure = {"step": fail_step, "reason": "step too long"}
                    break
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
                state = Phi[seg] @ state
                if F is not None:
                    state = state + Gam[seg] @ F
                j = nxt
                total_ticks += seg
                if not np.all(np.isfinite(state)):
                    failure = {"step": fail_step, "reason": "non-finite state"}
                    break
                if math.hypot(state[0], state[1]) > o.max_com_distance:
                    failure = {
                        "step": fail_step,
                        "reason": f"fell: CoM more than {o.max_com_distance:g} m from stance foot",
                    }
                    break
                if trace_ticks is not None and j % trace_ticks == 0 and j < n_td:
                    trace(step)
            if failure is not None:
                break

            # touchdown
            td = td_plan.copy()
            if rng is not None:
                td = td + rng.normal(0.0, noise, 2)
            err = float(np.hypot(*(td - target.center)))
            failed = bool(
                target.is_stone and not course.flat and not target.contains(td, o.box_tol)
            )
            records.append(
                StepRecord(
                    course_step=step,
                    stone=stone,
                    side=side,
                    stone_x=float(target.center[0]),
                    stone_y=float(target.center[1]),
                    touchdown_x=float(td[0]),
                    touchdown_y=float(td[1]),
                    planned_x=float(td_plan[0]),
                    planned_y=float(td_plan[1]),
                    planned_T=T_plan,
                    actual_T=j * dt,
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
                failure = {"step": fail_step, "reason": "outside stone"}
                break
            state = touchdown_reset(state, stance, td)
            stance = td
            side = -side

        n_exit = sum(1 for r in records if course.exit_index(r.course_step) is not None)
        if failure is None and course.exit_steps > 0:
            # the exit: after the last exit step the DCM must still be inside its bounds
            reason = self._check_initial(self.dcm(state), side)
            if reason is not None:
                failure = {"step": course.failure_step(course.n_steps), "reason": reason}
        if trace_ticks is not None and failure is None:
            trace(course.n_steps)
        sim_s = total_ticks * dt
        wall_s = time.perf_counter() - wall0
        summary = build_summary(
            sim="rom",
            profile=course.name,
            planner=planner,
            seed=seed,
            records=records,
            steps_total=course.n_stones,
            failure=failure,
            solve_ms=solve_ms,
            solver_failures=n_fail,
            sim_s=sim_s,
            wall_s=wall_s,
            model=planner_model(planner, p),
            exit_info={
                "steps": int(course.exit_steps),
                "reached": int(n_exit),
                "ok": bool(failure is None and course.exit_steps > 0),
            },
        )
        tr = None
        if trace_ticks is not None:
            tr = {
                "t": np.asarray(tr_t),
                "com": np.asarray(tr_com).reshape(-1, 2),
                "dcm": np.asarray(tr_dcm).reshape(-1, 2),
                "stance": np.asarray(tr_st).reshape(-1, 2),
                "step": np.asarray(tr_step, dtype=int),
            }
        return EpisodeResult(summary=summary, steps=records, trace=tr, errors=errors)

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
) -> EpisodeResult:
    """Run one ROM episode (see :meth:`ROMSimulator.run`); caches the precomputation."""
    key = (params or ALIPParams(), options or ROMOptions())
    sim = _CACHE.get(key)
    if sim is None:
        sim = _CACHE[key] = ROMSimulator(*key)
    return sim.run(course, planner, seed)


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
