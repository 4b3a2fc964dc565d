"""``fixed-timing-osqp``: step-position-only MPC, every sigma fixed at its desired value.

With sigma pinned the dynamics (14) are linear, so the QP of
:func:`~footstep_opt.solvers.qp.linearized_qp` (``pin_sigma=True``) at any point whose sigma
equals ``sigma_des`` is the problem itself: one QP, solved exactly by OSQP.
"""

from __future__ import annotations

import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.qp import linearized_qp, make_engine


class LinearQPBackend(Backend):
    """One QP of the formulation linearised at a point where it is exact."""

    engine_name = "osqp"
    pin_sigma = True
    needs_start = False  # the linearisation is exact at any point with sigma = sigma_des

    def __init__(self, horizon: int, z_bounds="hard", stones="paper", **engine_settings):
        super().__init__(horizon, z_bounds, stones)
        self.tpl = linearized_qp(self.form, pin_sigma=self.pin_sigma)
        self.engine = make_engine(self.engine_name, self.tpl, **engine_settings)
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, full: bool = False) -> None:
        super().reset(full)
        self._prev = None

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        xbar = x0.copy()
        if self.pin_sigma:
            xbar[self.form.vars.sigma] = np.clip(inst.sigma_des, inst.sigma_min_k, inst.sigma_max_k)
        P_nz, q, A_nz, lo, hi = self.tpl.evaluate(xbar, p)
        ws = self._prev or (None, None)
        res = self.engine.solve(P_nz, q, A_nz, lo, hi, x0=ws[0], y0=ws[1])
        if res.status != "optimal":
            return RawResult(res.status, iterations=res.iterations)
        self._prev = (res.x, res.y)
        return RawResult("optimal", res.x, iterations=res.iterations)


class FixedTimingOSQP(LinearQPBackend):
    @property
    def name(self) -> str:  # type: ignore[override]
        return f"fixed-timing-{self.engine_name}"
