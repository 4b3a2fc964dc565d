"""QP engines: one thin module per solver, all with the same ``solve`` and ``reset``.

An engine is built for one :class:`~footstep_opt.solvers.qp_templates.QPTemplate`, is set up
on its first call and only updated afterwards, and returns a
:class:`~footstep_opt.solvers.engines.base.QPResult`. :func:`make_engine` picks one by name.
"""

from __future__ import annotations

from footstep_opt.solvers.engines.clarabel import ClarabelEngine
from footstep_opt.solvers.engines.daqp import DAQPEngine
from footstep_opt.solvers.engines.osqp import OSQPEngine
from footstep_opt.solvers.engines.qpsolvers import QpsolversEngine
from footstep_opt.solvers.qp_templates import QPTemplate

PERSISTENT_ENGINES = ("osqp", "clarabel", "daqp")
"""QP solvers with a persistent, updated workspace in this package (the hot path)."""


def qp_solver_names() -> list[str]:
    """Every QP solver name accepted by :func:`make_engine` on this machine."""
    try:
        import qpsolvers

        others = sorted(s for s in qpsolvers.available_solvers if s not in PERSISTENT_ENGINES)
    except ImportError:  # qpsolvers is optional: the persistent engines still work
        others = []
    return [*PERSISTENT_ENGINES, *others]


def make_engine(name: str, tpl: QPTemplate, **settings):
    """Engine by name: persistent ``"osqp"``, ``"clarabel"``, ``"daqp"``, or any other
    solver :mod:`qpsolvers` has installed (one-shot calls, see :class:`QpsolversEngine`)."""
    if name == "osqp":
        return OSQPEngine(tpl, **settings)
    if name == "clarabel":
        return ClarabelEngine(tpl, **settings)
    if name == "daqp":
        return DAQPEngine(tpl, **settings)
    if name in qp_solver_names():
        return QpsolversEngine(tpl, name, **settings)
    raise ValueError(f"unknown QP solver {name!r}; installed: " + ", ".join(qp_solver_names()))
