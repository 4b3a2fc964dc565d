"""Low-overhead calls of compiled CasADi functions (the planner's hot path).

``casadi.Function.__call__`` converts every argument and result through ``DM`` (tens of
microseconds per call). :class:`FastFunction` binds preallocated numpy buffers once with
``Function.buffer()`` so that a call costs about a microsecond.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class FastFunction:
    """Call ``fn`` on dense numpy inputs; returns its outputs as (nonzero) numpy vectors.

    The returned arrays are reused by the next call: copy them to keep them.
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._buf, self._eval = fn.buffer()
        self._ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self._ins):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"input {i} of {fn.name()} must be dense")
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._outs):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, a in zip(self._ins, args, strict=True):
            dst[:] = a
        self._eval()
        return self._outs

    def stats(self) -> dict:
        """The statistics of the last call (``Function.stats`` of the buffer's memory)."""
        return self._buf.stats()
