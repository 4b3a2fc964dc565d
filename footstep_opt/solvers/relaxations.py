"""Tighter convex relaxations of the MPC, each a backend that reports ``lower_bound``.

All reuse the pieces of :mod:`.bnb` (one formulation, persistent QP engines):

* ``mccormick-obbt-<qp>``: McCormick on a box tightened by the incumbent's cost
  (optimality-based: every term of (13) is at most the cost of a feasible plan, found by the
  fixed-sigma QP at the desired timing and a converged SQP), then forward-backward interval
  propagation through (14);
* ``mccormick-pw<K>-<qp>``: piecewise McCormick with ``K`` equal partitions of every sigma
  that multiplies a state (sigma^2..sigma^N). Its value, the minimum over the partitions
  of the McCormick bound on each sub-box (tightened as above), is that of the disjunctive
  (MIQP) piecewise relaxation, computed by enumerating the ``K^(N-1)`` sub-boxes;
* ``lagrangian-<qp>``: the alpha-BB convexified Lagrangian of (14) over the tightened box
  (:func:`~footstep_opt.solvers.qp_templates.lagrangian_qp`) at the local solution's multipliers;
* ``shor``: in :mod:`.shor` (semidefinite, cvxpy).

The returned plan is the feasible incumbent (a relaxation of this kind has no plan of its
own worth walking), so ``cost`` is a true cost and ``lower_bound <= optimum <= cost``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import RawResult
from footstep_opt.solvers.bnb import BranchAndBound


class _TightenedRelaxation(BranchAndBound):
    """Shared: incumbent, tightened box; subclasses give the bound."""

    relaxation = True
    needs_start = False
    kind = "base"

    def __init__(self, horizon: int, z_bounds="hard", stones="paper", qp_solver="daqp", **kw):
        super().__init__(horizon, z_bounds, stones, qp_solver=qp_solver, **kw)
        # The incumbent's SQP runs to its own limit (50 iterations), as it always did:
        # these bounds have no IPOPT to end a descent that bnb caps.
        self.local.max_iter = 50

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"{self.kind}-{self.qp_solver}"

    def _incumbent(self, inst, p):
        lo, hi = inst.sigma_min_k, inst.sigma_max_k
        best = self._upper(inst, p, np.clip(inst.sigma_des, lo, hi))
        start = best[1] if best is not None else self.form.initial_guess(inst, p)
        loc = self._sqp(inst, p, start)
        if loc is not None and (best is None or loc[0] < best[0]):
            lam = self._lam_at(p, loc[1])
            best = (loc[0], loc[1], lam)
        return best

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        self._prepare(inst, p)
        self._scale = float(p[self.form.params.slices()["scale"]][0])
        self._full_width = np.maximum(inst.sigma_max_k - inst.sigma_min_k, 1e-12)
        inc = self._incumbent(inst, p)
        ub = inc[0] if inc is not None else math.inf
        lb = self._bound(inst, p, ub, inc)
        if lb is None:
            return RawResult("infeasible" if inc is None else "failed")
        if inc is None:
            return RawResult("failed", info={"lower_bound": lb})
        return RawResult("optimal", inc[1], lower_bound=min(lb, inc[0]))


class McCormickOBBT(_TightenedRelaxation):
    kind = "mccormick-obbt"

    def _bound(self, inst, p, ub, inc):
        st, lb, *_ = self._relax(inst, p, inst.sigma_min_k.copy(), inst.sigma_max_k.copy(), ub)
        if st == "infeasible":
            return ub if math.isfinite(ub) else None  # nothing beats the incumbent
        return lb if st == "optimal" else None


class PiecewiseMcCormick(_TightenedRelaxation):
    kind = "mccormick-pw"

    def __init__(self, horizon: int, z_bounds="hard", stones="paper", partitions: int = 3, **kw):
        super().__init__(horizon, z_bounds, stones, **kw)
        self.K = int(partitions)

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"mccormick-pw{self.K}-{self.qp_solver}"

    def _bound(self, inst, p, ub, inc):
        lo0, hi0 = inst.sigma_min_k.astype(float), inst.sigma_max_k.astype(float)
        cut = sorted(set(self._pair_sigma.tolist()))
        edges = {k: np.linspace(lo0[k], hi0[k], self.K + 1) for k in cut}
        best = math.inf
        for combo in itertools.product(range(self.K), repeat=len(cut)):
            lo, hi = lo0.copy(), hi0.copy()
            for k, c in zip(cut, combo, strict=True):
                lo[k], hi[k] = edges[k][c], edges[k][c + 1]
            st, lb, *_ = self._relax(inst, p, lo, hi, ub)
            if st == "optimal":
                best = min(best, lb)
            elif st != "infeasible":
                return None  # a sub-box without a bound: no certificate
        if not math.isfinite(best):
            return ub if math.isfinite(ub) else None
        return best


class LagrangianBound(_TightenedRelaxation):
    kind = "lagrangian"

    def _bound(self, inst, p, ub, inc):
        if inc is None or inc[2] is None:
            return None
        pn = p.copy()
        b = self.relax.bounds(pn)
        if b is not None:
            b = self._tighten(b[0].copy(), b[1].copy(), ub)
        if b is None:
            return ub
        lb, _ = self._lagrangian(p, inc[2], b[0], b[1])
        return lb
