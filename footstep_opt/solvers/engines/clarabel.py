"""Clarabel (interior point, sparse) with a persistent solver."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from footstep_opt.solvers.engines.base import QPResult
from footstep_opt.solvers.qp_templates import QPTemplate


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
