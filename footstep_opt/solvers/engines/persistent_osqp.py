"""OSQP on a fixed sparsity pattern whose values change every call (the 1 kHz whole-body QP).

Unlike the MPC engines of this package it takes the matrices themselves, not a QP template.
"""

from __future__ import annotations

import numpy as np
import osqp


class PersistentOSQP:
    """One OSQP instance whose data are replaced in place on every call.

    ``update`` and ``solve`` go to OSQP's extension object directly when it has the
    methods this needs (osqp 1.x): the Python wrapper's own ``update``/``solve`` add about
    0.2 ms per 1 kHz tick (copies of the bounds, a derivative cache, a namespace built
    from the solver info) and nothing this controller uses. The data and the order of the
    calls are the wrapper's, so the solutions are the same. Parameters are those of
    ``osqp.OSQP.setup``.
    """

    _EXT_METHODS = ("update_data_vec", "update_data_mat", "solve", "warm_start", "info", "solution")

    def __init__(self, P, q, A, l, u, **settings) -> None:  # noqa: E741 - OSQP's names
        self.solver = osqp.OSQP()
        self.solver.setup(P, q, A, l, u, **settings)
        ext = getattr(self.solver, "_solver", None)
        ok = ext is not None and all(hasattr(ext, k) for k in self._EXT_METHODS)
        self._ext = ext if ok else None
        self._inf = float(self.solver.constant("OSQP_INFTY"))
        self._l = np.empty(len(l))
        self._u = np.empty(len(u))

    @property
    def direct(self) -> bool:
        """True when calls bypass the Python wrapper."""
        return self._ext is not None

    def update(
        self, Px: np.ndarray, Ax: np.ndarray, q: np.ndarray, l: np.ndarray, u: np.ndarray
    ) -> None:  # noqa: E741
        """New values of P (upper triangle, CSC order), A (CSC order), q and the bounds."""
        if self._ext is None:
            self.solver.update(Px=Px, Ax=Ax, q=q, l=l, u=u)
            return
        # as the wrapper: vectors before matrices
        self._ext.update_data_vec(q=q, **self._clipped(l, u))
        self._ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)

    def update_bounds(self, l: np.ndarray, u: np.ndarray) -> None:  # noqa: E741
        """New bounds only."""
        if self._ext is None:
            self.solver.update(l=l, u=u)
            return
        self._ext.update_data_vec(q=None, **self._clipped(l, u))

    def _clipped(self, l: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:  # noqa: E741
        """The bounds clipped to OSQP's infinity, as the wrapper does (in scratch arrays)."""
        np.maximum(l, -self._inf, out=self._l)
        np.minimum(u, self._inf, out=self._u)
        return {"l": self._l, "u": self._u}

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        """Primal and dual starting point of the next solve."""
        self.solver.warm_start(x=x, y=y)

    def solve(self) -> tuple[np.ndarray | None, str]:
        """Solve; the primal solution (None if OSQP gave none) and OSQP's status text."""
        if self._ext is None:
            res = self.solver.solve(raise_error=False)
            return res.x, res.info.status
        self._ext.solve()
        return self._ext.solution.x, self._ext.info.status
