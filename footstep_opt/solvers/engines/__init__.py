"""QP engines: one thin module per solver, all with the same ``solve`` and ``reset``.

An engine is built for one :class:`~footstep_opt.solvers.qp_templates.QPTemplate`, is set up
on its first call and only updated afterwards, and returns a
:class:`~footstep_opt.solvers.engines.base.QPResult`. :func:`make_engine` picks one by name.

Further QP solvers are added by :func:`register_qp_solver`, or declared by an installed
distribution in the entry point group ``footstep_opt.qp_solvers`` (name: the solver's name,
value: ``"module:factory"``, imported on first use); every QP-based backend then accepts
the name (``sqp-<name>``, ``--qp-solver <name>``).
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import Any

from footstep_opt.solvers.engines.clarabel import ClarabelEngine
from footstep_opt.solvers.engines.daqp import DAQPEngine
from footstep_opt.solvers.engines.osqp import OSQPEngine
from footstep_opt.solvers.engines.qpsolvers import QpsolversEngine
from footstep_opt.solvers.qp_templates import QPTemplate

PERSISTENT_ENGINES = ("osqp", "clarabel", "daqp")
"""QP solvers with a persistent, updated workspace in this package (the hot path)."""


QP_ENTRY_POINT_GROUP = "footstep_opt.qp_solvers"
"""Entry point group of the QP solvers that installed distributions add."""

_REGISTERED: dict[str, Any] = {}
"""QP solvers added by :func:`register_qp_solver` or an entry point: name -> factory (or
its ``"module:attribute"`` string, imported on first use)."""

_ENTRY_POINTS_READ = False


def _qpsolvers_names() -> list[str]:
    try:
        import qpsolvers
    except ImportError:  # qpsolvers is optional: the persistent engines still work
        return []
    return sorted(s for s in qpsolvers.available_solvers if s not in PERSISTENT_ENGINES)


def register_qp_solver(name: str, factory: Callable[..., Any] | str) -> None:
    """Add a QP solver: every QP-based backend then accepts ``name`` (``sqp-<name>``,
    ``mccormick-<name>``, ``bnb-<name>``, ``--qp-solver <name>``).

    Parameters
    ----------
    name : str
        Lower case letters, digits and ``_`` (no ``-``: it separates the parts of a
        backend name); not a solver already known.
    factory : callable or str
        ``factory(tpl, **settings)`` returns an engine for the
        :class:`~footstep_opt.solvers.qp_templates.QPTemplate` ``tpl``: an object with
        ``reset()`` and ``solve(P_nz, q, A_nz, lo, hi, x0=None, y0=None)`` returning a
        :class:`~footstep_opt.solvers.engines.base.QPResult` (the QP
        ``min 1/2 y'Py + q'y`` s.t. ``lo <= A y <= hi``, ``P_nz`` and ``A_nz`` the values of
        the template's sparsity patterns). A ``"module:attribute"`` string is imported on
        first use.

    Raises
    ------
    ValueError
        A malformed name or one already known.
    """
    _read_entry_points()
    _add_qp_solver(name, factory)


def _add_qp_solver(name: str, factory: Callable[..., Any] | str) -> None:
    if not (name[:1].isalpha() and name.islower() and all(c.isalnum() or c == "_" for c in name)):
        raise ValueError(f"bad QP solver name {name!r} (lower case letters, digits and '_')")
    if name in PERSISTENT_ENGINES or name in _REGISTERED or name in _qpsolvers_names():
        raise ValueError(f"QP solver {name!r} is already known")
    _REGISTERED[name] = factory


def _read_entry_points() -> None:
    """Register the entry points of :data:`QP_ENTRY_POINT_GROUP`, once per process (a bad
    one is skipped with a warning naming it)."""
    global _ENTRY_POINTS_READ
    if _ENTRY_POINTS_READ:
        return
    _ENTRY_POINTS_READ = True
    from footstep_opt.solvers.entry_points import read_group

    read_group(QP_ENTRY_POINT_GROUP, _add_qp_solver)


def qp_solver_names() -> list[str]:
    """Every QP solver name accepted by :func:`make_engine` on this machine: the persistent
    engines, the registered ones, then those of :mod:`qpsolvers`."""
    _read_entry_points()
    return [*PERSISTENT_ENGINES, *_REGISTERED, *_qpsolvers_names()]


def _factory(name: str) -> Callable[..., Any]:
    f = _REGISTERED[name]
    if isinstance(f, str):
        module, _, attr = f.partition(":")
        try:
            f = getattr(import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            where = _REGISTERED[name]
            raise ValueError(f"QP solver {name!r}: cannot load {where!r}: {exc}") from None
        _REGISTERED[name] = f
    return f


def make_engine(name: str, tpl: QPTemplate, **settings):
    """Engine by name: persistent ``"osqp"``, ``"clarabel"``, ``"daqp"``, a solver of
    :func:`register_qp_solver`, or any other solver :mod:`qpsolvers` has installed
    (one-shot calls, see :class:`QpsolversEngine`)."""
    if name == "osqp":
        return OSQPEngine(tpl, **settings)
    if name == "clarabel":
        return ClarabelEngine(tpl, **settings)
    if name == "daqp":
        return DAQPEngine(tpl, **settings)
    _read_entry_points()
    if name in _REGISTERED:
        return _factory(name)(tpl, **settings)
    if name in qp_solver_names():
        return QpsolversEngine(tpl, name, **settings)
    raise ValueError(f"unknown QP solver {name!r}; installed: " + ", ".join(qp_solver_names()))
