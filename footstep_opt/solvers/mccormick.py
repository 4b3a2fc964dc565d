"""``mccormick-osqp``, ``mccormick-clarabel``: the convex McCormick relaxation of the MPC.

Every product ``sigma^k z^(k-1)_d`` (k >= 2) becomes an auxiliary variable bounded by its
McCormick envelopes. The factors' bounds come from the variable boxes, tightened by
bound propagation: one pass over the linear rows (this gives the step boxes in exact stone
mode) and a forward pass of interval arithmetic through the dynamics (14) from the known
``z^0``. The relaxation's optimum is a lower bound on the NLP's (reported as
``lower_bound``); the returned point keeps its ``(sigma, u)`` and recomputes ``z`` with the
true dynamics, so its first step is exact (``z^1`` is linear in ``(sigma^1, u^1)``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.engines import make_engine
from footstep_opt.solvers.qp_templates import INF, mccormick_qp


class McCormickBackend(Backend):
    """Convex QP relaxation with McCormick envelopes."""

    engine_name = "osqp"
    relaxation = True
    needs_start = False

    def __init__(self, horizon: int, z_bounds="hard", stones="paper", **engine_settings):
        super().__init__(horizon, z_bounds, stones)
        F = self.form
        self.tpl = mccormick_qp(F)
        if self.engine_name == "osqp":
            # The bound is certified from the multipliers whatever their accuracy, so ADMM
            # need not go to 1e-7 here (the relaxed plan is only approximate anyway).
            engine_settings = {"eps_abs": 1e-5, "eps_rel": 1e-5, **engine_settings}
        self.engine = make_engine(self.engine_name, self.tpl, **engine_settings)
        self._pairs = np.array(F.bilinear_pairs, dtype=int).reshape(-1, 2)
        zero_x, zero_w = ca.SX.zeros(F.n_x), ca.SX.zeros(F.w.shape[0])
        g0 = ca.substitute(ca.substitute(F.g_bil_w, F.x, zero_x), F.w, zero_w)
        Jx, Jw = ca.jacobian(F.g_bil_w, F.x), ca.jacobian(F.g_bil_w, F.w)
        self._struct = FastFunction(
            ca.Function(
                "mc_struct",
                [F.p],
                [
                    F.lbx,
                    F.ubx,
                    ca.densify(ca.jacobian(F.g_lin, F.x)),
                    F.lbg_lin,
                    F.ubg_lin,
                    Jx,  # nonzeros only: the forward pass indexes them by position
                    Jw,
                    g0,
                ],
            )
        )
        self._f_s = FastFunction(ca.Function("mc_obj", [F.x, F.p], [F.f / F.scale]))
        Pp = self.tpl.P_pattern.tocoo()
        self._diag_P = bool(np.all(Pp.row == Pp.col))
        self._P_diag_idx = (Pp.col, np.arange(self.tpl.P_pattern.nnz))
        Ap = self.tpl.A_pattern.tocoo()  # CSC order, as the nonzeros are returned
        self._m_r = self.tpl.m - self.tpl.n  # the last n rows are the variable boxes
        keep = np.flatnonzero(Ap.row < self._m_r)
        self._dual_rc = (Ap.row[keep], Ap.col[keep], keep)
        self._diag_buf = np.zeros(self.tpl.n)
        self._n_lin = F.g_lin.shape[0]

        # Structural terms of each dynamics row (variables other than the state it defines,
        # and auxiliary products), for the interval forward pass.
        def nz_index(sx: ca.SX) -> dict[tuple[int, int], int]:
            rows, cols = sx.sparsity().get_triplet()  # in the order of the nonzeros
            return {(int(r), int(c)): k for k, (r, c) in enumerate(zip(rows, cols, strict=True))}

        jx, jw = nz_index(Jx), nz_index(Jw)
        self._row_terms = []
        for r, st in enumerate(F.state_of_row):
            xs = [(c, k) for (rr, c), k in jx.items() if rr == r and c != st]
            ws = [(F.bilinear_pairs[e], k) for (rr, e), k in jw.items() if rr == r]
            self._row_terms.append((r, int(st), jx[(r, int(st))], xs, ws))

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"mccormick-{self.engine_name}"

    def bounds(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Propagated variable bounds ``(lo, hi)``; None if they prove infeasibility."""
        lbx, ubx, Jl, gl, gu, Jx, Jw, c0 = self._struct(p)
        lo, hi = np.maximum(lbx, -INF), np.minimum(ubx, INF)
        if self._n_lin:
            A = Jl.reshape(-1, self._n_lin).T  # CasADi is column-major
            gl, gu = np.maximum(gl, -INF), np.minimum(gu, INF)
            for _ in range(self.form.N + 1):  # chains of N cumulative rows need N passes
                new_lo, new_hi = _tighten_linear(A, gl, gu, lo, hi)
                if np.array_equal(new_lo, lo) and np.array_equal(new_hi, hi):
                    break
                lo, hi = new_lo, new_hi
        lo_l, hi_l = lo.tolist(), hi.tolist()
        jx, jw, c0 = Jx.tolist(), Jw.tolist(), c0.tolist()
        for r, st, k_st, xs, ws in self._row_terms:
            smin = smax = c0[r]
            for i, k in xs:
                a = jx[k]
                t1, t2 = a * lo_l[i], a * hi_l[i]
                if t1 < t2:
                    smin += t1
                    smax += t2
                else:
                    smin += t2
                    smax += t1
            for (i, j), k in ws:
                li, hi_i, lj, hj = lo_l[i], hi_l[i], lo_l[j], hi_l[j]
                c1, c2, c3, c4 = li * lj, li * hj, hi_i * lj, hi_i * hj
                b = jw[k]
                t1, t2 = b * min(c1, c2, c3, c4), b * max(c1, c2, c3, c4)
                smin += min(t1, t2)
                smax += max(t1, t2)
            a_s = jx[k_st]  # a_s * x_s + rest = 0  ->  x_s = -rest / a_s
            c1, c2 = -smin / a_s, -smax / a_s
            if c1 > c2:
                c1, c2 = c2, c1
            if c1 > lo_l[st]:
                lo_l[st] = c1
            if c2 < hi_l[st]:
                hi_l[st] = c2
            if lo_l[st] > hi_l[st] + 1e-12:
                return None
        return np.array(lo_l), np.array(hi_l)

    def _dual_bound(self, y, P_nz, q, A_nz, l_, u_, lo, hi) -> float | None:
        """A certified lower bound on the relaxation (so on the NLP) from any multipliers.

        Weak duality: for multipliers ``y`` of the non-box rows (signs projected onto the
        finite sides), ``min over the box of 1/2 x'Px + (q + A'y)'x - support(y)`` bounds
        the QP from below, whatever the accuracy of ``y``. With a diagonal ``P`` (paper
        stone mode) the minimum over the box is separable and exact. Returns None otherwise
        (without the constant term of the objective).
        """
        if not self._diag_P or y is None:
            return None
        m_r = self._m_r
        y_r = y[:m_r]
        lr, ur = l_[:m_r], u_[:m_r]
        # Project onto the finite sides: y_i > 0 needs a finite upper bound, y_i < 0 a lower.
        y_r = np.where(
            y_r > 0, np.where(ur < 0.5 * INF, y_r, 0.0), np.where(lr > -0.5 * INF, y_r, 0.0)
        )
        support = float(
            np.dot(np.maximum(y_r, 0.0), np.minimum(ur, INF))
            + np.dot(np.minimum(y_r, 0.0), np.maximum(lr, -INF))
        )
        rows, cols, nz = self._dual_rc
        c = q + np.bincount(cols, weights=A_nz[nz] * y_r[rows], minlength=self.tpl.n)
        w_lo, w_hi = self._w_bounds(lo, hi)
        blo, bhi = np.concatenate((lo, w_lo)), np.concatenate((hi, w_hi))
        d = self._diag_buf
        d[self._P_diag_idx[0]] = P_nz[self._P_diag_idx[1]]
        pos = d > 0
        xs = np.where(c >= 0, blo, bhi)  # linear directions: the box corner
        # An infinite corner in a direction of nonzero slope makes the bound -inf.
        if np.any(~pos & (c != 0) & (np.abs(xs) >= 0.5 * INF)):
            return None
        xs = np.where(~pos & (c == 0), 0.0, xs)
        xs[pos] = np.clip(-c[pos] / d[pos], blo[pos], bhi[pos])
        return float(0.5 * np.dot(d * xs, xs) + np.dot(c, xs) - support)

    def _w_bounds(self, lo, hi):
        i, j = self._pairs[:, 0], self._pairs[:, 1]
        cs = np.stack([lo[i] * lo[j], lo[i] * hi[j], hi[i] * lo[j], hi[i] * hi[j]])
        return cs.min(axis=0), cs.max(axis=0)

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        b = self.bounds(p)
        if b is None:
            return RawResult("infeasible", info={"reason": "bound propagation"})
        return self.solve_in_box(p, *b)

    def solve_in_box(self, p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> RawResult:
        """The relaxation over the variable box ``[lo, hi]`` (already propagated bounds,
        which must contain every point of interest): envelopes and variable rows from it."""
        i, j = self._pairs[:, 0], self._pairs[:, 1]
        P_nz, q, A_nz, l_, u_ = self.tpl.evaluate(p, lo[i], hi[i], lo[j], hi[j])
        n_x = self.form.n_x
        # The propagated box is implied by the constraints: impose it on the variable rows
        # too (the envelopes alone do not bound z where the z bounds are soft).
        box = slice(self._m_r, self._m_r + n_x)
        l_[box] = np.maximum(l_[box], lo)
        u_[box] = np.minimum(u_[box], hi)
        res = self.engine.solve(P_nz, q, A_nz, l_, u_)
        if res.status != "optimal":
            return RawResult(res.status, iterations=res.iterations)
        x = res.x[:n_x]
        scale = float(p[self.form.params.slices()["scale"]][0])

        def certify() -> float:
            lower = self._dual_bound(res.y, P_nz, q, A_nz, l_, u_, lo, hi)
            if lower is None:
                # Non-separable objective (exact stone mode): the relaxed optimum's value,
                # exact up to the QP solver's tolerance (~1e-5 relative for OSQP).
                return float(self._f_s(x, p)[0][0]) * scale
            return (lower + float(self._f_s(np.zeros(n_x), p)[0][0])) * scale

        return RawResult(
            "optimal",
            x,
            certify=certify,
            iterations=res.iterations,
            info={"w": res.x[n_x:], "x_relaxed": x},
        )


class McCormickOSQP(McCormickBackend):
    engine_name = "osqp"


class McCormickClarabel(McCormickBackend):
    engine_name = "clarabel"


def _tighten_linear(A, gl, gu, lo, hi):
    """One Jacobi pass of bound tightening over rows ``gl <= A x <= gu``.

    Infinite bounds (|v| >= INF) are tracked by counting, never by arithmetic on them, so
    the result is a valid enclosure.
    """
    big = 0.5 * INF
    tl, th = A * lo, A * hi
    tmin, tmax = np.minimum(tl, th), np.maximum(tl, th)
    tmin = np.where(A == 0, 0.0, tmin)
    tmax = np.where(A == 0, 0.0, tmax)
    inf_min, inf_max = tmin <= -big, tmax >= big
    fmin, fmax = np.where(inf_min, 0.0, tmin), np.where(inf_max, 0.0, tmax)
    # Sum over the other variables of each row, finite only if none of them is infinite.
    omin = fmin.sum(1, keepdims=True) - fmin
    omax = fmax.sum(1, keepdims=True) - fmax
    omin_inf = (inf_min.sum(1, keepdims=True) - inf_min) > 0
    omax_inf = (inf_max.sum(1, keepdims=True) - inf_max) > 0
    glc, guc = gl[:, None], gu[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        up = (guc - omin) / A  # from A_i x_i <= gu - others_min
        dn = (glc - omax) / A  # from A_i x_i >= gl - others_max
    pos, neg = A > 0, A < 0
    up_ok = ~omin_inf & (guc < big)
    dn_ok = ~omax_inf & (glc > -big)
    new_hi = np.where(pos & up_ok, up, np.where(neg & dn_ok, dn, np.inf)).min(0)
    new_lo = np.where(pos & dn_ok, dn, np.where(neg & up_ok, up, -np.inf)).max(0)
    return np.maximum(lo, new_lo), np.minimum(hi, new_hi)
