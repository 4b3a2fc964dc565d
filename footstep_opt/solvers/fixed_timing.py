"""``fixed-timing-osqp``: step-position-only MPC, every sigma fixed at its desired value.

With sigma pinned the dynamics (14) are linear, so the QP of
:func:`~footstep_opt.solvers.qp_templates.linearized_qp` (``pin_sigma=True``) at any point
whose sigma equals ``sigma_des`` is the problem itself: one QP, solved exactly by OSQP.
"""

from __future__ import annotations

from footstep_opt.solvers.linear_qp import LinearQPBackend


class FixedTimingOSQP(LinearQPBackend):
    @property
    def name(self) -> str:  # type: ignore[override]
        return f"fixed-timing-{self.engine_name}"
