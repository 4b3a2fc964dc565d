"""Reductions of the MPC formulation to a QP in standard form (QP templates).

Standard form (OSQP's)::

    minimize    1/2 y' P y + q' y
    subject to  l <= A y <= u

A :class:`QPTemplate` fixes the sparsity of ``P`` (upper triangle) and ``A`` once, from the
symbolic formulation, and compiles one CasADi function that returns their nonzeros and the
vectors for given numeric inputs. Three reductions produce templates:

* :func:`linearized_qp`: the dynamics linearised at a point (sequential QP, fixed timing,
  and the N = 1 ALIP-QP, where the linearisation is exact), optionally with the
  Lagrangian Hessian of the dynamics for SQP;
* :func:`mccormick_qp`: every bilinear product replaced by an auxiliary variable with
  McCormick envelopes built from given variable bounds;
* :func:`lagrangian_qp`: the alpha-BB convexified Lagrangian of the dynamics on a box.

The QP engines that solve them are in :mod:`footstep_opt.solvers.engines`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.formulations.mpc import MPCFormulation

INF = 1e30
"""Infinite bound as OSQP understands it (OSQP_INFTY)."""


@dataclass
class QPTemplate:
    """A QP family with fixed sparsity.

    Attributes
    ----------
    n, m : int
        Number of variables and constraint rows.
    P_pattern, A_pattern : scipy.sparse.csc_matrix
        Structure (values are placeholders); ``fn`` returns nonzeros in this CSC order.
    fn : casadi.Function
        ``fn(*inputs) -> (P_nz, q, A_nz, l, u)``.
    eq_rows : bool array (m,)
        Rows that are equalities for every input (``l == u`` structurally).
    free_lo, free_hi : bool arrays (m,)
        Rows whose lower / upper bound is structurally infinite.
    bound_var : int array (m,)
        For a row that is structurally ``1 * y_j`` (a variable bound), ``j``; else -1.
        Dense active-set engines pass these rows as simple bounds.
    """

    n: int
    m: int
    P_pattern: sp.csc_matrix
    A_pattern: sp.csc_matrix
    fn: ca.Function
    eq_rows: np.ndarray
    free_lo: np.ndarray
    free_hi: np.ndarray
    bound_var: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    _fast: FastFunction | None = field(default=None, repr=False)

    def P_matrix(self, P_nz: np.ndarray) -> sp.csc_matrix:
        M = self.P_pattern
        return sp.csc_matrix((P_nz, M.indices, M.indptr), M.shape)

    def A_matrix(self, A_nz: np.ndarray) -> sp.csc_matrix:
        M = self.A_pattern
        return sp.csc_matrix((A_nz, M.indices, M.indptr), M.shape)

    def evaluate(self, *inputs) -> tuple[np.ndarray, ...]:
        """Numeric ``(P_nz, q, A_nz, l, u)`` (fresh arrays) for these inputs."""
        if self._fast is None:
            self._fast = FastFunction(self.fn)
        P_nz, q, A_nz, lo, hi = self._fast(*inputs)
        return P_nz.copy(), q.copy(), A_nz.copy(), np.maximum(lo, -INF), np.minimum(hi, INF)


def _pattern(sx: ca.SX) -> tuple[sp.csc_matrix, ca.SX]:
    """CSC pattern of a sparse SX matrix and the SX vector of its nonzeros (same order)."""
    spt = sx.sparsity()
    nr, nc = spt.size1(), spt.size2()
    colind = np.array(spt.colind(), dtype=np.int64)
    row = np.array(spt.row(), dtype=np.int64)
    M = sp.csc_matrix((np.ones(len(row)), row, colind), shape=(nr, nc))
    return M, sx.nz[:] if len(row) else ca.SX(0, 1)


def _is_inf(e: ca.SX, sign: float) -> np.ndarray:
    out = np.zeros(e.shape[0], dtype=bool)
    for i in range(e.shape[0]):
        v = e[i]
        if v.is_constant():
            out[i] = float(ca.DM(v)) == sign * np.inf
    return out


def _unit_rows(A: ca.SX, c: ca.SX) -> np.ndarray:
    """Per row of the affine map ``A y + c``: ``j`` where the row is exactly ``y_j``, else -1."""
    spt = A.sparsity()
    row, colind = np.array(spt.row(), dtype=np.int64), np.array(spt.colind(), dtype=np.int64)
    cols = np.repeat(np.arange(A.shape[1]), np.diff(colind))
    count = np.bincount(row, minlength=A.shape[0])
    out = -np.ones(A.shape[0], dtype=np.int64)
    for k, (r, j) in enumerate(zip(row.tolist(), cols.tolist(), strict=True)):
        if count[r] == 1 and A.nz[k].is_one() and c[r].is_zero():
            out[r] = j
    return out


def _build(
    name: str,
    inputs: list[ca.SX],
    y: ca.SX,
    obj: ca.SX,
    rows: ca.SX,
    lo: ca.SX,
    hi: ca.SX,
    eq: np.ndarray,
    extra_P: ca.SX | None = None,
    dense_groups: list[list[int]] | None = None,
) -> QPTemplate:
    """Compile a template from a quadratic objective and affine rows in ``y``.

    ``dense_groups``: variable groups whose P block must be structurally full (so that a
    convexified block can be written back whole).
    """
    H, g = ca.hessian(obj, y)
    if extra_P is not None:
        H = H + extra_P
    P = ca.triu(H)
    if dense_groups:
        n = y.shape[0]
        rr = [min(a, b) for grp in dense_groups for a in grp for b in grp]
        cc = [max(a, b) for grp in dense_groups for a in grp for b in grp]
        full = ca.Sparsity.triplet(n, n, rr, cc)
        P = ca.project(P, P.sparsity() + full)
    # The objective is quadratic: its linear term is the gradient at y = 0. (With
    # ``extra_P`` the caller corrects q for the linearisation point, see SQP.)
    q = ca.substitute(g, y, ca.SX.zeros(y.shape[0]))
    A = ca.jacobian(rows, y)
    # Rows are affine in y: their constant part (e.g. the first step's offset z_offset in
    # the dynamics) moves to the bounds, lo - c <= A y <= hi - c.
    c = ca.substitute(rows, y, ca.SX.zeros(y.shape[0]))
    Pp, P_nz = _pattern(P)
    Ap, A_nz = _pattern(A)
    fn = ca.Function(name, inputs, [P_nz, q, A_nz, lo - c, hi - c])
    return QPTemplate(
        n=y.shape[0],
        m=rows.shape[0],
        P_pattern=Pp,
        A_pattern=Ap,
        fn=fn,
        eq_rows=np.asarray(eq, dtype=bool),
        free_lo=_is_inf(lo, -1.0),
        free_hi=_is_inf(hi, 1.0),
        bound_var=_unit_rows(A, c),
    )


def linearized_qp(
    form: MPCFormulation, lagrangian_hessian: bool = False, pin_sigma: bool = False
) -> QPTemplate:
    """QP of the dynamics linearised at a point ``xbar``.

    The QP variable is ``x`` itself (not the step): the linearisation
    ``g(xbar) + J(xbar)(x - xbar) = 0`` is exact where ``g`` is linear (N = 1, or sigma
    pinned at the linearisation point). Inputs: ``(xbar, p)`` or, with the Lagrangian
    Hessian of the dynamics, ``(xbar, ybar, p)``; the returned ``P`` then includes
    ``sum ybar_e hess(g_e)`` (which a caller convexifies, see ``meta['blocks']``). With
    ``pin_sigma`` the sigma bound rows are equality rows ``sigma = xbar_sigma``.
    """
    x, p = form.x, form.p
    xbar = ca.SX.sym("xbar", form.n_x)
    n_bil = form.g_bil.shape[0]
    J = ca.jacobian(form.g_bil, x)
    g_at = ca.substitute(form.g_bil, x, xbar)
    J_at = ca.substitute(J, x, xbar)
    lin_rows = J_at @ x
    lin_rhs = J_at @ xbar - g_at
    obj = form.f / form.scale
    n_lin = form.g_lin.shape[0]
    lbx, ubx = form.lbx, form.ubx
    if pin_sigma:
        sig = form.vars.sigma
        lbx, ubx = ca.SX(lbx), ca.SX(ubx)
        for i in sig:
            lbx[int(i)] = xbar[int(i)]
            ubx[int(i)] = xbar[int(i)]
    rows = ca.vertcat(form.g_lin, lin_rows, x)
    lo = ca.vertcat(form.lbg_lin, lin_rhs, lbx)
    hi = ca.vertcat(form.ubg_lin, lin_rhs, ubx)
    eq = np.zeros(rows.shape[0], dtype=bool)
    eq[n_lin : n_lin + n_bil] = True
    if pin_sigma:
        eq[n_lin + n_bil + form.vars.sigma] = True
    inputs = [xbar, p]
    extra = None
    if lagrangian_hessian:
        ybar = ca.SX.sym("ybar", n_bil)
        # QP multipliers are already in units of the scaled objective.
        extra = ca.hessian(ca.dot(ybar, form.g_bil), x)[0]
        inputs = [xbar, ybar, p]
    groups = _bilinear_groups(form) if lagrangian_hessian else None
    tpl = _build("lin_qp", inputs, x, obj, rows, lo, hi, eq, extra_P=extra, dense_groups=groups)
    tpl.meta.update(bil_rows=np.arange(n_lin, n_lin + n_bil), n_lin=n_lin)
    if lagrangian_hessian:
        tpl.meta["blocks"] = _hessian_blocks(form, tpl.P_pattern)
    return tpl


def _bilinear_groups(form: MPCFormulation) -> list[list[int]]:
    """Groups of variables coupled by bilinear terms (connected components of the pairs).

    Here each group is ``{sigma^k, z^(k-1)_x, z^(k-1)_y}``; the Lagrangian Hessian of the
    dynamics is block diagonal over these groups, so each block can be convexified alone.
    """
    parent = list(range(form.n_x))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i, j in form.bilinear_pairs:
        parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i, j in form.bilinear_pairs:
        for v in (i, j):
            g = groups.setdefault(find(v), [])
            if v not in g:
                g.append(v)
    return [sorted(g) for g in groups.values()]


def _hessian_blocks(form: MPCFormulation, P_pattern: sp.csc_matrix) -> dict:
    """Where each coupled group's P entries live (nonzero ids, full blocks)."""
    comps = _bilinear_groups(form)
    if not comps:
        return {"size": 0, "idx": np.zeros((0, 0, 0), dtype=int), "flat": []}
    size = max(len(c) for c in comps)
    if any(len(c) != size for c in comps):
        raise ValueError("bilinear groups of unequal size are not supported")
    P = P_pattern.tocsc()
    lookup = {}
    for col in range(P.shape[1]):
        for k in range(P.indptr[col], P.indptr[col + 1]):
            lookup[(int(P.indices[k]), col)] = k
    idx = -np.ones((len(comps), size, size), dtype=int)
    for b, c in enumerate(comps):
        for a_, va in enumerate(c):
            for b_, vb in enumerate(c):
                r, cc = min(va, vb), max(va, vb)
                idx[b, a_, b_] = lookup.get((r, cc), -1)
    # Per block, nonzero ids of (00, 01, 02, 11, 12, 22) for the fast PD test.
    flat = (
        [
            tuple(int(blk[r, c]) for r, c in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
            for blk in idx
        ]
        if size == 3
        else []
    )
    return {"size": size, "idx": idx, "flat": flat}


def convexify_blocks(P_nz: np.ndarray, blocks: dict, floor: float) -> np.ndarray:
    """Clip the eigenvalues of each coupled Hessian block to at least ``floor``."""
    idx = blocks["idx"]
    if idx.size == 0:
        return P_nz
    if idx.shape[1] == 3 and _blocks_pd(P_nz, blocks["flat"], floor):
        return P_nz  # cheap test first: the common case needs no eigendecomposition
    valid = idx >= 0
    B = np.where(valid, P_nz[np.where(valid, idx, 0)], 0.0)
    w, V = np.linalg.eigh(B)
    if np.all(w >= floor):
        return P_nz
    B = (V * np.maximum(w, floor)[:, None, :]) @ np.swapaxes(V, 1, 2)
    out = P_nz.copy()
    out[idx[valid]] = B[valid]
    return out


def _blocks_pd(P_nz: np.ndarray, flat: list[tuple[int, ...]], floor: float) -> bool:
    """Sylvester's test that every 3x3 block minus ``floor * I`` is positive definite.

    Plain floats: for the few blocks of a footstep MPC this beats any numpy call.
    """
    v = P_nz.tolist()
    for ia, ib, ic, id_, ie, if_ in flat:
        a = v[ia] - floor
        b = v[ib] if ib >= 0 else 0.0
        c = v[ic] if ic >= 0 else 0.0
        d = v[id_] - floor
        e = v[ie] if ie >= 0 else 0.0
        f = v[if_] - floor
        if a <= 0 or a * d - b * b <= 0:
            return False
        if a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - d * c) <= 0:
            return False
    return True


