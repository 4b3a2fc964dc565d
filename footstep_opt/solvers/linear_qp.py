"""One QP of the formulation linearised where the linearisation is exact.

That is at any point when every sigma is pinned (``fixed-timing-<qp>``: the dynamics (14)
are then linear), and everywhere for N = 1 (``alip-qp``). The QP is the template of
:func:`~footstep_opt.solvers.qp_templates.linearized_qp`.
"""

from __future__ import annotations

import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.engines import make_engine
from footstep_opt.solvers.qp_templates import linearized_qp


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
