"""What the QP engines share: the result type and the dense scatter maps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from footstep_opt.solvers.qp_templates import QPTemplate


@dataclass
class QPResult:
    """Engine output: status in {"optimal", "infeasible", "failed"}, primal, dual, objective."""

    status: str
    x: np.ndarray | None
    y: np.ndarray | None
    obj: float | None
    iterations: int = 0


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
