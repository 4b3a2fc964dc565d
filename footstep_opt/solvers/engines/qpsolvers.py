"""Any other QP solver, through :mod:`qpsolvers` (one-shot calls)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from footstep_opt.solvers.engines.base import DenseMaps, QPResult
from footstep_opt.solvers.qp_templates import INF, QPTemplate


class QpsolversEngine:
    """Any solver that :mod:`qpsolvers` has installed, through one-shot ``solve_problem``.

    The QP is passed as ``G y <= h`` (finite inequality sides), ``A_eq y = b`` and box
    bounds, dense or sparse as the solver prefers. One-shot: the solver's setup runs on
    every call (no workspace survives), so this is the reference path, not the hot one;
    ``initvals`` warm-starts the solvers that accept it.
    """

    def __init__(self, tpl: QPTemplate, solver: str, **settings):
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"QP solver {solver!r} is not installed; installed: "
                + ", ".join(sorted(qpsolvers.available_solvers))
            )
        self._qps = qpsolvers
        self.solver, self.tpl, self.settings = solver, tpl, settings
        self._maps = DenseMaps(tpl)
        self._eq = np.flatnonzero(tpl.eq_rows)
        ineq = ~tpl.eq_rows
        self._up = np.flatnonzero(ineq & ~tpl.free_hi)
        self._lo = np.flatnonzero(ineq & ~tpl.free_lo)
        self._sparse = solver in qpsolvers.sparse_solvers

    def reset(self) -> None:
        pass

    def solve(self, P_nz, q, A_nz, lo, hi, x0=None, y0=None) -> QPResult:
        H, A = self._maps.dense(P_nz, A_nz)
        fin_up = self._up[hi[self._up] < 0.5 * INF]
        fin_lo = self._lo[lo[self._lo] > -0.5 * INF]
        G = np.vstack([A[fin_up], -A[fin_lo]])
        h = np.concatenate([hi[fin_up], -lo[fin_lo]])
        Aeq, beq = A[self._eq], lo[self._eq]
        if self._sparse:
            H, G, Aeq = sp.csc_matrix(H), sp.csc_matrix(G), sp.csc_matrix(Aeq)
        prob = self._qps.Problem(H, q, G, h, Aeq if len(beq) else None, beq if len(beq) else None)
        try:
            sol = self._qps.solve_problem(
                prob, solver=self.solver, initvals=x0, verbose=False, **self.settings
            )
        except Exception:
            return QPResult("failed", None, None, None, 0)
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            return QPResult("failed", None, None, None, 0)
        y = np.zeros(self.tpl.m)
        if sol.z is not None:  # multipliers of G y <= h, back onto the template rows
            nu = len(fin_up)
            y[fin_up] += sol.z[:nu]
            y[fin_lo] -= sol.z[nu:]
        if sol.y is not None and len(beq):
            y[self._eq] = sol.y
        x = np.asarray(sol.x, dtype=float)
        obj = float(0.5 * x @ (H @ x) + q @ x)
        return QPResult("optimal", x, y, obj, 0)
