"""``sqp-osqp``, ``sqp-clarabel``: sequential QP on the linearised bilinear dynamics.

Each iteration solves the QP of :func:`~footstep_opt.solvers.qp_templates.linearized_qp` at the
current point, with the exact Lagrangian Hessian whose coupled blocks
``{sigma^k, z^(k-1)}`` are convexified by eigenvalue clipping, then takes a step chosen by
a backtracking (Armijo) line search on the exact L1 merit function
``f + mu (|g_bil|_1 + linear violation)``, ``mu`` above the largest QP multiplier.

``mode="converged"`` iterates to a KKT point (step below ``tol``); ``mode="rti"``
(real-time iteration) takes one full QP step per call from the warm start, as in
real-time MPC, and relies on being called again at the next planner period.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.engines import make_engine
from footstep_opt.solvers.engines.base import DenseMaps
from footstep_opt.solvers.qp_templates import INF, convexify_blocks, linearized_qp

MAX_BACKTRACKS = 8
"""Halvings of the step before the line search gives up and takes the smallest one."""


class SQPBackend(Backend):
    """Sequential QP with line search (or one real-time iteration)."""

    engine_name = "osqp"

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        mode: str = "converged",
        max_iter: int = 50,
        tol: float = 1e-6,
        hessian_floor: float = 1e-10,
        **engine_settings,
    ):
        super().__init__(horizon, z_bounds, stones)
        if mode not in ("converged", "rti"):
            raise ValueError(f"SQP mode must be 'converged' or 'rti', got {mode!r}")
        self.mode, self.max_iter, self.tol, self.floor = mode, max_iter, tol, hessian_floor
        F = self.form
        self.tpl = linearized_qp(F, lagrangian_hessian=True)
        if self.engine_name == "osqp":
            # The QP only gives a search direction and the merit line search checks it, so
            # an OSQP iterate stopped by max_iter is used whatever its residuals: on the
            # badly scaled soft-bound QPs after a hard push OSQP cannot reach its tolerance,
            # and its 4000th iterate still leads to the IPOPT/Clarabel solution. In RTI mode
            # (no line search) the next call, 40 ms later, corrects an inexact step; failing
            # instead would leave the planner with a stale plan.
            engine_settings.setdefault("accept_residual", math.inf)
        self.engine = make_engine(self.engine_name, self.tpl, **engine_settings)
        self._bil = self.tpl.meta["bil_rows"]
        self._compile_iteration()
        # Dense P for the gradient correction (n is small, 7N at most); no rows of A.
        self._dense = DenseMaps(self.tpl, rows=np.zeros(0, dtype=np.int64))
        self._y: np.ndarray | None = None
        self._y_bil: np.ndarray | None = None

    def _compile_iteration(self) -> None:
        """One CasADi call per iteration and one per line-search trial.

        ``_iter_fn(x, y_bil, p)``: the QP template's ``(P_nz, A_nz, lo, hi)`` at ``x``, the
        gradient of the scaled cost, the cost and the constraint violation ``c`` (the L1
        norm of the dynamics residual plus the violation of the linear rows and bounds).
        ``_merit_fn(x, p)``: ``(cost, c)`` for the L1 merit ``cost + mu c``.
        """
        F, tpl = self.form, self.tpl
        xbar = ca.SX.sym("xbar", F.n_x)
        ybar = ca.SX.sym("ybar", F.g_bil.shape[0])
        f_s = F.f / F.scale

        def below(v: ca.SX, lo: ca.SX) -> ca.SX:
            return ca.sum1(ca.fmax(lo - v, 0.0)) if v.shape[0] else ca.SX(0)

        lin = F.g_lin
        c = (
            ca.sum1(ca.fabs(F.g_bil))
            + below(lin, F.lbg_lin)
            + below(-lin, -F.ubg_lin)
            + below(F.x, F.lbx)
            + below(-F.x, -F.ubx)
        )
        at = [ca.substitute(e, F.x, xbar) for e in (ca.gradient(f_s, F.x), f_s, c)]
        P_nz, _, A_nz, lo, hi = tpl.fn(xbar, ybar, F.p)
        lo, hi = ca.fmax(lo, -INF), ca.fmin(hi, INF)
        self._iter_fn = FastFunction(
            ca.Function("sqp_iter", [xbar, ybar, F.p], [P_nz, A_nz, lo, hi, *at])
        )
        self._merit_fn = FastFunction(ca.Function("sqp_merit", [F.x, F.p], [f_s, c]))

    def reset(self, full: bool = False) -> None:
        super().reset(full)
        self._y = self._y_bil = None

    @property
    def name(self) -> str:  # type: ignore[override]
        base = f"sqp-{self.engine_name}"
        return base if self.mode == "converged" else f"{base}-rti"

    def _qp(self, x: np.ndarray, y_bil: np.ndarray, p: np.ndarray, y_full):
        """The SQP subproblem at ``x``: ``(QP result, gradient, cost, violation)``."""
        P_nz, A_nz, lo, hi, grad, f0, c0 = self._iter_fn(x, y_bil, p)
        P_nz = convexify_blocks(P_nz, self.tpl.meta["blocks"], self.floor)
        # The QP is in x itself: its linear term is the gradient minus P x.
        q = grad - self._dense.dense_H(P_nz) @ x
        res = self.engine.solve(P_nz, q, A_nz, lo, hi, x0=x, y0=y_full)
        return res, grad, float(f0[0]), float(c0[0])

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        x = x0
        y_bil = self._y_bil if self._y_bil is not None else np.zeros(len(self._bil))
        y_full = self._y
        if self.mode == "rti":
            res = self._qp(x, y_bil, p, y_full)[0]
            if res.status != "optimal":
                return RawResult(res.status, iterations=1)
            self._y, self._y_bil = res.y, res.y[self._bil]
            info = {"converged": True, "stalled": False, "merit_mu": 0.0}
            return RawResult("optimal", res.x, iterations=1, info=info)
        mu = 0.0
        qp_count = 0
        converged = stalled = False
        for it in range(self.max_iter):
            res, grad, f0, c0 = self._qp(x, y_bil, p, y_full)
            qp_count += 1
            if res.status != "optimal":
                if it == 0:
                    return RawResult(res.status, iterations=qp_count)
                break
            d = res.x - x
            step = float(np.abs(d).max())
            scale = self.tol * (1.0 + float(np.abs(x).max()))
            if step <= scale:
                # Converged: the QP step is at the level of the QP solver's accuracy.
                x, y_full, y_bil = res.x, res.y, res.y[self._bil]
                converged = True
                break
            mu = max(mu, 1.1 * float(np.abs(res.y).max()) + 1e-9)
            phi0 = f0 + mu * c0
            D = float(grad @ d) - mu * c0
            if D > -1e-12 * (1.0 + abs(phi0)):
                # Not a descent direction for the merit: the (inexact) QP step carries no
                # information beyond the QP solver's accuracy. Stop here.
                stalled = True
                break
            a = 1.0
            for _ in range(MAX_BACKTRACKS):
                ft, ct = self._merit_fn(x + a * d, p)
                if float(ft[0]) + mu * float(ct[0]) <= phi0 + 1e-4 * a * D + 1e-12:
                    break
                a *= 0.5
            x = x + a * d
            y_bil = y_bil + a * (res.y[self._bil] - y_bil)
            y_full = res.y
            if a * step <= scale:
                # The merit cannot be decreased beyond the QP solver's accuracy: stop
                # (the QP's step is inexact, OSQP stops at eps 1e-7 and may not polish).
                stalled = True
                break
        self._y, self._y_bil = y_full, y_bil
        info = {"converged": converged, "stalled": stalled, "merit_mu": mu}
        return RawResult("optimal", x, iterations=qp_count, info=info)


class SQPOSQP(SQPBackend):
    engine_name = "osqp"


class SQPClarabel(SQPBackend):
    engine_name = "clarabel"
