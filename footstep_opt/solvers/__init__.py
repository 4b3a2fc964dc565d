"""Solver backends, one module each, all compiled from :mod:`footstep_opt.formulations`.

Use :func:`make_backend` with a name from :data:`BACKENDS`.
"""

from __future__ import annotations

from footstep_opt.solvers.alip_qp import ALIPQP
from footstep_opt.solvers.base import Backend, Solution
from footstep_opt.solvers.bnb import BranchAndBound, PolishedMcCormick
from footstep_opt.solvers.fixed_timing import FixedTimingOSQP
from footstep_opt.solvers.ipopt import IpoptBackend
from footstep_opt.solvers.mccormick import McCormickBackend, McCormickClarabel, McCormickOSQP
from footstep_opt.solvers.sqp import SQPOSQP, SQPBackend, SQPClarabel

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


QP_FAMILIES: dict[str, type[Backend]] = {
    "mccormick-polished": PolishedMcCormick,
    "sqp": SQPBackend,
    "mccormick": McCormickBackend,
    "fixed-timing": FixedTimingOSQP,
    "bnb": BranchAndBound,
}
"""QP-based families named ``<family>-<qp solver>`` (``sqp`` also ``-rti``; ``bnb-Q``:
every node QP on ``Q``; plain ``bnb`` is ``bnb-daqp``)."""

_NAMED_QP_FAMILIES = [*QP_FAMILIES, "mccormick-obbt", "lagrangian"]
"""Every family prefix of a ``<family>-<qp solver>`` name (``mccormick-pwK`` aside)."""


def on_qp_solver(name: str, qp_solver: str) -> str:
    """The backend ``name`` with its QP solver replaced by ``qp_solver`` (``--qp-solver``
    of ``run`` and ``sweep``): ``sqp-osqp`` -> ``sqp-daqp``, ``sqp-osqp-rti`` ->
    ``sqp-daqp-rti``, ``bnb`` -> ``bnb-daqp``. Raises ``ValueError`` for a backend that
    solves no QP (ipopt, scip, shor) or an unknown solver."""
    from footstep_opt.solvers.qp import qp_solver_names

    if qp_solver not in qp_solver_names():
        raise ValueError(
            f"unknown QP solver {qp_solver!r}; installed: {', '.join(qp_solver_names())}"
        )
    rti = name.endswith("-rti")
    base = name[:-4] if rti else name
    if base == "bnb" and not rti:
        return f"bnb-{qp_solver}"
    import re

    fams = ["sqp"] if rti else [*_NAMED_QP_FAMILIES, r"mccormick-pw\d+"]
    for fam in fams:
        m = re.fullmatch(rf"({fam})-(.+)", base)
        if m and m.group(2) in qp_solver_names():
            return f"{m.group(1)}-{qp_solver}" + ("-rti" if rti else "")
    raise ValueError(f"backend {name!r} solves no QP: --qp-solver does not apply to it")


def is_backend_name(name: str) -> bool:
    """Whether :func:`make_backend` knows ``name`` (without compiling anything)."""
    import re

    from footstep_opt.solvers.qp import qp_solver_names

    if name in BACKENDS or name in EXTRA_BACKENDS or name in ("scip", "shor", "shor-scs"):
        return True
    base = name[:-4] if name.endswith("-rti") else name
    fams = ["sqp"] if base != name else _NAMED_QP_FAMILIES
    if base != name and base in BACKENDS:
        return base.startswith("sqp-")
    qs = "|".join(re.escape(q) for q in qp_solver_names())
    pat = "|".join(re.escape(f) for f in fams)
    if re.fullmatch(rf"(?:{pat})-(?:{qs})", base):
        return True
    return base == name and re.fullmatch(rf"mccormick-pw\d+-(?:{qs})", name) is not None


def _with_engine(cls: type[Backend], qp_solver: str) -> type[Backend]:
    """``cls`` with its QP engine replaced (a subclass; the class name says which)."""
    from footstep_opt.solvers.qp import qp_solver_names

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

    Names: :data:`BACKENDS`, ``alip-qp``, and ``<family>-<qp solver>`` for the QP families
    (``sqp``, ``sqp-...-rti``, ``mccormick``, ``fixed-timing``) on any QP solver of
    :func:`~footstep_opt.solvers.qp.qp_solver_names`. ``qp_solver`` (``--qp-solver``)
    replaces the QP solver of any QP-based backend (for ``bnb``, of every node QP).
    Raises ``ValueError`` for an unknown name or solver.
    """
    from footstep_opt.solvers.qp import qp_solver_names

    if name in ("shor", "shor-scs"):  # cvxpy (test extra)
        from footstep_opt.solvers.shor import ShorSDP

        solver = "SCS" if name == "shor-scs" else "CLARABEL"
        return ShorSDP(horizon, z_bounds, stones, solver=solver, **options)
    if name == "scip":  # optional extra: imported only when asked for
        try:
            from footstep_opt.solvers.scip import SCIPBackend
        except ImportError as exc:
            raise ValueError(str(exc)) from None
        return SCIPBackend(horizon, z_bounds, stones, **options)
    import re

    m = re.fullmatch(r"mccormick-pw(\d+)-(\w+)", name)
    if m and m.group(2) in qp_solver_names():
        from footstep_opt.solvers.relaxations import PiecewiseMcCormick

        return PiecewiseMcCormick(
            horizon, z_bounds, stones, partitions=int(m.group(1)),
            qp_solver=qp_solver or m.group(2), **options,
        )  # fmt: skip
    for fam in ("mccormick-obbt", "lagrangian"):
        q = name[len(fam) + 1 :]
        if name.startswith(fam + "-") and q in qp_solver_names():
            from footstep_opt.solvers import relaxations

            cls = {"mccormick-obbt": relaxations.McCormickOBBT,
                   "lagrangian": relaxations.LagrangianBound}[fam]  # fmt: skip
            return cls(horizon, z_bounds, stones, qp_solver=qp_solver or q, **options)
    rti = name.endswith("-rti")
    base = name[:-4] if rti else name
    cls = BACKENDS.get(base) or EXTRA_BACKENDS.get(base)
    engine = qp_solver
    if cls is None:
        for fam, fcls in QP_FAMILIES.items():
            if base.startswith(fam + "-") and base[len(fam) + 1 :] in qp_solver_names():
                cls, engine = fcls, qp_solver or base[len(fam) + 1 :]
                break
    if cls is None or (rti and not issubclass(cls, SQPBackend)):
        valid = ", ".join([*BACKENDS, *EXTRA_BACKENDS, "scip", "sqp-<qp>[-rti]", "mccormick-<qp>"])
        raise ValueError(f"unknown backend {name!r}; valid names: {valid}")
    if rti:
        options["mode"] = "rti"
    if cls is BranchAndBound:
        if engine is not None:
            options["qp_solver"] = engine
    elif engine is not None and engine != getattr(cls, "engine_name", None):
        cls = _with_engine(cls, engine)
    return cls(horizon, z_bounds, stones, **options)


__all__ = ["BACKENDS", "Backend", "Solution", "backend_names", "make_backend", "on_qp_solver"]