def mccormick_qp(form: MPCFormulation) -> QPTemplate:
    """McCormick relaxation: products ``x_i x_j`` -> ``w`` with the four envelope rows.

    Inputs ``(p, lo_i, hi_i, lo_j, hi_j)``: the bounds of the two factors of each pair.
    Variables ``(x, w)``. The rows are: linear constraints, the affine dynamics in
    ``(x, w)``, four envelopes per pair, bounds on ``x``, and on ``w`` (interval product).
    """
    x, p, w = form.x, form.p, form.w
    npair = len(form.bilinear_pairs)
    a, b = ca.SX.sym("lo_i", npair), ca.SX.sym("hi_i", npair)
    c, d = ca.SX.sym("lo_j", npair), ca.SX.sym("hi_j", npair)
    y = ca.vertcat(x, w)
    env, env_lo, env_hi = [], [], []
    wlo, whi = [], []
    for e, (i, j) in enumerate(form.bilinear_pairs):
        xi, xj, we = x[i], x[j], w[e]
        env += [
            we - c[e] * xi - a[e] * xj,
            we - d[e] * xi - b[e] * xj,
            we - d[e] * xi - a[e] * xj,
            we - c[e] * xi - b[e] * xj,
        ]
        env_lo += [-a[e] * c[e], -b[e] * d[e], -INF, -INF]
        env_hi += [INF, INF, -a[e] * d[e], -b[e] * c[e]]
        corners = [a[e] * c[e], a[e] * d[e], b[e] * c[e], b[e] * d[e]]
        wmin = ca.fmin(ca.fmin(corners[0], corners[1]), ca.fmin(corners[2], corners[3]))
        wmax = ca.fmax(ca.fmax(corners[0], corners[1]), ca.fmax(corners[2], corners[3]))
        wlo.append(ca.fmin(ca.fmax(wmin, -INF), INF))
        whi.append(ca.fmax(ca.fmin(wmax, INF), -INF))
    n_bil = form.g_bil_w.shape[0]
    n_lin = form.g_lin.shape[0]
    rows = ca.vertcat(form.g_lin, form.g_bil_w, *env, x, w)
    lo = ca.vertcat(form.lbg_lin, ca.SX.zeros(n_bil), *env_lo, form.lbx, *wlo)
    hi = ca.vertcat(form.ubg_lin, ca.SX.zeros(n_bil), *env_hi, form.ubx, *whi)
    eq = np.zeros(rows.shape[0], dtype=bool)
    eq[n_lin : n_lin + n_bil] = True
    obj = form.f / form.scale
    tpl = _build("mccormick_qp", [p, a, b, c, d], y, obj, rows, lo, hi, eq)
    # Envelope rows have one infinite side by construction (INF, not inf, in the SX).
    env_rows = np.arange(n_lin + n_bil, n_lin + n_bil + 4 * npair).reshape(npair, 4)
    tpl.free_lo[env_rows[:, 2:].ravel()] = True
    tpl.free_hi[env_rows[:, :2].ravel()] = True
    tpl.meta.update(n_x=form.n_x, n_w=npair)
    return tpl


