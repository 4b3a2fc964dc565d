"""DAQP (dual active set, dense) with a persistent workspace."""

from __future__ import annotations

import numpy as np

from footstep_opt.solvers.engines.base import DenseMaps, QPResult
from footstep_opt.solvers.qp_templates import INF, QPTemplate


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
