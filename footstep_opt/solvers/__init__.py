"""Solver backends, one module each, all compiled from :mod:`footstep_opt.formulations`.

Use :func:`make_backend` with a name from :data:`BACKENDS`.
"""

from __future__ import annotations

from footstep_opt.solvers.alip_qp import ALIPQP
from footstep_opt.solvers.base import Backend, Solution
from footstep_opt.solvers.bnb import BranchAndBound
from footstep_opt.solvers.fixed_timing import FixedTimingOSQP
from footstep_opt.solvers.ipopt import IpoptBackend
from footstep_opt.solvers.mccormick import McCormickClarabel, McCormickOSQP
from footstep_opt.solvers.sqp import SQPOSQP, SQPClarabel

BACKENDS: dict[str, type[Backend]] = {
    "ipopt": IpoptBackend,
    "sqp-osqp": SQPOSQP,
    "sqp-clarabel": SQPClarabel,
    "mccormick-osqp": McCormickOSQP,
    "mccormick-clarabel": McCormickClarabel,
    "fixed-timing-osqp": FixedTimingOSQP,
    "bnb": BranchAndBound,
}
"""The MPC backends (DESIGN.md names)."""

EXTRA_BACKENDS: dict[str, type[Backend]] = {"alip-qp": ALIPQP}
"""Backends outside the six: the one-step ALIP-QP (horizon 1 only)."""


def backend_names() -> list[str]:
    return list(BACKENDS)


def make_backend(
    name: str, horizon: int, z_bounds: str = "hard", stones: str = "paper", **options
) -> Backend:
    """Compile backend ``name`` for this horizon and modes.

    ``sqp-osqp-rti`` / ``sqp-clarabel-rti`` select the real-time-iteration mode of SQP.
    Raises ``ValueError`` for an unknown name.
    """
    if name.endswith("-rti") and name[:-4] in ("sqp-osqp", "sqp-clarabel"):
        return BACKENDS[name[:-4]](horizon, z_bounds, stones, mode="rti", **options)
    cls = BACKENDS.get(name) or EXTRA_BACKENDS.get(name)
    if cls is None:
        valid = ", ".join([*BACKENDS, *EXTRA_BACKENDS])
        raise ValueError(f"unknown backend {name!r}; valid names: {valid}")
    return cls(horizon, z_bounds, stones, **options)


__all__ = ["BACKENDS", "Backend", "Solution", "backend_names", "make_backend"]
