"""``ipopt``: the exact bilinear NLP (13)-(17) through CasADi's ``nlpsol``.

The NLP is compiled once per formulation with the instance numbers as NLP parameters;
each call only evaluates the bound functions and runs IPOPT from the warm start.

A call that follows a solved one starts IPOPT's interior point from the last solution's
multipliers as well as its primal point (IPOPT's ``warm_start_init_point``, with the
barrier parameter and the bound pushes at ``WARM_MU`` and ``WARM_PUSH``): in the closed
loop, where consecutive calls are 40 ms apart, this takes about 2.5 IPOPT iterations a call
instead of about 6, to the same optimum within ``tol``. When the warm-started run does not
solve, the call is repeated from the same primal point with IPOPT's default (cold)
initialization, so a stale multiplier can cost time but never a plan. ``reset`` forgets the
multipliers with the primal warm start.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult

_SOLVED = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_INFEASIBLE = {"Infeasible_Problem_Detected", "Restoration_Failed"}

WARM_MU = 1e-6
"""Initial barrier parameter of a warm-started call (IPOPT's ``mu_init``; cold: 0.1).
This and :data:`WARM_PUSH` were chosen on the planner calls of a flat-ground MuJoCo walk
(``footstep-opt run --sim mujoco --profile flat``, no scored course): 1e-6 and 1e-9 took the
calls from 4.7 to 2.5 iterations against IPOPT's warm-start defaults, to the same points."""
WARM_PUSH = 1e-9
"""IPOPT's ``warm_start_bound_push``, ``_bound_frac``, ``_slack_bound_push``,
``_slack_bound_frac`` and ``_mult_bound_push`` of a warm-started call: how far the start is
moved inside the bounds (the previous optimum lies on some of them)."""


class IpoptBackend(Backend):
    """Exact NLP with IPOPT (MUMPS), exact Hessian from CasADi.

    Parameters
    ----------
    horizon, z_bounds, stones
        As :class:`~footstep_opt.solvers.base.Backend`.
    tol : float
        IPOPT's ``tol`` (scaled NLP error).
    max_iter : int
        IPOPT's iteration limit per run.
    warm_multipliers : bool
        Start a call that follows a solved one from the last multipliers (see the module
        docstring); False: every call starts cold, from the primal warm start only.
    **ipopt_options
        Further IPOPT options (without the ``ipopt.`` prefix), for both initializations.
    """

    name = "ipopt"

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        tol: float = 1e-9,
        max_iter: int = 200,
        warm_multipliers: bool = True,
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
        self._cold = FastFunction(self._solver)
        self._warm: FastFunction | None = None
        if warm_multipliers:
            warm = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": WARM_MU}
            for k in ("bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac",
                      "mult_bound_push"):  # fmt: skip
                warm[f"ipopt.warm_start_{k}"] = WARM_PUSH
            self._warm = FastFunction(ca.nlpsol("mpc_ipopt_warm", "ipopt", nlp, {**opts, **warm}))
        n_bil = F.g_bil.shape[0]
        lbg = ca.vertcat(F.lbg_lin, ca.SX.zeros(n_bil))
        ubg = ca.vertcat(F.ubg_lin, ca.SX.zeros(n_bil))
        self._bounds = FastFunction(ca.Function("bounds", [F.p], [F.lbx, F.ubx, lbg, ubg]))
        self._lam: tuple[np.ndarray, np.ndarray] | None = None
        """Multipliers (bounds, rows) of the last solved call; None: start cold."""
        self._in = {name: i for i, name in enumerate(self._solver.name_in())}
        self._out = {name: i for i, name in enumerate(self._solver.name_out())}
        self.warm_runs = 0
        """Calls solved by the warm-started run."""
        self.cold_retries = 0
        """Calls whose warm-started run did not solve, repeated cold."""

    def reset(self, full: bool = False) -> None:
        super().reset(full)
        self._lam = None

    def _run(self, fn: FastFunction, x0, p, lbx, ubx, lbg, ubg, lam) -> tuple[np.ndarray, dict]:
        args: list[np.ndarray] = [np.zeros(0)] * len(self._in)
        ix = self._in
        args[ix["x0"]], args[ix["p"]] = x0, p
        args[ix["lbx"]], args[ix["ubx"]], args[ix["lbg"]], args[ix["ubg"]] = lbx, ubx, lbg, ubg
        args[ix["lam_x0"]] = lam[0] if lam is not None else np.zeros(len(x0))
        args[ix["lam_g0"]] = lam[1] if lam is not None else np.zeros(len(lbg))
        out = fn(*args)
        return out, fn.stats()

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        lbx, ubx, lbg, ubg = self._bounds(p)  # buffers, valid until the next bounds call
        x0 = np.clip(x0, lbx, ubx)
        status, out, iters = "", None, 0
        if self._warm is not None and self._lam is not None:
            out, stats = self._run(self._warm, x0, p, lbx, ubx, lbg, ubg, self._lam)
            status, iters = stats.get("return_status", ""), int(stats.get("iter_count", 0))
            if status in _SOLVED:
                self.warm_runs += 1
            else:
                self.cold_retries += 1
        if status not in _SOLVED:
            out, stats = self._run(self._cold, x0, p, lbx, ubx, lbg, ubg, None)
            status = stats.get("return_status", "")
            iters += int(stats.get("iter_count", 0))
        info = {"return_status": status}
        o = self._out
        if status in _SOLVED:
            self._lam = (out[o["lam_x"]].copy(), out[o["lam_g"]].copy())
            return RawResult("optimal", out[o["x"]].copy(), iterations=iters, info=info)
        self._lam = None
        if status in _INFEASIBLE:
            return RawResult("infeasible", iterations=iters, info=info)
        return RawResult("failed", iterations=iters, info=info)
