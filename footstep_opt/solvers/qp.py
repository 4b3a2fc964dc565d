"""Reductions of the MPC formulation to a QP in standard form, and the QP engines.

Standard form (OSQP's)::

    minimize    1/2 y' P y + q' y
    subject to  l <= A y <= u

A :class:`QPTemplate` fixes the sparsity of ``P`` (upper triangle) and ``A`` once, from the
symbolic formulation, and compiles one CasADi function that returns their nonzeros and the
vectors for given numeric inputs. Two reductions produce templates:

* :func:`linearized_qp`: the dynamics linearised at a point (sequential QP, fixed timing,
  and the N = 1 ALIP-QP, where the linearisation is exact), optionally with the
  Lagrangian Hessian of the dynamics for SQP;
* :func:`mccormick_qp`: every bilinear product replaced by an auxiliary variable with
  McCormick envelopes built from given variable bounds.

Engines (:class:`OSQPEngine`, :class:`ClarabelEngine`) are set up on the first call and only
updated afterwards; both return a :class:`QPResult`.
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


# ---------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------


@dataclass
class QPResult:
    """Engine output: status in {"optimal", "infeasible", "failed"}, primal, dual, objective."""

    status: str
    x: np.ndarray | None
    y: np.ndarray | None
    obj: float | None
    iterations: int = 0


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


class ClarabelEngine:
    """Persistent Clarabel solver: equality rows to the zero cone, the rest two-sided.

    Structurally infinite sides are dropped once, so the sparsity never changes and the
    solver's data can be updated in place between calls.
    """

    def __init__(self, tpl: QPTemplate, **settings):
        import clarabel

        self._cl = clarabel
        self.tpl = tpl
        eq = tpl.eq_rows
        ineq = ~eq
        self._eq_idx = np.flatnonzero(eq)
        self._up_idx = np.flatnonzero(ineq & ~tpl.free_hi)  # A y <= u
        self._lo_idx = np.flatnonzero(ineq & ~tpl.free_lo)  # -A y <= -l
        # Conic rows: the equalities, the upper sides, then the lower sides negated.
        rows = np.concatenate([self._eq_idx, self._up_idx, self._lo_idx])
        signs = np.concatenate(
            [np.ones(len(self._eq_idx)), np.ones(len(self._up_idx)), -np.ones(len(self._lo_idx))]
        )
        # Map template A nonzeros -> conic A nonzeros: build with nonzero ids as values.
        ids = sp.csc_matrix(
            (
                np.arange(1, tpl.A_pattern.nnz + 1, dtype=float),
                tpl.A_pattern.indices,
                tpl.A_pattern.indptr,
            ),
            tpl.A_pattern.shape,
        )
        sel = sp.csr_matrix(
            (np.ones(len(rows)), (np.arange(len(rows)), rows)), shape=(len(rows), tpl.m)
        )
        conic_ids = (sel @ ids).tocsc()
        conic_ids.sort_indices()
        self._A_indices, self._A_indptr = conic_ids.indices, conic_ids.indptr
        self._A_src = conic_ids.data.astype(np.int64) - 1
        self._A_sign = signs[conic_ids.indices]
        self._shape = conic_ids.shape
        self._cones = []
        if len(self._eq_idx):
            self._cones.append(clarabel.ZeroConeT(len(self._eq_idx)))
        if len(self._up_idx) + len(self._lo_idx):
            self._cones.append(clarabel.NonnegativeConeT(len(self._up_idx) + len(self._lo_idx)))
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.presolve_enable = False
        st.input_sparse_dropzeros = False
        st.chordal_decomposition_enable = False
        for k, v in settings.items():
            setattr(st, k, v)
        self._settings = st
        self._solver = None

    def reset(self) -> None:
        self._solver = None

    def solve(self, P_nz, q, A_nz, lo, hi, x0=None, y0=None) -> QPResult:
        tpl = self.tpl
        Ad = A_nz[self._A_src] * self._A_sign
        b = np.concatenate([lo[self._eq_idx], hi[self._up_idx], -lo[self._lo_idx]])
        if self._solver is None:
            P = tpl.P_matrix(P_nz)
            A = sp.csc_matrix((Ad, self._A_indices, self._A_indptr), self._shape)
            self._solver = self._cl.DefaultSolver(P, q, A, b, self._cones, self._settings)
        else:
            self._solver.update(P=P_nz, q=q, A=Ad, b=b)
        sol = self._solver.solve()
        status = str(sol.status)
        if status in ("Solved", "AlmostSolved"):
            z = np.array(sol.z)
            y = np.zeros(tpl.m)
            ne, nu = len(self._eq_idx), len(self._up_idx)
            y[self._eq_idx] = z[:ne]
            y[self._up_idx] += z[ne : ne + nu]
            y[self._lo_idx] -= z[ne + nu :]
            return QPResult("optimal", np.array(sol.x), y, float(sol.obj_val), int(sol.iterations))
        if "Infeasible" in status and "Dual" not in status:
            return QPResult("infeasible", None, None, None, int(sol.iterations))
        return QPResult("failed", None, None, None, int(sol.iterations))


class DenseMaps:
    """Scatter maps from a template's CSC nonzeros to dense ``P`` (symmetric) and ``A``.

    Flat indices into preallocated buffers: one ``np.put`` per matrix (the fancy 2-D
    assignment costs several microseconds at these sizes). ``rows`` keeps only those rows
    of ``A`` (in that order), e.g. the rows that are not simple variable bounds.
    """

    def __init__(self, tpl: QPTemplate, rows: np.ndarray | None = None):
        n = tpl.n
        P = tpl.P_pattern
        cols = np.repeat(np.arange(P.shape[1]), np.diff(P.indptr))
        self.P_up = P.indices * n + cols
        self.P_lo = cols * n + P.indices
        A = tpl.A_pattern
        A_cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        rows = np.arange(tpl.m) if rows is None else np.asarray(rows, dtype=np.int64)
        new_row = -np.ones(tpl.m, dtype=np.int64)
        new_row[rows] = np.arange(len(rows))
        keep = new_row[A.indices] >= 0
        self.A_keep = np.flatnonzero(keep)
        self.A_flat = new_row[A.indices[keep]] * n + A_cols[keep]
        self.all_A = bool(keep.all())
        self.H = np.zeros((n, n))
        self.A = np.zeros((len(rows), n))

    def dense_H(self, P_nz: np.ndarray) -> np.ndarray:
        H = self.H
        H.put(self.P_up, P_nz)  # methods, not np.put: no dispatch wrapper per call
        H.put(self.P_lo, P_nz)
        return H

    def dense_A(self, A_nz: np.ndarray) -> np.ndarray:
        self.A.put(self.A_flat, A_nz if self.all_A else A_nz[self.A_keep])
        return self.A

    def dense(self, P_nz: np.ndarray, A_nz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.dense_H(P_nz), self.dense_A(A_nz)


class DAQPEngine:
    """Persistent DAQP workspace (dual active set, dense): set up once, then ``update``.

    DAQP keeps its working set between calls, so a sequence of similar QPs (SQP iterations,
    branch-and-bound nodes, planner periods) is warm-started by construction. Singular
    Hessians (the McCormick products carry no cost) use DAQP's proximal iterations.

    Rows that are variable bounds (``tpl.bound_var``) go to DAQP as simple bounds, which it
    handles without a row of ``A`` (a smaller LDP to form and factor); the others stay
    general rows. Multipliers are mapped back to the template's row order.
    """

    def __init__(self, tpl: QPTemplate, **settings):
        import daqp

        self._daqp = daqp
        self.tpl = tpl
        self.settings = {"primal_tol": 1e-8, "iter_limit": 2000, **settings}
        n, m = tpl.n, tpl.m
        bv = tpl.bound_var if tpl.bound_var is not None else -np.ones(m, dtype=np.int64)
        # Each variable's first bound row becomes its simple bound; a second bound row of
        # the same variable stays a general row.
        _, first = np.unique(bv, return_index=True)
        bound_rows = np.sort(first[bv[first] >= 0])
        general = np.setdiff1d(np.arange(m), bound_rows)
        ns = n if len(bound_rows) else 0
        self._maps = DenseMaps(tpl, general)
        # DAQP's constraint order: n simple bounds first (+-INF where a variable has no
        # bound row), then the general rows. ``_gather[i]`` is the template row of entry i
        # (-1: none); ``_order[r]`` is the entry of template row r (for the multipliers).
        gather = -np.ones(ns + len(general), dtype=np.int64)
        gather[bv[bound_rows]] = bound_rows
        gather[ns:] = general
        self._free = np.flatnonzero(gather < 0)
        self._gather = np.maximum(gather, 0)
        order = np.empty(m, dtype=np.int64)
        order[gather[gather >= 0]] = np.flatnonzero(gather >= 0)
        self._order = order
        self._bu = np.full(ns + len(general), INF)
        self._bl = np.full(ns + len(general), -INF)
        self._sense = np.where(tpl.eq_rows[self._gather], 5, 0).astype(np.int32)
        self._sense[self._free] = 0
        self._model = None

    def reset(self) -> None:
        self._model = None

    def _setup(self, H, q, A, lo, hi) -> None:
        model = self._daqp.Model()
        model.settings = dict(self.settings)
        flag = model.setup(H, q, A, hi, lo, self._sense.copy())
        if isinstance(flag, int) and flag < 0:
            raise RuntimeError(f"DAQP setup failed ({flag})")
        self._model = model

    def _bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        bl, bu = self._bl, self._bu
        lo.take(self._gather, out=bl)
        hi.take(self._gather, out=bu)
        if self._free.size:
            bl[self._free], bu[self._free] = -INF, INF
        np.maximum(bl, -INF, out=bl)
        np.minimum(bu, INF, out=bu)
        return bl, bu

    def solve(self, P_nz, q, A_nz, lo, hi, x0=None, y0=None) -> QPResult:
        H, A = self._maps.dense(P_nz, A_nz)
        bl, bu = self._bounds(lo, hi)
        try:
            if self._model is not None:
                # No general rows (a box QP): DAQP's update cannot index an empty A.
                A_up = A if A.shape[0] else None
                self._model.update(H=H, f=q, A=A_up, bupper=bu, blower=bl)
            else:
                self._setup(H, q, A, bl, bu)
            x, fval, flag, info = self._model.solve()
        except RuntimeError:  # a workspace whose setup failed (e.g. crossed bounds)
            self._model = None
            return QPResult("failed", None, None, None, 0)
        it = int(info.get("iterations", 0))
        if flag > 0:
            y = np.asarray(info["lam"]).take(self._order)
            return QPResult("optimal", np.array(x), y, float(fval), it)
        self._model = None  # a failed workspace is not reused (its working set is stale)
        if flag == -1:
            return QPResult("infeasible", None, None, None, it)
        return QPResult("failed", None, None, None, it)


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
        obj = (
            float(0.5 * x @ (H @ x) + q @ x)
            if not self._sparse
            else float(0.5 * x @ (H @ x) + q @ x)
        )
        return QPResult("optimal", x, y, obj, 0)


PERSISTENT_ENGINES = ("osqp", "clarabel", "daqp")
"""QP solvers with a persistent, updated workspace in this module (the hot path)."""


def qp_solver_names() -> list[str]:
    """Every QP solver name accepted by :func:`make_engine` on this machine."""
    try:
        import qpsolvers

        others = sorted(s for s in qpsolvers.available_solvers if s not in PERSISTENT_ENGINES)
    except ImportError:  # qpsolvers is optional: the persistent engines still work
        others = []
    return [*PERSISTENT_ENGINES, *others]


def make_engine(name: str, tpl: QPTemplate, **settings):
    """Engine by name: persistent ``"osqp"``, ``"clarabel"``, ``"daqp"``, or any other
    solver :mod:`qpsolvers` has installed (one-shot calls, see :class:`QpsolversEngine`)."""
    if name == "osqp":
        return OSQPEngine(tpl, **settings)
    if name == "clarabel":
        return ClarabelEngine(tpl, **settings)
    if name == "daqp":
        return DAQPEngine(tpl, **settings)
    if name in qp_solver_names():
        return QpsolversEngine(tpl, name, **settings)
    raise ValueError(f"unknown QP solver {name!r}; installed: " + ", ".join(qp_solver_names()))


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
