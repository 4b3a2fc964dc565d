"""``bnb``: spatial branch and bound on the timing variables, a certified global optimum.

Fixing ``sigma^1..sigma^N`` makes the dynamics (14) linear, so the MPC is then a convex QP in
``(z, u[, s])``: the only non-convexity is in the N timing variables. The tree therefore
branches on sigma alone (boxes ``[lo_k, hi_k]`` inside (16)):

* **lower bound of a node**: the McCormick relaxation (:mod:`.mccormick`) with the node's
  sigma box in place of (16), after bound propagation through the linear rows and the
  dynamics (so the ``z`` ranges, hence the envelopes, shrink with the box). Its value is
  certified by weak duality from the QP multipliers where the relaxation's objective is
  separable (paper stone mode); in exact stone mode it is the relaxed optimum's value,
  exact to the QP solver's tolerance (see ``docs/backends.md``);
* **upper bound**: the fixed-sigma QP (the problem itself at fixed timing) at the node
  relaxation's sigma, a feasible point whose cost is (13); the root incumbent (and the
  final one) is polished by a converged SQP from it, which ends on a KKT point;
* best-first search, branching on the sigma whose McCormick products are most violated at
  the relaxed point, at that relaxed value (kept inside the middle half of the box), so
  that the relaxed point is cut off in both children;
* it stops when ``UB - LB <= max(atol, rtol |UB|)`` (``gap`` is that difference relative
  to ``max(|UB|, 1e-9)``): status ``"optimal"``; or at ``max_nodes`` nodes (status
  ``"node_limit"``) or after ``time_limit`` seconds (``"time_limit"``), before that
  certificate. It is anytime: at a limit the incumbent, a feasible plan, is returned with
  the bound and the gap it has.

Every QP runs on persistent engines that are set up once and only updated (one for the
node relaxations, one for the fixed-sigma QP, the SQP's own); nothing is rebuilt per node.
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.engines import make_engine
from footstep_opt.solvers.linear_qp import LinearQPBackend
from footstep_opt.solvers.mccormick import McCormickBackend
from footstep_opt.solvers.qp_templates import lagrangian_qp
from footstep_opt.solvers.sqp import SQPBackend

RTOL = 1e-4
"""Relative gap at which a solve counts as certified (the certification contract of
docs/outputs.md)."""

ATOL = 1e-6
"""Absolute gap at which a solve counts as certified (cost units of (13))."""

MAX_NODES = 20000
"""Default node limit per solve (relaxations solved)."""

POLISH_SQP_ITERS = 3
"""SQP iterations after the fixed-sigma polish of ``mccormick-polished``."""

POLISH_RESERVE_S = 0.03

SQP_POLISH_S = 0.002
IPOPT_POLISH_S = 0.02
"""Time left (s) below which the final SQP / IPOPT polish is skipped."""

MIN_SPLIT_WIDTH = 1e-9
"""Sigma boxes narrower than this are not split again (sigma is 3-9 for Digit: a box this
narrow holds no more timing information, and splitting it only repeats the node)."""

MAX_POLISH = 8
"""SQP descents from improved incumbents per solve (each about 0.5 ms)."""

POLISH_SQP_MAX_ITER = 15
"""Iterations of each SQP descent from an incumbent (a QP each). Where the SQP crawls
along a flat valley it would take its 50 and still end short of the KKT point (seen: 50
QPs, 15 ms, per descent on the loop's planner calls); IPOPT then ends the descent."""

PROP_PASSES = 3
"""Forward-backward passes of interval propagation through (14) per node (8 closed no
more gaps than 3 on the wide generator's uncertified instances)."""

MAX_IPOPT = 3
"""IPOPT descents per solve: from the root incumbent when the root does not certify, then
after SQP descents that do not converge (each 2-10 ms)."""

HARD_FEAS_TOL = 1e-6
"""Largest z-bound violation (m) of a fixed-sigma QP point accepted as an incumbent in hard
mode (the QP solver's own tolerance)."""


ROW_ROUNDING = 2.3e-16
"""Rounding error of a row's interval sums per term, relative to the row's magnitude
(machine epsilon of double precision, rounded up; dimensionless)."""

QUOTIENT_TOL = 1e-9
"""Largest rounding error (in the units of the variable: m, or sigma) of a bound obtained by
dividing a row's interval sum by a coefficient or a factor; a quotient less exact than this
gives no bound (see :func:`_propagate_row`)."""


def _narrow(L: list, H: list, i: int, v1: float, v2: float) -> bool | None:
    """Intersect ``[L[i], H[i]]`` with ``[v1, v2]``: whether it changed, None if empty."""
    if v1 > v2:
        v1, v2 = v2, v1
    changed = False
    if v1 > L[i] + 1e-12:
        L[i], changed = v1, True
    if v2 < H[i] - 1e-12:
        H[i], changed = v2, True
    return None if L[i] > H[i] + 1e-12 else changed


def _propagate_row(c0: float, lin: list, bil: list, L: list, H: list) -> bool | None:
    """One forward-backward pass of interval arithmetic through one row of (14),
    ``c0 + sum_n a_n x_n + sum_m b_m x_i x_j = 0``, narrowing ``L``, ``H`` in place.

    Each term is bounded by the others: ``a x = -(others)``, so ``x`` lies in
    ``-[omin, omax] / a``; and ``x_i x_j`` in ``p = -[omin, omax] / b``, so ``x_i`` lies in
    ``p / [L_j, H_j]`` when that range excludes 0. The sums carry a rounding error ``e``
    (a few ulps of the row's largest terms), the quotient an error ``e / |a|``. As ``a -> 0``
    the interval ``-[omin, omax] / a`` grows without bound: a term with a zero coefficient
    (``sigma^1 z^0_d`` when ``z^0_d = 0``, the ALIP's standing start; ``u^1_d`` when the
    step gain is 1) is absent from the row, which bounds nothing about its variable. The
    same holds before the limit, once ``e / |a|`` exceeds :data:`QUOTIENT_TOL`: that
    quotient would be rounding noise, so it gives no bound either (the variable keeps its
    box, which is always valid); likewise a factor whose range comes within ``e`` of 0.

    Returns whether a bound changed, or None when the row proves the box empty.
    """
    tr = []
    for i, a in lin:
        t1, t2 = a * L[i], a * H[i]
        tr.append((t1, t2) if t1 <= t2 else (t2, t1))
    for i, j, b in bil:
        cs = (L[i] * L[j], L[i] * H[j], H[i] * L[j], H[i] * H[j])
        t1, t2 = b * min(cs), b * max(cs)
        tr.append((t1, t2) if t1 <= t2 else (t2, t1))
    smin = c0 + sum(t[0] for t in tr)
    smax = c0 + sum(t[1] for t in tr)
    err = ROW_ROUNDING * (len(tr) + 1) * (abs(c0) + sum(max(-t[0], t[1]) for t in tr))
    changed = False
    for n, (i, a) in enumerate(lin):
        if abs(a) * QUOTIENT_TOL <= err:
            continue  # a (near-)zero coefficient: the row says nothing of x_i
        omin, omax = smin - tr[n][0], smax - tr[n][1]
        got = _narrow(L, H, i, -omax / a, -omin / a)
        if got is None:
            return None
        changed |= got
    for n, (i, j, b) in enumerate(bil):
        if abs(b) * QUOTIENT_TOL <= err:
            continue
        m = len(lin) + n
        omin, omax = smin - tr[m][0], smax - tr[m][1]
        p1, p2 = -omax / b, -omin / b
        if p1 > p2:
            p1, p2 = p2, p1
        e_p = err / abs(b)  # rounding error of the product's range
        for a_, b_ in ((i, j), (j, i)):
            dl, dh = L[b_], H[b_]
            # x_a = (x_i x_j) / x_b with x_b's range on one side of 0, far enough from it
            # for the quotient to be exact to QUOTIENT_TOL.
            if (dl > 0 or dh < 0) and min(abs(dl), abs(dh)) * QUOTIENT_TOL > e_p:
                qs = (p1 / dl, p1 / dh, p2 / dl, p2 / dh)
                got = _narrow(L, H, a_, min(qs), max(qs))
                if got is None:
                    return None
                changed |= got
    return changed


class _NodeRelaxation(McCormickBackend):
    """McCormick relaxation used as the node bound (its engine persists across nodes)."""

    relaxation = True


class _FixedSigma(LinearQPBackend):
    """The fixed-sigma QP at a given sigma (``xbar``'s sigma is the pinned value)."""

    pin_sigma = True
    needs_start = False

    def solve_at(self, p: np.ndarray, sigma: np.ndarray):
        """``(x, dynamics multipliers)`` of the QP at this sigma, or None if infeasible."""
        xbar = np.zeros(self.form.n_x)
        xbar[self.form.vars.sigma] = sigma
        P_nz, q, A_nz, lo, hi = self.tpl.evaluate(xbar, p)
        ws = self._prev or (None, None)
        res = self.engine.solve(P_nz, q, A_nz, lo, hi, x0=ws[0], y0=ws[1])
        if res.status != "optimal":
            return None
        self._prev = (res.x, res.y)
        return res.x, res.y[self.tpl.meta["bil_rows"]]


class BranchAndBound(Backend):
    """Spatial branch and bound on sigma with McCormick node bounds (see module doc).

    Parameters
    ----------
    qp_solver : str
        Engine of every QP (node relaxations, fixed-sigma QPs, SQP polish).
    rtol, atol : float
        Certification gap: stop when ``UB - LB <= max(atol, rtol |UB|)``.
    max_nodes : int | None
        Node limit (relaxations solved); None: no node limit.
    time_limit : float
        Wall-time limit per solve, s (anytime: the incumbent is returned with its gap and
        the status ``"time_limit"``).
    polish : bool
        Polish the root and final incumbents with a converged SQP.
    """

    needs_start = True

    @property
    def name(self) -> str:  # type: ignore[override]
        return "bnb" if self.qp_solver == "daqp" else f"bnb-{self.qp_solver}"

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        qp_solver: str = "daqp",
        rtol: float = RTOL,
        atol: float = ATOL,
        max_nodes: int | None = MAX_NODES,
        time_limit: float = 1.0,
        polish: bool = True,
        **engine_settings,
    ):
        super().__init__(horizon, z_bounds, stones)
        self.rtol, self.atol = float(rtol), float(atol)
        self.max_nodes = math.inf if max_nodes is None else int(max_nodes)
        self.time_limit, self.polish = float(time_limit), polish
        self.qp_solver = qp_solver
        mc_settings = dict(engine_settings)
        if qp_solver == "osqp":
            # Node bounds are certified from the multipliers; tighter ADMM accuracy keeps
            # them within the 1e-4 certification gap.
            mc_settings = {"eps_abs": 1e-7, "eps_rel": 1e-7, **mc_settings}
        relax = type("_R", (_NodeRelaxation,), {"engine_name": qp_solver})
        fixed = type("_F", (_FixedSigma,), {"engine_name": qp_solver})
        local = type("_S", (SQPBackend,), {"engine_name": qp_solver})
        self.relax = relax(horizon, z_bounds, stones, **mc_settings)
        self.fixed = fixed(horizon, z_bounds, stones, **engine_settings)
        self.local = local(horizon, z_bounds, stones, **engine_settings)
        from footstep_opt.solvers.ipopt import IpoptBackend

        # Compiled here (about 50 ms), not in the first solve that needs it.
        self._nlp = IpoptBackend(horizon, z_bounds, stones, warm_multipliers=False)
        self._sqp_converged = False
        self.lag_tpl = lagrangian_qp(self.form)
        self.lag_tpl.evaluate(
            *[
                np.zeros(f.nnz_in(i))
                for i, f in enumerate([self.lag_tpl.fn] * self.lag_tpl.fn.n_in())
            ]
        )
        self.lag_engine = make_engine(qp_solver, self.lag_tpl, **engine_settings)
        self._zero_alpha = np.zeros(self.form.N)
        # The sigma of each coupled block, in the order of meta["blocks"].
        sig_pos = {int(s_): k for k, s_ in enumerate(self.form.vars.sigma)}
        self._blk_sigma = [
            next(sig_pos[v] for v in g if v in sig_pos) for g in self.lag_tpl.meta["groups"]
        ]
        sl = self.form.params.slices()
        self._smin, self._smax = sl["sigma_min"], sl["sigma_max"]
        V = self.form.vars
        self._sig = V.sigma
        pairs = self.relax._pairs
        # Which sigma (0..N-1) each bilinear pair multiplies.
        pos = {int(s): k for k, s in enumerate(V.sigma)}
        self._pair_sigma = np.array([pos[int(i)] for i in pairs[:, 0]], dtype=int)

    def reset(self, full: bool = False) -> None:
        super().reset(full)
        for b in (self.relax, self.fixed, self.local):
            b.reset(full)
        if full:
            self.lag_engine.reset()

    # -- pieces -------------------------------------------------------------------------
    def _prepare(self, inst: ProblemInstance, p: np.ndarray) -> None:
        """Per-solve data of the bound tightening: the rows of (14) and the cost weights."""
        *_, Jx, Jw, c0 = self.relax._struct(p)
        jx, jw, c0 = Jx.tolist(), Jw.tolist(), c0.tolist()
        rows = []
        for r, st, k_st, xs, ws in self.relax._row_terms:
            lin = [(st, jx[k_st])] + [(i, jx[k]) for i, k in xs]
            bil = [(i, j, jw[k]) for (i, j), k in ws]
            rows.append((c0[r], lin, bil))
        self._rows = rows
        # Cost-based bounds: every term of (13) is at most the incumbent's cost, so
        # |x - x_des| <= sqrt(UB / weight) for each directly weighted variable.
        V, N = self.form.vars, self.form.N
        wz = inst.beta[:, None] * inst.alpha
        idx = [*V.z.ravel(), *V.sigma]
        tgt = [*inst.z_des.ravel(), *inst.sigma_des]
        wts = [*wz[:, :2].ravel(), *wz[:, 2]]
        if self.form.stones == "paper":
            idx += [*V.u.ravel()]
            tgt += [*inst.u_des.ravel()]
            wts += [*wz[:, 3:5].ravel()]
        keep = np.array(wts) > 0
        self._cb_idx = np.array(idx)[keep]
        self._cb_tgt = np.array(tgt)[keep]
        self._cb_w = np.array(wts)[keep]
        # Soft bounds: rho (s + c s^2) <= UB for every slack, so s <= UB / rho, and each z
        # lies within UB / rho of its bounds (17): as tight as hard bounds once UB is small.
        self._soft_rho = None
        if V.soft:
            rho = float(p[self.form.params.slices()["rho"]][0])
            zi = V.z.ravel()
            zmin, zmax = inst.z_min.ravel(), inst.z_max.ravel()
            if rho > 0:
                self._soft_rho = rho
                self._soft_s = V.s.ravel()
                fin_lo, fin_hi = np.isfinite(zmin), np.isfinite(zmax)
                self._soft_zlo = (zi[fin_lo], zmin[fin_lo])
                self._soft_zhi = (zi[fin_hi], zmax[fin_hi])
        del N

    def _tighten(self, lo: np.ndarray, hi: np.ndarray, ub: float):
        """Cost-based bounds, then forward-backward interval propagation through (14).

        Returns the tightened ``(lo, hi)`` or None if the box is empty (infeasible, or no
        point in it can beat the incumbent).
        """
        if math.isfinite(ub):
            r = np.sqrt(max(ub, 0.0) / self._cb_w)
            i = self._cb_idx
            lo[i] = np.maximum(lo[i], self._cb_tgt - r)
            hi[i] = np.minimum(hi[i], self._cb_tgt + r)
            if self._soft_rho is not None:
                smax = max(ub, 0.0) / self._soft_rho
                si = self._soft_s
                hi[si] = np.minimum(hi[si], smax)
                zi, zb = self._soft_zlo
                lo[zi] = np.maximum(lo[zi], zb - smax)
                zi, zb = self._soft_zhi
                hi[zi] = np.minimum(hi[zi], zb + smax)
            if np.any(lo > hi + 1e-12):
                return None
        L, H = lo.tolist(), hi.tolist()
        for _ in range(PROP_PASSES):
            changed = False
            for row in self._rows:
                got = _propagate_row(*row, L, H)
                if got is None:
                    return None
                changed |= got
            if not changed:
                break
        return np.array(L), np.array(H)

    def _relax(self, inst, p, lo, hi, ub=math.inf):
        """``(status, lower bound, relaxed x, w, box)`` of the node with sigma box [lo, hi]."""
        pn = p.copy()
        pn[self._smin], pn[self._smax] = lo, hi
        b = self.relax.bounds(pn)
        if b is not None:
            b = self._tighten(b[0].copy(), b[1].copy(), ub)
        if b is None:
            return "infeasible", None, None, None, None
        raw = self.relax.solve_in_box(pn, *b)
        if raw.status == "infeasible" and math.isfinite(ub):
            # The QP solver's word alone prunes nothing: the box again without the
            # cost-based bounds, whose relaxation then gives a bound (that prunes by cost).
            b = self._tighten(*(v.copy() for v in self.relax.bounds(pn)), math.inf)
            if b is None:
                return "infeasible", None, None, None, None
            raw = self.relax.solve_in_box(pn, *b)
        if raw.status == "infeasible" and self.form.vars.soft:
            # With soft z bounds the relaxation of a box that interval propagation keeps is
            # never infeasible: the QP solver lost its accuracy (seen with the DCM 1e4 m
            # past its bounds). No bound, no proof: the node counts as failed.
            return "failed", None, None, None, None
        if raw.status != "optimal":
            return raw.status, None, None, None, None
        return "optimal", raw.certify(), raw.x, raw.info["w"], b

    def _upper(self, inst, p, sigma):
        """``(cost, point, multipliers)`` of the fixed-sigma QP at ``sigma`` (None if
        infeasible); the multipliers of the dynamics feed the Lagrangian bound."""
        out = self.fixed.solve_at(p, sigma)
        if out is None:
            return None
        x, lam = out
        xt, viol = self.form.true_point(inst, sigma, x[self.form.vars.u], p)
        if not self.form.vars.soft and viol > HARD_FEAS_TOL:
            return None
        return self.form.cost(xt, p, with_penalty=self.form.vars.soft), xt, lam

    def convexifying_alpha(self, p, lam, lo, hi) -> np.ndarray | None:
        """The smallest alpha of each sigma that makes the Lagrangian's block
        ``{z^(k-1), sigma^k}`` positive semidefinite (``lagrangian_qp``), or None when a
        block's z part is not positive definite."""
        tpl = self.lag_tpl
        P0, *_ = tpl._fast(lam, self._zero_alpha, lo, hi, p)
        alpha = np.zeros(self.form.N)
        v = P0.tolist()
        for k, (ia, ib, ic, id_, ie, if_) in zip(
            self._blk_sigma, tpl.meta["blocks"]["flat"], strict=True
        ):
            # Block over (z_x, z_y, sigma): Schur complement in sigma of the z part.
            a, b, d = v[ia], v[ib] if ib >= 0 else 0.0, v[id_]
            c, e, s = v[ic] if ic >= 0 else 0.0, v[ie] if ie >= 0 else 0.0, v[if_]
            det = a * d - b * b
            if a <= 0 or det <= 0:
                return None
            need = (d * c * c - 2 * b * c * e + a * e * e) / det - s
            if need > 0:
                alpha[k] = 0.5 * need * (1 + 1e-6) + 1e-12
        return alpha

    def _lagrangian(self, p, lam, lo, hi):
        """Lower bound of the box from the convexified Lagrangian (``lagrangian_qp``) and
        the alpha of each sigma (None if the QP fails)."""
        tpl = self.lag_tpl
        alpha = self.convexifying_alpha(p, lam, lo, hi)
        if alpha is None:
            return None, None
        P_nz, q, A_nz, l_, u_ = tpl.evaluate(lam, alpha, lo, hi, p)
        res = self.lag_engine.solve(P_nz, q, A_nz, l_, u_)
        if res.status != "optimal":
            return None, alpha
        const = float(tpl.meta["const"](lam, alpha, lo, hi, p)[0][0])
        return (res.obj + const) * self._scale, alpha

    def _ipopt(self, inst, x0):
        """IPOPT from ``x0``: ``(cost, x)`` or None."""
        try:
            sol = self._nlp.solve(inst, warm_start=x0)
        except Exception:  # a local polish must never spoil the search
            return None
        if not sol.ok or (not self.form.vars.soft and sol.z_violation > HARD_FEAS_TOL):
            return None
        return sol.cost, sol.x

    def _lam_at(self, p, x):
        """Multipliers of (14) of the fixed-sigma QP at the timing of ``x``."""
        out = self.fixed.solve_at(p, x[self._sig])
        return None if out is None else out[1]

    def _sqp(self, inst, p, x0):
        """Converged SQP from ``x0``: ``(cost, x)`` if it ends feasible, else None."""
        self._sqp_converged = False
        try:
            raw = self.local._solve(inst, p, x0)
        except Exception:  # a local polish must never spoil the search
            return None
        # "stalled": the merit cannot decrease beyond the QP accuracy (a KKT point too).
        self._sqp_converged = bool(raw.info.get("converged") or raw.info.get("stalled"))
        if raw.status != "optimal" or raw.x is None or not np.all(np.isfinite(raw.x)):
            return None
        V = self.form.vars
        sigma = np.clip(raw.x[V.sigma], inst.sigma_min_k, inst.sigma_max_k)
        xt, viol = self.form.true_point(inst, sigma, raw.x[V.u], p)
        if not V.soft and viol > HARD_FEAS_TOL:
            return None
        return self.form.cost(xt, p, with_penalty=V.soft), xt

    def _mc_branch(self, lo, hi, x, w):
        """McCormick rule: the sigma whose products are most violated at the relaxed
        point (times its width), split at the relaxed value kept in the middle half."""
        pairs = self.relax._pairs
        viol = np.abs(w - x[pairs[:, 0]] * x[pairs[:, 1]])
        score = np.bincount(self._pair_sigma, weights=viol, minlength=self.form.N)
        width = hi - lo
        score = score * width
        score[width < MIN_SPLIT_WIDTH] = 0.0
        if not np.any(score > 0):
            score = width.copy()  # no measurable violation: split the widest box
        k = int(np.argmax(score))
        s = float(np.clip(x[self._sig[k]], lo[k] + 0.25 * width[k], hi[k] - 0.25 * width[k]))
        return k, s

    def _node(self, inst, p, lo, hi, parent_lb, offer, best):
        """Bound one node; returns ``(lb, lo, hi, k, split)`` or None when it is pruned
        (infeasible, or nothing in it beats the incumbent). ``best()`` is the incumbent."""
        st, mc_lb, xr, w, box = self._relax(inst, p, lo, hi, best()[0])
        self._count += 1
        if st == "infeasible":
            return None
        if st != "optimal":
            self._failed += 1  # no bound for this box: keep the parent's, split the widest
            k = int(np.argmax(hi - lo))
            return parent_lb, lo, hi, k, 0.5 * (lo[k] + hi[k])
        lo = np.maximum(lo, box[0][self._sig])
        hi = np.minimum(hi, box[1][self._sig])
        up = self._upper(inst, p, np.clip(xr[self._sig], lo, hi))
        offer(up)
        lb = max(parent_lb, mc_lb)
        lag_lb, alpha = (None, None)
        if up is not None:
            lag_lb, alpha = self._lagrangian(p, up[2], box[0], box[1])
        lam_inc = best()[2] if len(best()) > 2 else None
        if lam_inc is not None:
            # The incumbent's multipliers: the right ones near the optimum, where the
            # boxes that are hard to prune sit.
            l2, a2 = self._lagrangian(p, lam_inc, box[0], box[1])
            if l2 is not None and (lag_lb is None or l2 > lag_lb):
                lag_lb, alpha = l2, a2
        width = hi - lo
        if lag_lb is not None and lag_lb >= mc_lb:
            lb = max(lb, lag_lb)
            err = alpha * width * width
            # Branch where the alpha-BB term is largest, but only while the Lagrangian
            # bound is what this node gained over its parent: with fixed multipliers it
            # need not converge, and splitting one sigma ever finer then never moves the
            # bound (seen: 20000 nodes on one sigma at a 4.9e-3 gap). Otherwise split by the
            # McCormick rule, whose bound does converge as the boxes shrink.
            err[width < MIN_SPLIT_WIDTH] = 0.0
            if np.any(err > 0) and lag_lb - parent_lb > 0.1 * self._tol(lag_lb):
                k = int(np.argmax(err))
                return lb, lo, hi, k, 0.5 * (lo[k] + hi[k])
        k, s = self._mc_branch(lo, hi, xr, w)
        return lb, lo, hi, k, s

    # -- the search ---------------------------------------------------------------------
    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        t0 = time.perf_counter()
        deadline = t0 + self.time_limit
        # The search stops early enough to leave the final polish its time (a quarter of
        # the budget, at most POLISH_RESERVE_S).
        search_end = deadline - min(0.25 * self.time_limit, POLISH_RESERVE_S)
        lo0 = np.asarray(inst.sigma_min_k, float).copy()
        hi0 = np.asarray(inst.sigma_max_k, float).copy()
        inc = [math.inf, None, None]
        polishes = [0]
        ipopt_from: list = []  # the incumbent costs IPOPT has descended from

        def ipopt():
            """IPOPT from the incumbent (at most MAX_IPOPT per solve, once per incumbent),
            with time for it left; whether it was run."""
            if (
                not self.polish
                or len(ipopt_from) >= MAX_IPOPT
                or inc[0] in ipopt_from
                or deadline - time.perf_counter() <= IPOPT_POLISH_S
            ):
                return False
            ipopt_from.append(inc[0])
            offer(self._ipopt(inst, inc[1] if inc[1] is not None else x0), polish=False)
            return True

        def offer(cand, polish=True):
            if cand is None or cand[0] >= inc[0]:
                return
            gain = inc[0] - cand[0]
            inc[0], inc[1] = cand[0], cand[1]
            inc[2] = cand[2] if len(cand) > 2 else self._lam_at(p, inc[1])
            # A clearly better timing: descend from it to its local optimum (a few times per
            # solve), so the incumbent is a KKT point and prunes as much as it can. The SQP
            # has POLISH_SQP_MAX_ITER iterations; where it does not converge, IPOPT ends the
            # descent.
            if (
                polish
                and self.polish
                and polishes[0] < MAX_POLISH
                and gain > self._tol(inc[0])
                and time.perf_counter() < deadline
            ):
                polishes[0] += 1
                offer(self._sqp(inst, p, inc[1]), polish=False)
                if not self._sqp_converged:
                    ipopt()

        def best():
            return inc

        self._prepare(inst, p)
        self._scale = float(p[self.form.params.slices()["scale"]][0])
        self._count = self._failed = 0
        # Incumbent from the warm start's timing (the previous plan in a loop).
        if x0 is not None and np.all(np.isfinite(x0)):
            offer(self._upper(inst, p, np.clip(x0[self._sig], lo0, hi0)))
        root = self._node(inst, p, lo0, hi0, -math.inf, offer, best)
        if root is not None and (inc[1] is None or inc[0] - root[0] > self._tol(inc[0])):
            # The root does not certify: IPOPT from its incumbent (from the start point if
            # it has none) finds the better local optimum that the fixed-sigma QPs and the
            # SQP miss on flat valleys; the root is then bounded again with that
            # incumbent's multipliers (each bound is valid for the box: the larger one is).
            before = inc[0]
            if ipopt() and inc[0] < before and self._count < self.max_nodes:
                root = self._node(inst, p, lo0, hi0, root[0], offer, best)
        heap: list = []
        if root is not None:
            heap.append((root[0], 0, root))
        counter = 1
        pruned_lb = math.inf  # smallest bound of nodes pruned by the gap tolerance
        while heap:
            if inc[1] is not None and inc[0] - heap[0][0] <= self._tol(inc[0]):
                break
            if self._count >= self.max_nodes or time.perf_counter() > search_end:
                break
            _, _, (node_lb, lo, hi, k, s) = heapq.heappop(heap)
            for side in (0, 1):
                clo, chi = lo.copy(), hi.copy()
                if side == 0:
                    chi[k] = s
                else:
                    clo[k] = s
                child = self._node(inst, p, clo, chi, node_lb, offer, best)
                if child is None:
                    continue
                if inc[1] is not None and inc[0] - child[0] <= self._tol(inc[0]):
                    pruned_lb = min(pruned_lb, child[0])
                    continue
                heapq.heappush(heap, (child[0], counter, child))
                counter += 1
        nodes = self._count
        limit = "node_limit" if nodes >= self.max_nodes else "time_limit"
        if inc[1] is None:
            info = {"nodes": nodes}
            if heap:  # stopped at a limit before any feasible point
                return RawResult(limit, iterations=nodes, info=info)
            if self._failed == 0:
                return RawResult("infeasible", iterations=nodes, info=info)
            info["error"] = f"the relaxation QP failed at {self._failed} of {nodes} nodes"
            return RawResult("failed", iterations=nodes, info=info)
        # Anytime: polish only with the time for it left (about 2 ms for the SQP, 20 ms
        # for IPOPT on this machine), so a budgeted call ends near its limit.
        if self.polish and deadline - time.perf_counter() > SQP_POLISH_S:
            offer(self._sqp(inst, p, inc[1]), polish=False)
            if not self._sqp_converged and deadline - time.perf_counter() > IPOPT_POLISH_S:
                # The SQP crawls along flat valleys (linear steps on a convexified
                # Hessian); IPOPT from the incumbent ends on the KKT point instead.
                if inc[0] not in ipopt_from:
                    ipopt_from.append(inc[0])
                    offer(self._ipopt(inst, inc[1]), polish=False)
        lower = min(pruned_lb, heap[0][0] if heap else math.inf, inc[0])
        # ``limit``: the limit that ended the search, if it ended before its certificate (a
        # tree searched to the end is certified: costs are nonnegative and the incumbent
        # only falls, so every pruned node stays within the final incumbent's tolerance).
        return self._result(inc[0], inc[1], lower, nodes, t0, limit, failed=self._failed)

    def _tol(self, ub: float) -> float:
        return max(self.atol, self.rtol * abs(ub))

    def _result(self, best_f, best_x, lower, nodes, t0, limit, failed=0) -> RawResult:
        """The incumbent with its bound and gap: status ``"optimal"`` when the gap is
        certified, else ``limit`` (the limit the search stopped at)."""
        gap_abs, gap, certified = certified_gap(best_f, lower, self.rtol, self.atol)
        info = {
            "nodes": nodes,
            "gap": gap,
            "gap_abs": gap_abs,
            "certified": bool(certified),
            "failed_nodes": failed,
            "search_ms": (time.perf_counter() - t0) * 1e3,
        }
        status = "optimal" if certified else limit
        return RawResult(status, best_x, lower_bound=lower, iterations=nodes, info=info)


