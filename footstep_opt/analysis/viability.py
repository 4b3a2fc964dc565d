"""Full-preview viability oracle: can ANY step sequence cross a course from the ROM's start?

For one :class:`~footstep_opt.terrain.Course` (approach steps and every stone) this module
solves ONE nonlinear program over the whole course, with full preview, from exactly the
initial state of the reduced-order loop (:meth:`ROMSimulator.initial_state`: standing on the
right foot, weight shifted, zero angular momentum; its DCM from
:func:`footstep_opt.alip.dcm_from_state`).

Problem (paper eq. (10), (16), (24)-(26); world frame x forward, y left, metres)
-------------------------------------------------------------------------------
Course step ``i = 0..n-1`` (0-based, approach included) has decision variables

* ``sigma_i = exp(lambda T_i)`` with ``T_i`` in ``[T_min, T_max]`` (the first step too: it
  starts from standing, its duration is free within the same bounds),
* ``d_i``: touchdown offset from the target centre ``c_i`` (world, m), so the touchdown is
  ``p_i = c_i + d_i`` and the step is ``u_i = p_i - p_(i-1)`` with ``p_(-1)`` the initial
  stance foot,
* ``z_(i+1)``: initial DCM of step ``i+1`` (contact frame of step ``i+1``, m),

with the step-to-step map ``z_(i+1) = sigma_i z_i - u_i`` and ``z_0`` the initial DCM.

Constraints

* boxes ``|d_i| <= half_size_i`` (stones 0.1 x 0.05 m, approach targets their wide boxes;
  on continuous ground (``course.flat``) the stone boxes are not constraints, as in the ROM
  failure rule, only targets of the cost);
* every step's initial DCM ``z_i`` (``i = 0..n-1``) inside the rule the ROM uses to declare
  a failure: the bounds (24)-(26) of that step's swing side widened by
  ``ROMOptions.viability_factor`` (3) about their centre -> ``viable``; the same with the
  unwidened bounds -> ``viable_strict``;
* the final ``z_n`` inside the strict bounds (24)-(26) of the next swing side, so the gait
  can continue after the last stone.

Cost: ``sum over stones ||d_i||^2`` (step-position error; ``rmse_m = sqrt(mean)``) plus
``1e-8 sum (sigma_i - sigma_des)^2`` as regularisation.

Solution method
---------------
IPOPT through CasADi. The NLP is built once per course length (number of steps) and cached;
the course numbers (target steps, centres, weights) are NLP parameters and all bounds are
call arguments, so every seed of a profile reuses the same solver. The problem is
non-convex (bilinear ``sigma z``): it is solved from several initial guesses (nominal gait
(6), (7) following the targets with ``T = T_des``, then ``T = T_min`` and ``T = T_max``) and
the best verified solution is kept. A solution counts only after an independent check:
the steps ``u_i = sigma_i z_i - z_(i+1)`` are recomputed from the returned ``sigma`` and
``z`` (so (10) holds step by step to rounding), the touchdowns ``p0 + cumsum(u)`` are
checked against the boxes and ``z`` against the bounds (tolerance 1e-7 m).

When no start gives a verified solution, infeasibility is certified, if possible, with a
convex relaxation of the same problem: first forward/backward interval propagation of the
``z`` bounds through (10); if an interval empties the problem is infeasible. Otherwise each
bilinear term ``w = sigma z`` is replaced by its McCormick envelope over the propagated
intervals, the linear program is solved with Clarabel, and a reported primal infeasibility
is re-checked as an explicit Farkas certificate (a dual vector ``y >= 0`` whose combination
of the linear rows is violated by every point of the variable box). ``certified`` is True
when the verdict is proven: a verified plan (viable) or a verified certificate (not viable).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from footstep_opt.alip import (
    ALIPParams,
    dcm_from_state,
    nominal_dcm_x,
    nominal_dcm_y,
    z_bounds_x,
    z_bounds_y,
)
from footstep_opt.closed_loop import expand_bounds
from footstep_opt.episode import read_bool
from footstep_opt.terrain import Course, make_course

VIABILITY_COLUMNS: tuple[str, ...] = (
    "seed",
    "viable",
    "rmse_m",
    "viable_strict",
    "certified",
    "status",
    "solve_s",
    "rmse_strict_m",
    "certified_strict",
    "n_steps",
)
"""Columns of ``viability.csv``: the contract ``seed, viable, rmse_m`` first, then extras."""

FLAT_HALF_SIZE = 10.0
"""Half size (m) standing in for 'no box' on the stones of continuous ground."""

REG_SIGMA = 1e-8
"""Weight of the ``(sigma - sigma_des)^2`` regularisation (cost in m^2)."""

VERIFY_TOL = 1e-7
"""Tolerance of the independent check of a returned plan (boxes and z bounds), m."""

EXACT_RMSE = 1e-9
"""A verified plan with a stone RMSE below this (m) ends the multi-start early."""

_SOLVED = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_MAYBE = {"Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small"}


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------


@dataclass
class ViabilityResult:
    """Verdict of the full-preview oracle for one course.

    Attributes
    ----------
    viable : bool
        A step sequence exists that keeps every step's initial DCM inside the ROM failure
        rule (bounds (24)-(26) widened by ``viability_factor``), every touchdown in its box
        and the final DCM in the strict bounds.
    viable_strict : bool
        The same with the unwidened bounds (24)-(26) on every step.
    rmse_m : float
        Smallest step-position RMSE over the stones found for the ``viable`` problem, m
        (NaN when not viable).
    certified : bool
        The ``viable`` verdict is proven: a verified plan when viable, an infeasibility
        certificate of the convex relaxation when not. False: IPOPT found no solution from
        any start but the relaxation is feasible (viability unknown, reported not viable).
    T : (n,) array
        Step durations of the best plan, s (NaN when not viable).
    touchdowns : (n, 2) array
        World touchdown positions of the best plan (approach steps included), m.
    status : str
        ``"viable"``, ``"infeasible (certified: interval)"``,
        ``"infeasible (certified: relaxation)"`` or ``"unknown (relaxation feasible)"``.
    z : (n + 1, 2) array
        Initial DCMs ``z_0 .. z_n`` of the best plan (each in its own contact frame), m.
    rmse_strict_m : float
        RMSE of the best plan found under the strict bounds, m (NaN if none).
    certified_strict : bool
        Same meaning as ``certified`` for ``viable_strict``.
    T_strict, touchdowns_strict, z_strict : arrays
        Plan found under the strict bounds (NaN when none).
    solve_s : float
        Wall time of the whole verdict (both problems, all starts, relaxations), s.
    starts : int
        IPOPT solves run.
    """

    viable: bool
    viable_strict: bool
    rmse_m: float
    certified: bool
    T: np.ndarray
    touchdowns: np.ndarray
    status: str
    z: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    rmse_strict_m: float = math.nan
    certified_strict: bool = False
    T_strict: np.ndarray = field(default_factory=lambda: np.zeros(0))
    touchdowns_strict: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    z_strict: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    solve_s: float = 0.0
    starts: int = 0
    seed: int | None = None

    def csv_row(self) -> list[object]:
        """The ``viability.csv`` row (:data:`VIABILITY_COLUMNS`)."""
        return [
            "" if self.seed is None else int(self.seed),
            int(self.viable),
            _fmt(self.rmse_m),
            int(self.viable_strict),
            int(self.certified),
            self.status,
            f"{self.solve_s:.4f}",
            _fmt(self.rmse_strict_m),
            int(self.certified_strict),
            len(self.T),
        ]


@dataclass
class _Problem:
    """Numbers of one course for the NLP and the relaxation (all world frame, m)."""

    n: int
    z0: np.ndarray  # (2,)
    p0: np.ndarray  # (2,) initial stance foot
    centers: np.ndarray  # (n, 2)
    half: np.ndarray  # (n, 2)
    weight: np.ndarray  # (n,) 1 on stones, 0 on approach
    zlo: np.ndarray  # (n + 1, 2) bounds of z_0..z_n
    zhi: np.ndarray
    smin: np.ndarray  # (n,) bounds of sigma per step
    smax: np.ndarray
    guesses: list[np.ndarray]  # initial x vectors
    push: np.ndarray | None = None  # (n, 2) DCM offsets of known pushes, see push_offsets
    cop: np.ndarray | None = None  # (2,) centre-of-pressure limit of an ankle (None: point foot)
    a0: float = 1.0  # the first step's CoP coefficient (exp(-lambda t) inside a step)
    ulo: np.ndarray | None = None  # (n, 2) bounds of the steps p_i - p_(i-1) (None: free)
    uhi: np.ndarray | None = None

    def v_max(self, smax: np.ndarray | None = None) -> np.ndarray:
        """(n, 2) bound of ``|v_i|``, the DCM the CoP can move in step i (0: point foot)."""
        s1 = self.smax if smax is None else smax
        if self.cop is None:
            return np.zeros((self.n, 2))
        a = np.ones(self.n)
        a[0] = self.a0
        return np.maximum(a * s1 - 1.0, 0.0)[:, None] * self.cop[None, :]


@dataclass
class _Plan:
    ok: bool
    rmse: float = math.nan
    sigma: np.ndarray | None = None
    z: np.ndarray | None = None  # (n + 1, 2)
    p: np.ndarray | None = None  # (n, 2)
    status: str = ""
    v: np.ndarray | None = None  # (n, 2) CoP terms (ankle problems)


# ---------------------------------------------------------------------------------------
# NLP (compiled once per course length)
# ---------------------------------------------------------------------------------------


class _Solver:
    """IPOPT solver of the whole-course NLP for ``n`` steps.

    Decision vector ``x = [sigma (n), d (n, 2) row-major, z_1..z_n (n, 2) row-major]``;
    parameters ``[z0 (2), dc (n, 2), weight (n), sigma_des, e (n, 2)]`` with
    ``dc_i = c_i - c_(i-1)`` the nominal step between target centres (``c_(-1)`` = initial
    stance) and ``e_i`` the initial-DCM offset of a known push during step i
    (:func:`push_offsets`): ``z_i = sigma_i (z_(i-1) + e_i) - u_i``.

    With ``cop`` (an ankle), ``x`` ends with ``v (n, 2)`` and the map is
    ``z_i = sigma_i (z_(i-1) + e_i) - u_i - v_i`` with ``|v_i| <= (a_i sigma_i - 1) c``
    per axis: a centre of pressure inside ``[-c, c]`` about the stance foot (any profile
    over the step) moves the step's final DCM by at most ``(exp(lambda (T - t)) - 1) c``;
    ``a_0`` (parameter) is ``exp(-lambda t)`` for a state at step time ``t``, ``a_i = 1``
    after. The parameters end with ``[c (2), a_0]``.

    With ``steps`` (the legs' reach, :attr:`_Problem.ulo`), every step
    ``u_i = p_i - p_(i-1)`` is bounded, ``ulo_i <= u_i <= uhi_i`` (rows ``<= 0``), and the
    parameters end with ``[ulo (n, 2), uhi (n, 2)]`` (row-major).
    """

    def __init__(self, n: int, max_iter: int = 300, cop: bool = False, steps: bool = False):
        self.n = n
        self.cop = cop
        self.steps = steps
        sig = ca.SX.sym("sigma", n)
        d = ca.SX.sym("d", n, 2)
        z = ca.SX.sym("z", n, 2)
        z0 = ca.SX.sym("z0", 1, 2)
        dc = ca.SX.sym("dc", n, 2)
        wt = ca.SX.sym("w", n)
        sdes = ca.SX.sym("sdes")
        e = ca.SX.sym("e", n, 2)
        v = ca.SX.sym("v", n, 2)
        cl = ca.SX.sym("c", 1, 2)
        a0 = ca.SX.sym("a0")
        ul = ca.SX.sym("ulo", n, 2)
        uh = ca.SX.sym("uhi", n, 2)
        g = []
        h = []  # ankle rows, <= 0
        f = 0
        z_prev = z0
        d_prev = ca.SX.zeros(1, 2)
        for i in range(n):
            u = dc[i, :] + d[i, :] - d_prev
            rhs = sig[i] * (z_prev + e[i, :]) - u
            if cop:
                rhs = rhs - v[i, :]
                reach = ((a0 if i == 0 else 1.0) * sig[i] - 1.0) * cl
                h.append((v[i, :] - reach).T)
                h.append((-v[i, :] - reach).T)
            if steps:
                h.append((u - uh[i, :]).T)
                h.append((ul[i, :] - u).T)
            g.append((z[i, :] - rhs).T)
            f = f + wt[i] * ca.sumsqr(d[i, :]) + REG_SIGMA * (sig[i] - sdes) ** 2
            z_prev = z[i, :]
            d_prev = d[i, :]
        xs = [sig, ca.reshape(d.T, -1, 1), ca.reshape(z.T, -1, 1)]
        ps = [z0.T, ca.reshape(dc.T, -1, 1), wt, sdes, ca.reshape(e.T, -1, 1)]
        if cop:
            xs.append(ca.reshape(v.T, -1, 1))
            ps += [cl.T, a0]
        if steps:
            ps += [ca.reshape(ul.T, -1, 1), ca.reshape(uh.T, -1, 1)]
        x = ca.vertcat(*xs)
        p = ca.vertcat(*ps)
        self.n_eq = 2 * n
        self.n_in = (4 * n if cop else 0) + (4 * n if steps else 0)
        nlp = {"x": x, "p": p, "f": 1e2 * f, "g": ca.vertcat(*g, *h)}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-9,
            "ipopt.constr_viol_tol": 1e-10,
            "ipopt.max_iter": max_iter,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "error_on_fail": False,
        }
        tag = ("_cop" if cop else "") + ("_steps" if steps else "")
        self.solver = ca.nlpsol(f"viability_{n}{tag}", "ipopt", nlp, opts)
        self.lbg = np.concatenate([np.zeros(self.n_eq), np.full(self.n_in, -np.inf)])
        self.ubg = np.zeros(self.n_eq + self.n_in)

    def solve(
        self, prob: _Problem, x0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, p: np.ndarray
    ) -> tuple[str, np.ndarray]:
        x0 = np.clip(x0, lbx, ubx)
        res = self.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        status = str(self.solver.stats().get("return_status", ""))
        return status, np.asarray(res["x"]).ravel()


_SOLVERS: dict[tuple[int, bool, bool], _Solver] = {}


def _solver(n: int, cop: bool = False, steps: bool = False) -> _Solver:
    s = _SOLVERS.get((n, cop, steps))
    if s is None:
        s = _SOLVERS[(n, cop, steps)] = _Solver(n, cop=cop, steps=steps)
    return s


# ---------------------------------------------------------------------------------------
# Problem data
# ---------------------------------------------------------------------------------------


def _z_box(params: ALIPParams, side: int, factor: float) -> tuple[np.ndarray, np.ndarray]:
    bx = expand_bounds(z_bounds_x(params), factor)
    by = expand_bounds(z_bounds_y(params, side), factor)
    return np.array([bx[0], by[0]]), np.array([bx[1], by[1]])


def initial_dcm(course: Course, params: ALIPParams | None = None) -> np.ndarray:
    """Initial DCM ``z_0`` of the ROM loop (initial stance frame, m).

    Uses :meth:`footstep_opt.rom.ROMSimulator.initial_state`'s formula (standing on the
    initial stance foot, CoM shifted toward the swing side by ``w / (sigma_des + 1)``, zero
    angular momentum) and :func:`footstep_opt.alip.dcm_from_state`.
    """
    p = params or ALIPParams()
    side = course.first_swing_side
    state = np.array([0.0, side * course.step_width / (p.sigma_des + 1.0), 0.0, 0.0])
    return np.asarray(dcm_from_state(p, state), dtype=float)


def push_offsets(course: Course, params: ALIPParams) -> np.ndarray:
    """Initial-DCM offsets ``e_i`` (n, 2) of the course's pushes, m.

    A horizontal force F on the CoM adds ``F / (lambda m)`` to the DCM rate (from (1), (2)),
    so a push over ``[t1, t2]`` of step i (ending before its touchdown: ``t2 <= T_min``)
    changes its final DCM as ``sigma_i (z_(i-1) + e_i)`` with
    ``e_i = F / (lambda^2 m) (exp(-lambda t1) - exp(-lambda t2))``.
    """
    lam, m = params.lam, params.mass
    e = np.zeros((course.n_steps, 2))
    for push in course.pushes:
        i = course.course_step(push.step)
        if push.t_end > params.T_min:
            raise ValueError("push windows must end before T_min for the oracle")
        k = (math.exp(-lam * push.t_start) - math.exp(-lam * push.t_end)) / (lam * lam * m)
        e[i] += k * np.asarray(push.force, dtype=float)
    return e


def _problem(
    course: Course,
    params: ALIPParams,
    factor: float,
    z0: np.ndarray | None = None,
    start: int = 0,
    p0: np.ndarray | None = None,
    sigma0_min: float | None = None,
    bound_z0: bool | None = None,
) -> _Problem:
    """The numbers of course steps ``start .. n_steps - 1`` for the NLP and relaxation.

    ``start > 0`` (with ``p0``, the stance foot of step ``start``, and ``z0``) poses the
    rest of a course from a state inside it; ``sigma0_min`` raises the first step's lower
    bound on ``sigma`` (a step already under way cannot end before now). ``bound_z0``
    (default: ``start == 0``) keeps the first ``z`` inside its step's bounds; without it
    the first ``z`` is the state given inside a step, not a step's initial DCM.
    """
    n = course.n_steps - start
    if n < 1:
        raise ValueError(f"start = {start}: the course has {course.n_steps} steps")
    targets = course.targets[start:]
    centers = np.array([t.center for t in targets], dtype=float)
    half = np.array([t.half_size for t in targets], dtype=float)
    weight = np.array([1.0 if t.is_stone else 0.0 for t in targets])
    if course.flat:
        half[weight > 0] = FLAT_HALF_SIZE
    zlo = np.empty((n + 1, 2))
    zhi = np.empty((n + 1, 2))
    for i in range(n + 1):
        f = factor if i < n else 1.0
        zlo[i], zhi[i] = _z_box(params, course.swing_side(start + i), f)
    if not (start == 0 if bound_z0 is None else bound_z0):
        zlo[0], zhi[0] = -np.inf, np.inf
    smin = np.full(n, params.sigma_min)
    smax = np.full(n, params.sigma_max)
    if sigma0_min is not None:
        smin[0] = max(smin[0], float(sigma0_min))
    z0 = initial_dcm(course, params) if z0 is None else np.asarray(z0, dtype=float)
    guesses = []
    for T in (params.T_des, params.T_min, params.T_max):
        s = np.clip(float(params.sigma(T)), smin, smax)
        zg = np.empty((n, 2))
        for i in range(1, n + 1):
            if start + i < course.n_steps:
                tg = course.targets[start + i]
                L, W, side = tg.L, tg.W, tg.side
            else:
                L, W, side = 0.0, 0.0, course.swing_side(course.n_steps)
            si = float(s[min(i, n - 1)])
            zg[i - 1] = [nominal_dcm_x(L, si), nominal_dcm_y(side, W, si, course.step_width)]
        zg = np.clip(zg, zlo[1:], zhi[1:])
        guesses.append(np.concatenate([s, np.zeros(2 * n), zg.ravel()]))
    push = None
    if course.pushes:
        push = push_offsets(course, params)[start:]
        if not np.any(push):
            push = None
    return _Problem(
        push=push,
        n=n,
        z0=z0,
        p0=np.asarray(course.initial_stance if p0 is None else p0, dtype=float),
        centers=centers,
        half=half,
        weight=weight,
        zlo=zlo,
        zhi=zhi,
        smin=smin,
        smax=smax,
        guesses=guesses,
    )


def _bounds(prob: _Problem) -> tuple[np.ndarray, np.ndarray]:
    lbx = [prob.smin, (-prob.half).ravel(), prob.zlo[1:].ravel()]
    ubx = [prob.smax, prob.half.ravel(), prob.zhi[1:].ravel()]
    if prob.cop is not None:
        vm = prob.v_max().ravel()
        lbx.append(-vm)
        ubx.append(vm)
    return np.concatenate(lbx), np.concatenate(ubx)


def _params_vec(prob: _Problem, sigma_des: float) -> np.ndarray:
    prev = np.vstack([prob.p0, prob.centers[:-1]])
    dc = prob.centers - prev
    push = prob.push if prob.push is not None else np.zeros((prob.n, 2))
    pv = [prob.z0, dc.ravel(), prob.weight, [sigma_des], push.ravel()]
    if prob.cop is not None:
        pv += [prob.cop, [prob.a0]]
    if prob.ulo is not None:
        pv += [np.asarray(prob.ulo, float).ravel(), np.asarray(prob.uhi, float).ravel()]
    return np.concatenate(pv)


def _verify(prob: _Problem, x: np.ndarray) -> _Plan:
    """Independent check of an NLP point; rebuilds u from (sigma, z) so (10) holds."""
    n = prob.n
    if not np.all(np.isfinite(x)):
        return _Plan(False, status="non-finite")
    sigma = x[:n]
    z = np.vstack([prob.z0, x[3 * n : 5 * n].reshape(n, 2)])
    push = prob.push if prob.push is not None else 0.0
    u = sigma[:, None] * (z[:-1] + push) - z[1:]
    tol = VERIFY_TOL
    v = None
    if prob.cop is not None:
        v = x[5 * n : 7 * n].reshape(n, 2)
        # the CoP's reach at this sigma, clipped into it: the check below stays exact
        reach = prob.v_max(sigma)
        v = np.clip(v, -reach, reach)
        u = u - v
    p = prob.p0 + np.cumsum(u, axis=0)
    if prob.ulo is not None:
        du = np.diff(np.vstack([prob.p0, p]), axis=0)
        if np.any(du < prob.ulo - tol) or np.any(du > prob.uhi + tol):
            return _Plan(False, status="verification failed")
    ok = bool(
        np.all(sigma >= prob.smin * (1 - 1e-9))
        and np.all(sigma <= prob.smax * (1 + 1e-9))
        and np.all(np.abs(p - prob.centers) <= prob.half + tol)
        and np.all(z >= prob.zlo - tol)
        and np.all(z <= prob.zhi + tol)
    )
    if not ok:
        return _Plan(False, status="verification failed")
    err2 = np.sum((p - prob.centers) ** 2, axis=1)
    m = prob.weight > 0
    rmse = float(np.sqrt(np.mean(err2[m]))) if np.any(m) else 0.0
    return _Plan(True, rmse, sigma.copy(), z, p, "optimal", v)


def _solve_nlp(
    prob: _Problem,
    params: ALIPParams,
    extra_starts: Sequence[np.ndarray] = (),
    first_only: bool = False,
) -> tuple[_Plan, int]:
    solver = _solver(prob.n, prob.cop is not None, prob.ulo is not None)
    lbx, ubx = _bounds(prob)
    pv = _params_vec(prob, params.sigma_des)
    best = _Plan(False, status="no start converged")
    runs = 0
    pad = np.zeros(2 * prob.n) if prob.cop is not None else np.zeros(0)
    for x0 in [*extra_starts, *prob.guesses]:
        if x0.size < lbx.size:
            x0 = np.concatenate([x0, pad])
        status, x = solver.solve(prob, x0, lbx, ubx, pv)
        runs += 1
        plan = _verify(prob, x) if status in _SOLVED or status in _MAYBE else None
        if plan is not None and plan.ok:
            if not best.ok or plan.rmse < best.rmse - 1e-12:
                best = plan
            if first_only or best.rmse < EXACT_RMSE:
                break  # nothing left to improve
        elif not best.ok:
            best.status = status
    return best, runs


def _x_from_plan(plan: _Plan, prob: _Problem) -> np.ndarray:
    assert plan.sigma is not None and plan.z is not None and plan.p is not None
    parts = [plan.sigma, (plan.p - prob.centers).ravel(), plan.z[1:].ravel()]
    if prob.cop is not None:
        parts.append((plan.v if plan.v is not None else np.zeros((prob.n, 2))).ravel())
    return np.concatenate(parts)


# ---------------------------------------------------------------------------------------
# Infeasibility certificates: interval propagation and McCormick relaxation (LP)
# ---------------------------------------------------------------------------------------


def _intervals(prob: _Problem, passes: int = 20) -> tuple[np.ndarray, np.ndarray] | None:
    """Forward/backward interval propagation of the z bounds through (10).

    Returns the tightened ``(zlo, zhi)`` (n + 1, 2) or None when an interval empties
    (a proof of infeasibility).
    """
    n = prob.n
    lo, hi = prob.zlo.copy(), prob.zhi.copy()
    lo[0] = hi[0] = prob.z0
    if np.any(prob.z0 < prob.zlo[0] - VERIFY_TOL) or np.any(prob.z0 > prob.zhi[0] + VERIFY_TOL):
        return None
    # step u_i = p_i - p_(i-1) in [ulo, uhi]
    plo = prob.centers - prob.half
    phi = prob.centers + prob.half
    prev_lo = np.vstack([prob.p0, plo[:-1]])
    prev_hi = np.vstack([prob.p0, phi[:-1]])
    ulo, uhi = plo - prev_hi, phi - prev_lo
    if prob.ulo is not None:  # the legs' reach
        ulo, uhi = np.maximum(ulo, prob.ulo), np.minimum(uhi, prob.uhi)
        if np.any(ulo > uhi + 1e-12):
            return None
    vm = prob.v_max()  # the CoP's reach (0: point foot)
    ulo, uhi = ulo - vm, uhi + vm  # u + v: the step and the CoP's share of the DCM
    for _ in range(passes):
        changed = False
        for i in range(n):  # forward: z_(i+1) = sigma z_i - u_i
            s0, s1 = prob.smin[i], prob.smax[i]
            cands = np.stack([s0 * lo[i], s0 * hi[i], s1 * lo[i], s1 * hi[i]])
            nlo = np.maximum(lo[i + 1], cands.min(0) - uhi[i])
            nhi = np.minimum(hi[i + 1], cands.max(0) - ulo[i])
            changed |= bool(np.any(nlo > lo[i + 1] + 1e-12) or np.any(nhi < hi[i + 1] - 1e-12))
            lo[i + 1], hi[i + 1] = nlo, nhi
            if np.any(nlo > nhi + 1e-12):
                return None
        for i in range(n - 1, 0, -1):  # backward: z_i = (z_(i+1) + u_i) / sigma
            s0, s1 = prob.smin[i], prob.smax[i]
            a, b = lo[i + 1] + ulo[i], hi[i + 1] + uhi[i]
            cands = np.stack([a / s0, a / s1, b / s0, b / s1])
            nlo = np.maximum(lo[i], cands.min(0))
            nhi = np.minimum(hi[i], cands.max(0))
            changed |= bool(np.any(nlo > lo[i] + 1e-12) or np.any(nhi < hi[i] - 1e-12))
            lo[i], hi[i] = nlo, nhi
            if np.any(nlo > nhi + 1e-12):
                return None
        if not changed:
            break
    return lo, hi


def _relaxation_infeasible(prob: _Problem, lo: np.ndarray, hi: np.ndarray) -> bool:
    """McCormick LP of the problem; True only with a verified Farkas certificate.

    LP variables ``x = [sigma (n), p (n, 2), z_1..z_n (n, 2), w (n, 2)]`` (``w_i`` stands for
    ``sigma_i z_i``), box ``B`` from the bounds; rows ``A x <= b`` (McCormick) and
    ``A x = b`` (dynamics ``z_(i+1) = w_i - p_i + p_(i-1)``).
    """
    import clarabel

    n = prob.n
    cop = prob.cop is not None
    nv = 9 * n if cop else 7 * n
    i_s = np.arange(n)
    i_p = n + np.arange(2 * n).reshape(n, 2)
    i_z = 3 * n + np.arange(2 * n).reshape(n, 2)  # z_(i+1)
    i_w = 5 * n + np.arange(2 * n).reshape(n, 2)
    i_v = 7 * n + np.arange(2 * n).reshape(n, 2)  # CoP terms (ankle problems only)
    # variable box
    xl = np.empty(nv)
    xu = np.empty(nv)
    if cop:
        vm = prob.v_max()
        xl[i_v], xu[i_v] = -vm, vm
    xl[i_s], xu[i_s] = prob.smin, prob.smax
    xl[i_p], xu[i_p] = prob.centers - prob.half, prob.centers + prob.half
    xl[i_z], xu[i_z] = lo[1:], hi[1:]
    for i in range(n):
        s0, s1 = prob.smin[i], prob.smax[i]
        c = np.stack([s0 * lo[i], s0 * hi[i], s1 * lo[i], s1 * hi[i]])
        xl[i_w[i]], xu[i_w[i]] = c.min(0), c.max(0)

    eq_rows, eq_b = [], []
    in_rows, in_b = [], []
    for i in range(n):
        for a in range(2):
            # dynamics: z_(i+1) - w_i + p_i - p_(i-1) = 0
            r = {i_z[i, a]: 1.0, i_w[i, a]: -1.0, i_p[i, a]: 1.0}
            if cop:
                # z_(i+1) = w_i - u_i - v_i, and |v_i| <= (a_i sigma_i - 1) c (linear)
                r[i_v[i, a]] = 1.0
                ai = prob.a0 if i == 0 else 1.0
                c = float(prob.cop[a])
                in_rows.append({i_v[i, a]: 1.0, i_s[i]: -ai * c})
                in_b.append(-c)
                in_rows.append({i_v[i, a]: -1.0, i_s[i]: -ai * c})
                in_b.append(-c)
            rhs = 0.0
            if i == 0:
                rhs = prob.p0[a]
            else:
                r[i_p[i - 1, a]] = -1.0
            eq_rows.append(r)
            eq_b.append(rhs)
            # McCormick of w = sigma * z_i with z_i in [zl, zu], sigma in [s0, s1]
            zl, zu = lo[i, a], hi[i, a]
            s0, s1 = prob.smin[i], prob.smax[i]
            zi = None if i == 0 else i_z[i - 1, a]
            fixed = prob.z0[a] if i == 0 else None
            for sgn, sa, za in ((1, s0, zl), (1, s1, zu), (-1, s1, zl), (-1, s0, zu)):
                # sgn=+1: w >= sa z + za s - sa za  ->  -w + sa z + za s <= sa za
                # sgn=-1: w <= sa z + za s - sa za  ->   w - sa z - za s <= -sa za
                r = {i_w[i, a]: -float(sgn), i_s[i]: sgn * za}
                rhs = sgn * sa * za
                if zi is not None:
                    r[zi] = sgn * sa
                else:
                    rhs -= sgn * sa * fixed
                in_rows.append(r)
                in_b.append(rhs)
            if prob.ulo is not None:
                # the legs' reach: ulo <= p_i - p_(i-1) <= uhi
                r = {i_p[i, a]: 1.0}
                base = prob.p0[a] if i == 0 else 0.0
                if i > 0:
                    r[i_p[i - 1, a]] = -1.0
                in_rows.append(r)
                in_b.append(float(prob.uhi[i, a]) + base)
                in_rows.append({j: -c for j, c in r.items()})
                in_b.append(-float(prob.ulo[i, a]) - base)

    def mat(rows: list[dict[int, float]]) -> sp.csc_matrix:
        ii, jj, vv = [], [], []
        for k, r in enumerate(rows):
            for j, v in r.items():
                ii.append(k)
                jj.append(j)
                vv.append(v)
        return sp.csc_matrix((vv, (ii, jj)), shape=(len(rows), nv))

    Aeq, Ain = mat(eq_rows), mat(in_rows)
    beq, bin_ = np.asarray(eq_b), np.asarray(in_b)
    eye = sp.identity(nv, format="csc")
    A = sp.vstack([Aeq, Ain, eye, -eye], format="csc")
    b = np.concatenate([beq, bin_, xu, -xl])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(
        sp.csc_matrix((nv, nv)),
        np.zeros(nv),
        A,
        b,
        [clarabel.ZeroConeT(len(eq_b)), clarabel.NonnegativeConeT(len(in_b) + 2 * nv)],
        settings,
    )
    sol = solver.solve()
    if "Infeasible" not in str(sol.status) or "Dual" in str(sol.status):
        return False
    y = np.asarray(sol.z, dtype=float)
    ne, ni = len(eq_b), len(in_b)
    y_eq = y[:ne]
    y_in = np.maximum(y[ne : ne + ni], 0.0)
    # every feasible x in the box satisfies y_eq^T(beq - Aeq x) + y_in^T(bin - Ain x) >= 0;
    # infeasible if  b^T y < min_{x in box} r^T x  with r = A^T y (rows only).
    r = Aeq.T @ y_eq + Ain.T @ y_in
    lhs = float(beq @ y_eq + bin_ @ y_in)
    rhs = float(np.sum(np.minimum(r * xl, r * xu)))
    scale = float(np.sum(np.abs(r) * np.maximum(np.abs(xl), np.abs(xu)))) + abs(lhs) + 1e-300
    return lhs < rhs - 1e-9 * scale


def _certify(prob: _Problem) -> str:
    if prob.push is not None and np.any(prob.push):
        return "no plan found (pushes: relaxation not certified)"
    return _certify_no_push(prob)


def _certify_no_push(prob: _Problem) -> str:
    iv = _intervals(prob)
    if iv is None:
        return "infeasible (certified: interval)"
    if _relaxation_infeasible(prob, *iv):
        return "infeasible (certified: relaxation)"
    return "unknown (relaxation feasible)"


# ---------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------


def viability_for_course(
    course: Course,
    params: ALIPParams | None = None,
    viability_factor: float | None = None,
    z0: np.ndarray | None = None,
) -> ViabilityResult:
    """Full-preview viability verdict and smallest stone RMSE for one course.

    Parameters
    ----------
    course : Course
        The course (approach targets and stones, world frame).
    params : ALIPParams, optional
        Model parameters (default :class:`~footstep_opt.alip.ALIPParams`).
    viability_factor : float, optional
        Widening of the bounds (24)-(26) for ``viable``; default
        ``ROMOptions().viability_factor`` (the ROM failure rule, 3).
    z0 : (2,) array, optional
        Initial DCM of the first step (default: the ROM's standing start).

    Returns
    -------
    ViabilityResult
    """
    t0 = time.perf_counter()
    params = params or ALIPParams()
    if viability_factor is None:
        from footstep_opt.rom.simulator import ROMOptions

        viability_factor = ROMOptions().viability_factor
    n = course.n_steps
    nan_T = np.full(n, np.nan)
    nan_p = np.full((n, 2), np.nan)
    nan_z = np.full((n + 1, 2), np.nan)

    prob_w = _problem(course, params, viability_factor, z0)
    prob_s = _problem(course, params, 1.0, z0)
    plan_w, runs = _solve_nlp(prob_w, params)
    extra = [_x_from_plan(plan_w, prob_s)] if plan_w.ok else []
    plan_s, runs_s = _solve_nlp(prob_s, params, extra_starts=extra, first_only=False)
    runs += runs_s
    if not plan_s.ok and plan_w.ok:
        # the strict problem is a subset of the widened one: keep a widened plan that
        # already satisfies the strict bounds
        chk = _verify(prob_s, _x_from_plan(plan_w, prob_s))
        if chk.ok:
            plan_s = chk
    if plan_s.ok and (not plan_w.ok or plan_s.rmse < plan_w.rmse):
        plan_w = plan_s  # a strict plan is a widened plan too

    if plan_w.ok:
        status_w, cert_w = "viable", True
    else:
        status_w = _certify(prob_w)
        cert_w = status_w.startswith("infeasible")
    if plan_s.ok:
        cert_s = True
    else:
        cert_s = cert_w or _certify(prob_s).startswith("infeasible")

    lam = params.lam
    return ViabilityResult(
        viable=plan_w.ok,
        viable_strict=plan_s.ok,
        rmse_m=plan_w.rmse if plan_w.ok else math.nan,
        certified=cert_w,
        T=np.log(plan_w.sigma) / lam if plan_w.ok else nan_T,
        touchdowns=plan_w.p if plan_w.ok else nan_p,
        status=status_w,
        z=plan_w.z if plan_w.ok else nan_z,
        rmse_strict_m=plan_s.rmse if plan_s.ok else math.nan,
        certified_strict=cert_s,
        T_strict=np.log(plan_s.sigma) / lam if plan_s.ok else nan_T,
        touchdowns_strict=plan_s.p if plan_s.ok else nan_p,
        z_strict=plan_s.z if plan_s.ok else nan_z,
        solve_s=time.perf_counter() - t0,
        starts=runs,
        seed=course.seed,
    )


def push_recoverable(
    force: tuple[float, float],
    side: int = 1,
    L: float = 0.4,
    W: float = 0.0,
    stones: int = 12,
    t_start: float = 0.1,
    t_end: float = 0.2,
    params: ALIPParams | None = None,
) -> ViabilityResult:
    """Can any plan recover from a push that hits the nominal gait on constant stones?

    The robot walks the periodic gait of ``(L, W)`` (initial DCM (6), (7)); during the next
    step (swing ``side``) a force ``force`` (N) acts over ``[t_start, t_end]`` s. Only that
    step and the following ones may react, as a planner that learns of the push when it
    happens can (the pushed step's foot is still in the air). Answers with the oracle on
    ``stones`` constant stones.
    """
    from footstep_opt.terrain import Push, build_course

    p = params or ALIPParams()
    mirror = -1.0 if side < 0 else 1.0  # build_course starts with a left swing
    f = (float(force[0]), mirror * float(force[1]))
    course = build_course(
        "push-recovery",
        np.full(stones, L),
        np.full(stones, mirror * W),
        pushes=[Push(1, f, t_start, t_end)],
        approach_steps=0,
    )
    z0 = np.array(
        [
            nominal_dcm_x(L, p.sigma_des),
            nominal_dcm_y(1, mirror * W, p.sigma_des, course.step_width),
        ]
    )
    return viability_for_course(course, p, z0=z0)


def _one(job: tuple[str, int]) -> ViabilityResult:
    profile, seed = job
    res = viability_for_course(make_course(profile, seed=seed))
    res.seed = int(seed)
    return res


def run_viability(
    profile: str,
    seeds: Iterable[int],
    out_dir: str | Path,
    workers: int = 1,
    progress: bool = True,
) -> list[ViabilityResult]:
    """Oracle verdict for every seed of a profile; writes ``out_dir/viability.csv`` and
    ``out_dir/viability.json`` (:func:`write_viability_json`).

    A stone field (profile ``field`` or a field TOML file) is refused with a ValueError:
    its oracle is :func:`footstep_opt.analysis.field_oracle.run_field_viability` (the
    ``viability`` command chooses it).

    Parameters
    ----------
    profile : str
        Profile name or TOML file accepted by :func:`footstep_opt.terrain.make_course`.
    seeds : iterable of int
        Seeds of the random draws (e.g. ``range(0, 50)``).
    out_dir : str or Path
        Output directory (created).
    workers : int
        Worker processes (``> 1``: :mod:`multiprocessing` pool; each worker builds its own
        solver cache).
    progress : bool
        tqdm progress bar on stderr.

    Returns
    -------
    list[ViabilityResult]
        In seed order.
    """
    from footstep_opt.stone_field import FieldCourse

    seeds = [int(s) for s in seeds]
    jobs = [(str(profile), s) for s in seeds]
    first = make_course(str(profile), seed=seeds[0] if seeds else 0)  # fail early
    if isinstance(first, FieldCourse):
        raise ValueError(
            f"profile {profile}: a stone field, whose oracle is "
            "footstep_opt.analysis.field_oracle.run_field_viability"
        )
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f"viability {profile}", file=sys.stderr, unit="seed")
    results: list[ViabilityResult] = []
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(workers) as pool:
            for r in pool.imap(_one, jobs, chunksize=max(1, len(jobs) // (8 * workers))):
                results.append(r)
                if bar is not None:
                    bar.update(1)
    else:
        for job in jobs:
            results.append(_one(job))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    write_viability_csv(results, Path(out_dir) / "viability.csv")
    write_viability_json(str(profile), results, Path(out_dir) / "viability.json")
    return results


def write_viability_json(
    profile: str, results: Sequence[ViabilityResult], path: str | Path
) -> Path:
    """Write ``viability.json``: the profile, the seeds, the counts of viable, strictly
    viable and certified verdicts, and the provenance of the process that ran them."""
    import json

    from footstep_opt.provenance import provenance

    doc = {
        "profile": profile,
        "seeds": [r.seed for r in results],
        "viable": sum(bool(r.viable) for r in results),
        "viable_strict": sum(bool(r.viable_strict) for r in results),
        "certified": sum(bool(r.certified) for r in results),
        "provenance": provenance(),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def write_viability_csv(results: Sequence[ViabilityResult], path: str | Path) -> Path:
    """Write ``viability.csv`` (:data:`VIABILITY_COLUMNS`)."""
    return write_result_rows(VIABILITY_COLUMNS, results, path)


def write_result_rows(columns: Sequence[str], results: Sequence[Any], path: str | Path) -> Path:
    """Write ``columns`` and each result's ``csv_row()`` as a CSV file (folders made)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="utf-8", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(columns)
        for r in results:
            wr.writerow(r.csv_row())
    return path


def read_viability_csv(path: str | Path) -> list[dict[str, object]]:
    """Read a ``viability.csv`` back (``seed`` int, ``viable`` bool, ``rmse_m`` float)."""
    rows = []
    with Path(path).open(encoding="utf-8", newline="") as f:
        for row in csv.DictReader(f):
            out: dict[str, object] = dict(row)
            out["seed"] = int(row["seed"]) if row["seed"] else None
            out["viable"] = bool(read_bool(row["viable"]))
            out["rmse_m"] = float(row["rmse_m"]) if row["rmse_m"] else math.nan
            rows.append(out)
    return rows


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.6g}"
