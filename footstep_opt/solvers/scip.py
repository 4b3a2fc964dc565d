"""``scip``: the exact bilinear MPC handed to SCIP (pyscipopt, optional extra ``scip``).

An independent global solver for checking ``bnb``. The program is read off the one
symbolic formulation: CasADi gives, for the instance's parameters, the (constant) Hessian,
gradient and constant of the cost, the same three pieces of every dynamics row (14), the
linear rows and the variable bounds; they become a SCIP model with an epigraph variable for
the convex quadratic cost (SCIP wants a linear objective) and one quadratic equality per
dynamics row. A new model is built per solve (SCIP has no cheap in-place update; this is
a reference solver, not a planner). ``time_limit`` (s) bounds each solve; the result carries
SCIP's dual bound as ``lower_bound``, its relative gap and node count.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult

try:
    import pyscipopt
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("the scip backend needs pyscipopt: pip install '.[scip]'") from exc

INF_BOUND = 1e9
"""Bounds at or beyond this magnitude are passed to SCIP as infinite."""


class SCIPBackend(Backend):
    """The NLP (13)-(17) as a nonconvex QCQP in SCIP, solved to global optimality."""

    name = "scip"
    needs_start = False

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        time_limit: float = 10.0,
        gap: float = 1e-6,
        threads: int = 1,
    ):
        super().__init__(horizon, z_bounds, stones)
        self.time_limit, self.gap_limit = float(time_limit), float(gap)
        F = self.form
        x, p = F.x, F.p
        zero = ca.SX.zeros(F.n_x)
        # Unscaled cost (1e2-1e5 here): SCIP's feasibility tolerances are relative to the
        # magnitudes, and a cost scaled to ~1e-4 would be swamped by them.
        fs = F.f
        Hf, gf = ca.hessian(fs, x)
        outs = [
            ca.densify(Hf),
            ca.densify(ca.substitute(gf, x, zero)),
            ca.substitute(fs, x, zero),
            ca.densify(ca.jacobian(F.g_lin, x)) if F.g_lin.shape[0] else ca.SX(0, F.n_x),
            F.lbg_lin,
            F.ubg_lin,
            F.lbx,
            F.ubx,
            F.scale,
        ]
        n_bil = F.g_bil.shape[0]
        for r in range(n_bil):
            gr = F.g_bil[r]
            H, g = ca.hessian(gr, x)
            outs += [
                ca.densify(H),
                ca.densify(ca.substitute(g, x, zero)),
                ca.substitute(gr, x, zero),
            ]
        self._fn = ca.Function("scip_data", [p], outs)
        self._n_bil = n_bil

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        out = [np.array(v) for v in self._fn(p)]
        Hf, gf, f0, Jl, lbg, ubg, lbx, ubx, scale = out[:9]
        n = self.form.n_x
        m = pyscipopt.Model()
        m.hideOutput()
        m.setParam("limits/time", self.time_limit)
        m.setParam("limits/gap", self.gap_limit)
        m.setParam("parallel/maxnthreads", 1)

        def bnd(v):
            v = float(v)
            return None if abs(v) >= INF_BOUND else v

        xs = [m.addVar(f"x{i}", lb=bnd(lbx.ravel()[i]), ub=bnd(ubx.ravel()[i])) for i in range(n)]

        def quad(H, g, c):
            e = float(c)
            for i in range(n):
                if g[i] != 0:
                    e = e + float(g[i]) * xs[i]
                for j in range(i, n):
                    h = H[i, j] if i == j else H[i, j] + H[j, i]
                    if h != 0:
                        coef = 0.5 * float(h) if i == j else 0.5 * float(h)
                        e = e + coef * xs[i] * xs[j]
            return e

        t = m.addVar("t", lb=None, ub=None)
        m.addCons(quad(Hf, gf.ravel(), f0.ravel()[0]) <= t)
        for r in range(Jl.shape[0]):
            e = pyscipopt.quicksum(float(Jl[r, i]) * xs[i] for i in range(n) if Jl[r, i] != 0)
            lo, hi = bnd(lbg.ravel()[r]), bnd(ubg.ravel()[r])
            if lo is not None:
                m.addCons(e >= lo)
            if hi is not None:
                m.addCons(e <= hi)
        for r in range(self._n_bil):
            H, g, c = out[9 + 3 * r : 12 + 3 * r]
            m.addCons(quad(H, g.ravel(), c.ravel()[0]) == 0)
        m.setObjective(t, "minimize")
        m.optimize()
        status = m.getStatus()
        sc = 1.0
        info = {"scip_status": status, "nodes": int(m.getNNodes())}
        if status == "infeasible":
            return RawResult("infeasible", info=info)
        if m.getNSols() == 0:
            return RawResult("failed", info=info)
        sol = m.getBestSol()
        x = np.array([m.getSolVal(sol, v) for v in xs])
        lb = float(m.getDualbound()) * sc
        info["gap"] = float(m.getGap())
        return RawResult("optimal", x, lower_bound=lb, iterations=info["nodes"], info=info)