def certified_gap(
    cost: float, lower: float, rtol: float = RTOL, atol: float = ATOL
) -> tuple[float, float, bool]:
    """``(absolute gap, relative gap, certified)`` of a point of cost ``cost`` under the
    lower bound ``lower`` (cost units of (13)): the relative gap is
    ``(cost - lower) / max(|cost|, 1e-9)``, certified when ``cost - lower <=
    max(atol, rtol |cost|)``. The one definition of ``bnb``'s and ``scip``'s gaps."""
    gap_abs = float(cost - lower)
    return gap_abs, gap_abs / max(abs(cost), 1e-9), gap_abs <= max(atol, rtol * abs(cost))


class PolishedMcCormick(Backend):
    """``mccormick-polished-<qp>``: the McCormick relaxation's timing, polished to a
    feasible plan by the fixed-sigma QP at that timing (a convex method end to end: two QPs).

    ``lower_bound`` is the relaxation's certified bound; the plan is feasible for the NLP
    (z from the true dynamics; in hard mode, if the QP at the relaxed timing is infeasible,
    the QP at the desired timing is tried before giving up).
    """

    engine_name = "daqp"
    needs_start = False

    def __init__(self, horizon: int, z_bounds="hard", stones="paper", **engine_settings):
        super().__init__(horizon, z_bounds, stones)
        relax = type("_R", (_NodeRelaxation,), {"engine_name": self.engine_name})
        fixed = type("_F", (_FixedSigma,), {"engine_name": self.engine_name})
        self.relax = relax(horizon, z_bounds, stones, **engine_settings)
        self.fixed = fixed(horizon, z_bounds, stones, **engine_settings)
        step = type("_S", (SQPBackend,), {"engine_name": self.engine_name})
        self.step = step(horizon, z_bounds, stones, max_iter=POLISH_SQP_ITERS, **engine_settings)

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"mccormick-polished-{self.engine_name}"

    def reset(self, full: bool = False) -> None:
        super().reset(full)
        self.relax.reset(full)
        self.fixed.reset(full)

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        raw = self.relax._solve(inst, p, x0)
        if raw.status != "optimal":
            return raw
        lo, hi = inst.sigma_min_k, inst.sigma_max_k
        for sigma in (raw.x[self.form.vars.sigma], inst.sigma_des):
            out = self.fixed.solve_at(p, np.clip(sigma, lo, hi))
            if out is None:
                continue
            x = out[0]
            # A few line-searched SQP steps from the polished point (each one QP): the merit
            # decreases, and the fixed-sigma point stays the answer if they fail.
            st = self.step._solve(inst, p, x)
            if st.status == "optimal" and st.x is not None and np.all(np.isfinite(st.x)):
                V = self.form.vars
                xa, _ = self.form.true_point(inst, np.clip(st.x[V.sigma], lo, hi), st.x[V.u], p)
                xb, _ = self.form.true_point(inst, np.clip(x[V.sigma], lo, hi), x[V.u], p)
                soft = V.soft
                if self.form.cost(xa, p, soft) <= self.form.cost(xb, p, soft):
                    x = st.x
            return RawResult("optimal", x, certify=raw.certify, iterations=2 + st.iterations)
        return RawResult("infeasible", iterations=2)
