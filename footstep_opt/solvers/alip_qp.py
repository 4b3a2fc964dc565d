"""``alip-qp``: the one-step ALIP-QP baseline of Khadiv et al. (paper's [16]) on Clarabel.

The N = 1 case of the formulation: ``z^1 = sigma^1 z^0 - u^1`` is linear in
``(sigma^1, u^1)`` because ``z^0`` is measured, so the program is a QP and its
linearisation is exact. Its targets and timing weight are set by the planner
(:mod:`footstep_opt.planner`, ``--planner qp``), not here.

The QP solver is Clarabel (interior point): OSQP, the first choice, reported failures
("maximum iterations" on the soft-bound QPs, whose slack penalty is 1e4 times the tracking
weights) on instances Clarabel solves, with the same plans where both solve (docs/backends.md).
"""

from __future__ import annotations

from footstep_opt.solvers.linear_qp import LinearQPBackend


class ALIPQP(LinearQPBackend):
    name = "alip-qp"
    engine_name = "clarabel"
    pin_sigma = False
    max_horizon = 1

    def __init__(self, horizon: int = 1, z_bounds="hard", stones="paper", **engine_settings):
        super().__init__(horizon, z_bounds, stones, **engine_settings)
        if self.form.bilinear_pairs:
            raise ValueError("ALIP-QP needs a formulation without bilinear terms (N = 1)")
