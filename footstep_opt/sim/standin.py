"""Course-following one-step stand-in planner for the MuJoCo loop (before the MPC exists).

At every call it picks the step duration ``T`` on a grid over ``[T_min, T_max]`` and the
touchdown ``u`` inside the current target's box that minimize, with the ALIP (4), (5)::

    |W_z (xi_T - u - z_nom)|^2 + |W_u (u - u_des)|^2 + w_T (T - T_des)^2,
    xi_T = xi e^(lambda (T - t))

where ``u_des`` is the course target centre (relative to the stance foot) and ``z_nom`` the
nominal initial DCM (6), (7) of the *next* step (its target's L, W and swing side). For a
fixed ``T`` the optimal ``u`` is the per-axis weighted mean clipped to the box, so the search
is a vectorized evaluation over the grid. ``T >= t + min_remaining`` (one planner period),
as DESIGN.md asks of the MPC. Interface: ``reset(course)``, ``plan(PlannerInput)``.
"""

from __future__ import annotations

import time

import numpy as np

from footstep_opt.alip import ALIPParams, nominal_dcm_x, nominal_dcm_y
from footstep_opt.terrain import Course
from footstep_opt.types import PlannerInput, StepPlan


class CourseCapturePlanner:
    """One-step capture-point planner that follows the course targets.

    Parameters
    ----------
    params : ALIPParams, optional
        ALIP parameters (lambda, step width); default :class:`ALIPParams`.
    T_des, T_min, T_max : float
        Nominal step duration and its bounds, s.
    w_z, w_u : (2,) array_like
        Weights of the next initial DCM error and of the step deviation (x, y), 1/m.
    w_T : float
        Weight of the duration deviation, 1/s^2.
    min_remaining : float
        Smallest ``T - t``, s.
    box_shrink : float
        The step is kept this far inside the target box, m.
    approach_u_scale : float
        ``W_u^2`` is scaled by this on the approach targets (and on every target of a
        ``flat`` course), where no box is imposed and ``u_des`` is the mean of the nominal
        relative step ``[L, side w + W]`` and the way to the target centre: there the DCM
        decides the step (from rest the first steps must be short to build up the forward
        DCM, which a one-step lookahead cannot plan inside a box).
    """

    name = "capture-standin"
    backend_name = None
    horizon = 1

    def __init__(
        self,
        params: ALIPParams | None = None,
        T_des: float = 0.5,
        T_min: float = 0.35,
        T_max: float = 0.65,
        w_z: tuple[float, float] = (1.0, 2.0),
        w_u: tuple[float, float] = (1.0, 2.0),
        w_T: float = 0.5,
        min_remaining: float = 0.04,
        box_shrink: float = 0.01,
        approach_u_scale: float = 0.02,
    ) -> None:
        self.params = params if params is not None else ALIPParams()
        self.T_des, self.T_min, self.T_max = float(T_des), float(T_min), float(T_max)
        self.w_z = np.asarray(w_z, dtype=float) ** 2
        self.w_u = np.asarray(w_u, dtype=float) ** 2
        self.w_T = float(w_T)
        self.min_remaining = float(min_remaining)
        self.box_shrink = float(box_shrink)
        self.approach_u_scale = float(approach_u_scale)
        self.course: Course | None = None
        self.calls = 0

    def reset(self, course: Course) -> None:
        """Remember the course (targets) and forget the call count."""
        self.course = course
        self.calls = 0

    def plan(self, inp: PlannerInput) -> StepPlan:
        """Touchdown (world, m) and duration (s) of the current step."""
        t0 = time.perf_counter()
        self.calls += 1
        if self.course is None:
            raise RuntimeError("CourseCapturePlanner.plan called before reset(course)")
        c, p = self.course, self.params
        step = min(inp.step, c.n_steps - 1)
        tgt = c.targets[step]
        stance = np.asarray(inp.stance_world, dtype=float)[:2]
        u_des = tgt.center - stance
        boxed = tgt.is_stone and not c.flat
        if boxed:
            lo = tgt.center - tgt.half_size + self.box_shrink - stance
            hi = tgt.center + tgt.half_size - self.box_shrink - stance
        else:
            # approach: half the nominal relative step, half the way to the target centre;
            # no box (the one-step lookahead cannot build the DCM up inside it)
            u_nom = np.array([tgt.L, tgt.side * c.step_width + tgt.W])
            u_des = 0.5 * (u_des + u_nom)
            lo, hi = np.full(2, -np.inf), np.full(2, np.inf)
        if step + 1 < c.n_steps:
            nL, nW = c.targets[step + 1].L, c.targets[step + 1].W
        else:
            nL, nW = 0.0, 0.0
        nxt = -inp.swing_side
        t_lo = max(self.T_min, inp.t + self.min_remaining)
        Ts = np.linspace(t_lo, max(self.T_max, t_lo), 31)
        sig = np.exp(p.lam * Ts)
        z_nom = np.stack(
            [nominal_dcm_x(nL, sig), nominal_dcm_y(nxt, nW, sig, p.step_width)], axis=1
        )
        xi_T = np.asarray(inp.xi, dtype=float)[None, :] * np.exp(p.lam * (Ts - inp.t))[:, None]
        wz = self.w_z
        wu = self.w_u if boxed else self.approach_u_scale * self.w_u
        u = (wz * (xi_T - z_nom) + wu * u_des) / (wz + wu)
        u = np.clip(u, lo, hi)
        cost = (
            np.sum(wz * (xi_T - u - z_nom) ** 2 + wu * (u - u_des) ** 2, axis=1)
            + self.w_T * (Ts - self.T_des) ** 2
        )
        k = int(np.argmin(cost))
        uk = u[k]
        return StepPlan(
            touchdown_world=stance + uk,
            T=float(Ts[k]),
            u=uk[None, :],
            durations=np.array([Ts[k]]),
            z=(xi_T[k] - uk)[None, :],
            solve_ms=1e3 * (time.perf_counter() - t0),
        )
