"""``sqp-osqp``, ``sqp-clarabel``: sequential QP on the linearised bilinear dynamics.

Each iteration solves the QP of :func:`~footstep_opt.solvers.qp.linearized_qp` at the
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
import scipy.sparse as sp

from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.qp import convexify_blocks, linearized_qp, make_engine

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
        self._other = np.setdiff1d(np.arange(self.tpl.m), self._bil)
        f_s = F.f / F.scale
        self._merit_fn = FastFunction(
            ca.Function("sqp_merit", [F.x, F.p], [f_s, ca.gradient(f_s, F.x), F.g_bil])
        )
        # Dense index maps: n is small (7N at most), dense products beat scipy.sparse here.
        P = self.tpl.P_pattern.tocoo()
        self._P_rc = (P.row, P.col, self._csc_order(self.tpl.P_pattern))
        # Nonzeros of the non-dynamics rows, renumbered: the merit's linear violation.
        A = self.tpl.A_pattern.tocoo()
        order = self._csc_order(self.tpl.A_pattern)
        new_row = -np.ones(self.tpl.m, dtype=np.int64)
        new_row[self._other] = np.arange(len(self._other))
        keep = new_row[A.row] >= 0
        self._A_o_rc = (new_row[A.row[keep]], A.col[keep], order[keep])
        self._n = self.tpl.n
        self._y: np.ndarray | None = None
        self._y_bil: np.ndarray | None = None

    def reset(self, full: bool = False) -> None:
        super().reset(full)
        self._y = self._y_bil = None

    @property
    def name(self) -> str:  # type: ignore[override]
        base = f"sqp-{self.engine_name}"
        return base if self.mode == "converged" else f"{base}-rti"

    # -- helpers -----------------------------------------------------------------------
    @staticmethod
    def _csc_order(M: sp.csc_matrix) -> np.ndarray:
        """Permutation from COO order (as ``tocoo`` gives it) to the CSC nonzero order."""
        ids = sp.csc_matrix((np.arange(M.nnz, dtype=float) + 1, M.indices, M.indptr), M.shape)
        return ids.tocoo().data.astype(np.int64) - 1

    def _sym_matvec(self, P_nz: np.ndarray, v: np.ndarray) -> np.ndarray:
        r, c, order = self._P_rc
        H = np.zeros((self._n, self._n))
        H[r, c] = P_nz[order]
        H[c, r] = P_nz[order]
        return H @ v

    def _dense_A_other(self, A_nz: np.ndarray) -> np.ndarray:
        """Dense rows of ``A`` other than the dynamics (bounds, linear constraints)."""
        r, c, order = self._A_o_rc
        A = np.zeros((len(self._other), self._n))
        A[r, c] = A_nz[order]
        return A

    @staticmethod
    def _violation(x, A_o, lo_o, hi_o, g) -> float:
        """L1 violation: dynamics residual ``g`` plus the linear rows ``A_o`` (not dynamics)."""
        r = A_o @ x
        return float(
            np.abs(g).sum() + np.maximum(lo_o - r, 0.0).sum() + np.maximum(r - hi_o, 0.0).sum()
        )

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        x = x0.copy()
        n_bil = len(self._bil)
        y_bil = self._y_bil if self._y_bil is not None else np.zeros(n_bil)
        y_full = self._y
        mu = 0.0
        qp_count = 0
        converged = stalled = False
        for it in range(self.max_iter):
            P_nz, _, A_nz, lo, hi = self.tpl.evaluate(x, y_bil, p)
            P_nz = convexify_blocks(P_nz, self.tpl.meta["blocks"], self.floor)
            f0, grad, g0 = (v.copy() for v in self._merit_fn(x, p))
            f0 = float(f0[0])
            q = grad - self._sym_matvec(P_nz, x)
            res = self.engine.solve(P_nz, q, A_nz, lo, hi, x0=x, y0=y_full)
            qp_count += 1
            if res.status != "optimal":
                if it == 0:
                    return RawResult(res.status, iterations=qp_count)
                break
            d = res.x - x
            if self.mode == "rti":
                x, y_full = res.x, res.y
                y_bil = res.y[self._bil]
                converged = True
                break
            step = float(np.max(np.abs(d)))
            if step <= self.tol * (1.0 + float(np.max(np.abs(x)))):
                # Converged: the QP step is at the level of the QP solver's accuracy.
                x, y_full, y_bil = res.x, res.y, res.y[self._bil]
                converged = True
                break
            mu = max(mu, 1.1 * float(np.max(np.abs(res.y))) + 1e-9)
            o = self._other
            A, lo_o, hi_o = self._dense_A_other(A_nz), lo[o], hi[o]
            c0 = self._violation(x, A, lo_o, hi_o, g0)
            phi0 = f0 + mu * c0
            D = float(grad @ d) - mu * c0
            if D > -1e-12 * (1.0 + abs(phi0)):
                # Not a descent direction for the merit: the (inexact) QP step carries no
                # information beyond the QP solver's accuracy. Stop here.
                stalled = True
                break
            a = 1.0
            for _ in range(MAX_BACKTRACKS):
                xt = x + a * d
                ft, _, gt = self._merit_fn(xt, p)
                phi = float(ft[0]) + mu * self._violation(xt, A, lo_o, hi_o, gt)
                if phi <= phi0 + 1e-4 * a * D + 1e-12:
                    break
                a *= 0.5
            x = x + a * d
            y_bil = y_bil + a * (res.y[self._bil] - y_bil)
            y_full = res.y
            if a * step <= self.tol * (1.0 + float(np.max(np.abs(x)))):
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