def lagrangian_qp(form: MPCFormulation) -> QPTemplate:
    """Box-constrained Lagrangian of the dynamics, made convex by an alpha-BB term in sigma.

    For multipliers ``lam`` of the dynamics (14), any ``x`` that satisfies them has
    ``f(x) = f(x) + lam' g_bil(x)``, and on a box ``lo <= x <= hi``
    ``alpha_k (sigma_k - lo_k)(sigma_k - hi_k) <= 0``; so the minimum of

        f(x)/scale + lam' g_bil(x) + sum_k alpha_k (sigma_k - lo_k)(sigma_k - hi_k)

    over the box and the linear rows is a lower bound on the (scaled) MPC restricted to the
    box, a convex QP once ``alpha`` makes each coupled block ``{sigma^k, z^(k-1)}`` positive
    semidefinite. Its error vanishes quadratically with the sigma widths (alpha-BB).
    Inputs ``(lam, alpha, lo, hi, p)``; ``meta['const']`` is a function of the same inputs
    returning the objective's constant term; ``meta['blocks']`` locates the coupled blocks.
    """
    x, p = form.x, form.p
    n_bil = form.g_bil.shape[0]
    N, V = form.N, form.vars
    lam = ca.SX.sym("lam", n_bil)
    alpha = ca.SX.sym("alpha", N)
    lo, hi = ca.SX.sym("lo", form.n_x), ca.SX.sym("hi", form.n_x)
    obj = form.f / form.scale + ca.dot(lam, form.g_bil)
    for k in range(N):
        i = int(V.sigma[k])
        obj += alpha[k] * (x[i] - lo[i]) * (x[i] - hi[i])
    rows = ca.vertcat(form.g_lin, x)
    lo_r = ca.vertcat(form.lbg_lin, ca.fmax(lo, form.lbx))
    hi_r = ca.vertcat(form.ubg_lin, ca.fmin(hi, form.ubx))
    eq = np.zeros(rows.shape[0], dtype=bool)
    inputs = [lam, alpha, lo, hi, p]
    groups = _bilinear_groups(form)
    tpl = _build("lagr_qp", inputs, x, obj, rows, lo_r, hi_r, eq, dense_groups=groups)
    const = ca.substitute(obj, x, ca.SX.zeros(form.n_x))
    tpl.meta["const"] = FastFunction(ca.Function("lagr_const", inputs, [const]))
    tpl.meta["blocks"] = _hessian_blocks(form, tpl.P_pattern)
    tpl.meta["groups"] = groups
    return tpl
