"""Solver backends, one module each, all compiled from :mod:`footstep_opt.formulations`.

Use :func:`make_backend` with a name of :mod:`footstep_opt.solvers.names` (the standard
ones are :data:`BACKENDS`; :func:`backend_patterns` lists them all).
"""

from __future__ import annotations

from footstep_opt.solvers.base import Backend, Solution
from footstep_opt.solvers.names import (
    BACKENDS,
    REGISTRY,
    BackendName,
    backend_patterns,
    is_backend_name,
    on_qp_solver,
    parse_backend_name,
    register_backend,
)


def _with_engine(cls: type[Backend], qp_solver: str) -> type[Backend]:
    """``cls`` with its QP engine replaced (a subclass; the class name says which)."""
    from footstep_opt.solvers.engines import qp_solver_names

    if qp_solver not in qp_solver_names():
        raise ValueError(
            f"unknown QP solver {qp_solver!r}; installed: {', '.join(qp_solver_names())}"
        )
    return type(f"{cls.__name__}_{qp_solver}", (cls,), {"engine_name": qp_solver})


def make_backend(
    name: str,
    horizon: int,
    z_bounds: str = "hard",
    stones: str = "paper",
    qp_solver: str | None = None,
    **options,
) -> Backend:
    """Compile backend ``name`` for this horizon and modes.

    Names: see :func:`backend_patterns` (``sqp-<qp>[-rti]``, ``mccormick-<qp>``, ``bnb``,
    ...). ``qp_solver`` (``--qp-solver``) replaces the QP solver of any QP-based backend
    (for ``bnb``, of every node QP). Raises ``ValueError`` for an unknown name or solver.
    """
    parsed = parse_backend_name(name)
    spec = REGISTRY[parsed.method]
    if parsed.partitions is not None:
        options["partitions"] = parsed.partitions
    if parsed.rti:
        options["mode"] = "rti"
    if spec.via == "engine":
        cls = spec.load(spec.variants.get(parsed.qp_solver, spec.cls))
        engine = qp_solver or parsed.qp_solver
        if engine is not None and engine != getattr(cls, "engine_name", None):
            cls = _with_engine(cls, engine)
        return cls(horizon, z_bounds, stones, **options)
    engine = parsed.qp_solver if spec.via == "name" else qp_solver or parsed.qp_solver
    if engine is not None:
        options["qp_solver"] = engine
    return spec.load()(horizon, z_bounds, stones, **options)


__all__ = [
    "BACKENDS",
    "Backend",
    "BackendName",
    "Solution",
    "backend_patterns",
    "is_backend_name",
    "make_backend",
    "on_qp_solver",
    "parse_backend_name",
    "register_backend",
]
