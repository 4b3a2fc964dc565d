"""``shor``: the Shor semidefinite relaxation of the MPC (with RLT cuts), through cvxpy.

The lifted matrix ``[[X, x], [x', 1]]`` is positive semidefinite (``X`` stands for
``x x'``); the cost and every dynamics row (14) are linear in ``(x, X)``; the linear rows
act on ``x``; the tightened box of :mod:`.relaxations` (incumbent cost and interval
propagation) gives ``x`` bounds, the diagonal cuts ``X_ii <= (lo_i + hi_i) x_i - lo_i hi_i``
and the McCormick (RLT) cuts on each bilinear entry ``X_ij``. The problem is built once per
formulation with cvxpy parameters (DPP), so a solve only sets values; Clarabel's PSD cone
solves it (its objective is the bound, exact to Clarabel's tolerance, ~1e-8 relative).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from footstep_opt.solvers.relaxations import _TightenedRelaxation

BIG = 1e3
"""Stand-in for an infinite side of a linear row or box (m; never binding here)."""


class ShorSDP(_TightenedRelaxation):
    kind = "shor"

    def __init__(self, horizon: int, z_bounds="hard", stones="paper", solver="CLARABEL", **kw):
        super().__init__(horizon, z_bounds, stones, **kw)
        import cvxpy as cp

        self._cp, self._solver = cp, solver
        F = self.form
        n, x, p = F.n_x, F.x, F.p
        zero = ca.SX.zeros(n)
        fs = F.f / F.scale
        Hf, gf = ca.hessian(fs, x)
        n_bil = F.g_bil.shape[0]
        rows = [ca.hessian(F.g_bil[r], x) for r in range(n_bil)]
        self._data = ca.Function(
            "shor_data",
            [p],
            [
                ca.densify(Hf),
                ca.densify(ca.substitute(gf, x, zero)),
                ca.substitute(fs, x, zero),
                ca.substitute(ca.densify(ca.jacobian(F.g_bil, x)), x, zero),  # linear parts
                ca.substitute(F.g_bil, x, zero),
                F.lbg_lin,
                F.ubg_lin,
            ],
        )
        # Row Hessians and the linear-row matrix are structural (no parameters).
        p0 = np.zeros(F.params.size)
        H_rows = [np.array(ca.Function("h", [p], [ca.densify(h[0])])(p0)) for h in rows]
        Jl = np.array(ca.Function("j", [p], [ca.densify(ca.jacobian(F.g_lin, x))])(p0))
        self._n_lin = F.g_lin.shape[0]

        X = cp.Variable((n, n), symmetric=True)
        xv = cp.Variable(n)
        self.P = {
            "Hf": cp.Parameter((n, n), symmetric=True),
            "gf": cp.Parameter(n),
            "Jb": cp.Parameter((n_bil, n)),
            "cb": cp.Parameter(n_bil),
            "lo": cp.Parameter(n),
            "hi": cp.Parameter(n),
            "losum": cp.Parameter(n),
            "lohi": cp.Parameter(n),
        }
        P = self.P
        M = cp.bmat(
            [
                [X, cp.reshape(xv, (n, 1), order="C")],
                [cp.reshape(xv, (1, n), order="C"), np.ones((1, 1))],
            ]
        )
        cons = [M >> 0, xv >= P["lo"], xv <= P["hi"]]
        cons.append(cp.diag(X) <= cp.multiply(P["losum"], xv) - P["lohi"])
        for r in range(n_bil):
            cons.append(0.5 * cp.trace(H_rows[r] @ X) + P["Jb"][r] @ xv + P["cb"][r] == 0)
        if self._n_lin:
            P["lbg"], P["ubg"] = cp.Parameter(self._n_lin), cp.Parameter(self._n_lin)
            cons += [Jl @ xv >= P["lbg"], Jl @ xv <= P["ubg"]]
        # RLT (McCormick) cuts on the bilinear entries.
        self._pairs_arr = np.array(F.bilinear_pairs, dtype=int).reshape(-1, 2)
        npair = len(self._pairs_arr)
        if npair:
            i, j = self._pairs_arr[:, 0], self._pairs_arr[:, 1]
            P["li"], P["ui"] = cp.Parameter(npair), cp.Parameter(npair)
            P["lj"], P["uj"] = cp.Parameter(npair), cp.Parameter(npair)
            P["ll"], P["uu"] = cp.Parameter(npair), cp.Parameter(npair)
            P["lu"], P["ul"] = cp.Parameter(npair), cp.Parameter(npair)
            Xij = cp.hstack([X[a, b] for a, b in zip(i, j, strict=True)])
            xi, xj = xv[i], xv[j]
            cons += [
                Xij >= cp.multiply(P["lj"], xi) + cp.multiply(P["li"], xj) - P["ll"],
                Xij >= cp.multiply(P["uj"], xi) + cp.multiply(P["ui"], xj) - P["uu"],
                Xij <= cp.multiply(P["uj"], xi) + cp.multiply(P["li"], xj) - P["lu"],
                Xij <= cp.multiply(P["lj"], xi) + cp.multiply(P["ui"], xj) - P["ul"],
            ]
        obj = 0.5 * cp.trace(P["Hf"] @ X) + P["gf"] @ xv
        self._prob = cp.Problem(cp.Minimize(obj), cons)

    def _bound(self, inst, p, ub, inc):
        b = self.relax.bounds(p.copy())
        if b is not None:
            b = self._tighten(b[0].copy(), b[1].copy(), ub)
        if b is None:
            return ub
        lo, hi = np.clip(b[0], -BIG, BIG), np.clip(b[1], -BIG, BIG)
        Hf, gf, f0, Jb, cb, lbg, ubg = (np.array(v) for v in self._data(p))
        P = self.P
        P["Hf"].value = 0.5 * (Hf + Hf.T)
        P["gf"].value = gf.ravel()
        P["Jb"].value = Jb
        P["cb"].value = cb.ravel()
        P["lo"].value, P["hi"].value = lo, hi
        P["losum"].value, P["lohi"].value = lo + hi, lo * hi
        if self._n_lin:
            P["lbg"].value = np.clip(lbg.ravel(), -BIG, BIG)
            P["ubg"].value = np.clip(ubg.ravel(), -BIG, BIG)
        if len(self._pairs_arr):
            i, j = self._pairs_arr[:, 0], self._pairs_arr[:, 1]
            P["li"].value, P["ui"].value = lo[i], hi[i]
            P["lj"].value, P["uj"].value = lo[j], hi[j]
            P["ll"].value, P["uu"].value = lo[i] * lo[j], hi[i] * hi[j]
            P["lu"].value, P["ul"].value = lo[i] * hi[j], hi[i] * lo[j]
        try:
            self._prob.solve(solver=self._solver)
        except Exception:
            return None
        if self._prob.status not in ("optimal", "optimal_inaccurate"):
            return None
        return (float(self._prob.value) + float(f0.ravel()[0])) * self._scale


def shor_backend(horizon: int, z_bounds="hard", stones="paper", qp_solver=None, **kw) -> ShorSDP:
    """``shor`` (the SDP on Clarabel) or ``shor-scs`` (on SCS): the conic solver by name."""
    solver = "SCS" if qp_solver == "scs" else "CLARABEL"
    return ShorSDP(horizon, z_bounds, stones, solver=solver, **kw)
