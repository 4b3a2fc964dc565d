"""OSQP (ADMM, sparse) with a persistent workspace."""

from __future__ import annotations

import numpy as np

from footstep_opt.solvers.engines.base import QPResult
from footstep_opt.solvers.qp_templates import QPTemplate


class OSQPEngine:
    """Persistent OSQP workspace for one template (setup once, then update values).

    An iterate that hits ``max_iter`` is still returned as a solution when its primal and
    dual residuals are below ``accept_residual``: on the badly scaled soft-bound QPs (slack
    penalties of 1e7 and more) OSQP can need several times ``max_iter`` to reach 1e-7 while
    its 4000th iterate is already within ~1e-5 of the solution, which is good enough for an
    SQP step (the line search checks it) or a relaxation (the bound is certified apart).
    """

    def __init__(self, tpl: QPTemplate, accept_residual: float = 1e-4, **settings):
        import osqp

        self._osqp = osqp
        self.tpl = tpl
        self.accept_residual = float(accept_residual)
        self.settings = dict(
            verbose=False,
            eps_abs=1e-7,
            eps_rel=1e-7,
            eps_prim_inf=1e-6,
            eps_dual_inf=1e-6,
            max_iter=4000,
            polishing=True,
            polish_refine_iter=5,
            warm_starting=True,
            adaptive_rho=True,
        )
        self.settings.update(settings)
        self._solver = None
        self._ok = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}
        self._inf = {
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
        }

    def reset(self) -> None:
        """Drop the workspace (its adapted rho and factorisation): the next call sets up
        anew, so an episode never depends on what the solver saw before."""
        self._solver = None

    def solve(self, P_nz, q, A_nz, lo, hi, x0=None, y0=None) -> QPResult:
        tpl = self.tpl
        if self._solver is None:
            P = tpl.P_matrix(P_nz)
            A = tpl.A_matrix(A_nz)
            self._solver = self._osqp.OSQP()
            self._solver.setup(P, q, A, lo, hi, **self.settings)
            self._core = self._solver._solver  # the C workspace: skips per-call Python checks
        else:
            self._core.update_data_vec(q=q, l=lo, u=hi)
            self._core.update_data_mat(P_x=P_nz, P_i=None, A_x=A_nz, A_i=None)
        if x0 is not None:
            self._core.warm_start(x0, y0)
        self._core.solve()
        info = self._core.info
        st, it = info.status_val, int(info.iter)
        if st in self._ok:
            sol = self._core.solution
            return QPResult("optimal", np.array(sol.x), np.array(sol.y), float(info.obj_val), it)
        if st in self._inf:
            return QPResult("infeasible", None, None, None, it)
        if (
            st == self._osqp.SolverStatus.OSQP_MAX_ITER_REACHED
            and info.prim_res <= self.accept_residual
            and info.dual_res <= self.accept_residual
        ):
            sol = self._core.solution
            return QPResult("optimal", np.array(sol.x), np.array(sol.y), float(info.obj_val), it)
        return QPResult("failed", None, None, None, it)
