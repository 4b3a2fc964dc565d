"""``ipopt``: the exact bilinear NLP (13)-(17) through CasADi's ``nlpsol``.

The NLP is compiled once per formulation with the instance numbers as NLP parameters;
each call only evaluates the bound functions and runs IPOPT from the warm start.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult

_SOLVED = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_INFEASIBLE = {"Infeasible_Problem_Detected", "Restoration_Failed"}


class IpoptBackend(Backend):
    """Exact NLP with IPOPT (MUMPS), exact Hessian from CasADi."""

    name = "ipopt"

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        tol: float = 1e-9,
        max_iter: int = 200,
        **ipopt_options,
    ):
        super().__init__(horizon, z_bounds, stones)
        F = self.form
        g = ca.vertcat(F.g_lin, F.g_bil)
        nlp = {"x": F.x, "p": F.p, "f": F.f / F.scale, "g": g}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": tol,
            "ipopt.max_iter": max_iter,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "error_on_fail": False,
        }
        opts.update({f"ipopt.{k}": v for k, v in ipopt_options.items()})
        self._solver = ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts)
        n_bil = F.g_bil.shape[0]
        lbg = ca.vertcat(F.lbg_lin, ca.SX.zeros(n_bil))
        ubg = ca.vertcat(F.ubg_lin, ca.SX.zeros(n_bil))
        self._bounds = ca.Function("bounds", [F.p], [F.lbx, F.ubx, lbg, ubg])

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        lbx, ubx, lbg, ubg = self._bounds(p)
        x0 = np.clip(x0, np.asarray(lbx).ravel(), np.asarray(ubx).ravel())
        res = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        status = stats.get("return_status", "")
        iters = int(stats.get("iter_count", 0))
        info = {"return_status": status}
        if status in _SOLVED:
            return RawResult("optimal", np.asarray(res["x"]).ravel(), iterations=iters, info=info)
        if status in _INFEASIBLE:
            return RawResult("infeasible", iterations=iters, info=info)
        return RawResult("failed", iterations=iters, info=info)
