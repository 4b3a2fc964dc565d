"""Backend names: one grammar, one registry of methods.

A backend name says which method solves the MPC and, for a QP-based method, which QP
solver runs its QPs (the split of an NLP method and its QP solver is acados'
``nlp_solver_type`` / ``qp_solver``)::

    name  := method ["-" qp] ["-rti"]          e.g. ipopt, sqp-osqp, sqp-daqp-rti, bnb
           | "mccormick-pw" K "-" qp           e.g. mccormick-pw3-osqp (K partitions)

``qp`` is a QP solver of :func:`~footstep_opt.solvers.engines.qp_solver_names` (osqp,
clarabel, daqp, or any solver qpsolvers has installed). Each method is registered once, in
:data:`REGISTRY`, with what it accepts: whether its name carries a QP solver (``"no"``,
``"optional"``, ``"required"``), which ones, whether it has an ``-rti`` mode, whether it
takes a partition count. :func:`parse_backend_name` reads a name against that table;
:func:`register_backend` adds a method, after which :func:`~footstep_opt.solvers.make_backend`,
:func:`is_backend_name` and the command line accept its names. An installed distribution
adds methods through the entry point group ``footstep_opt.backends`` (:data:`ENTRY_POINT_GROUP`;
name: the method, value: ``"module:attribute"`` of its class or factory), read the first
time a name is looked up; the class is imported when a backend of it is first built.
The names are documented in docs/backends.md.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

QPUse = Literal["no", "optional", "required"]
QPVia = Literal["engine", "option", "name"]

BACKENDS = (
    "ipopt",
    "sqp-osqp",
    "sqp-clarabel",
    "mccormick-osqp",
    "mccormick-clarabel",
    "fixed-timing-osqp",
    "bnb",
)
"""The standard MPC backends (the names of docs/backends.md's comparison)."""


@dataclass(frozen=True)
class BackendName:
    """A parsed backend name.

    Attributes
    ----------
    method : str
        A registered method, e.g. ``"sqp"``, ``"mccormick-pw"``, ``"bnb"``, ``"ipopt"``.
    qp_solver : str | None
        The QP solver named in the name (None when the name carries none).
    rti : bool
        Real-time-iteration mode (``-rti``; SQP only).
    partitions : int | None
        Partitions per sigma of ``mccormick-pw<K>``; None for other methods.
    """

    method: str
    qp_solver: str | None = None
    rti: bool = False
    partitions: int | None = None

    def __str__(self) -> str:
        head = self.method if self.partitions is None else f"{self.method}{self.partitions}"
        qp = [self.qp_solver] if self.qp_solver else []
        return "-".join([head, *qp, *(["rti"] if self.rti else [])])


@dataclass(frozen=True)
class BackendSpec:
    """What one method accepts and how :func:`~footstep_opt.solvers.make_backend` builds it.

    Attributes
    ----------
    method : str
        The method's name (the head of its backend names).
    cls : type | str | callable
        The backend class, a ``"module:attribute"`` string imported on first use (for
        optional dependencies), or a factory ``f(horizon, z_bounds, stones, **options)``.
    qp : {"no", "optional", "required"}
        Whether a name of this method carries a QP solver (``bnb`` and ``bnb-daqp``: optional).
    qp_solvers : tuple of str | None
        The QP solvers a name may carry; None: every installed one.
    rti : bool
        Whether ``<name>-rti`` (one real-time iteration per call, ``mode="rti"``) exists.
    partitions : bool
        Whether the method takes a partition count right after its name (``mccormick-pw3``).
    via : {"engine", "option", "name"}
        How the QP solver reaches the backend: ``"engine"``, a subclass with that
        ``engine_name`` (the name's solver, or ``make_backend``'s ``qp_solver``, which wins);
        ``"option"``, the keyword ``qp_solver=`` (same precedence); ``"name"``, the keyword
        ``qp_solver=`` with the name's solver only (``make_backend``'s is ignored).
    variants : mapping of str to type | str
        Classes already defined for a QP solver named in the name (``sqp-osqp`` is
        ``SQPOSQP``), used in place of ``cls`` with ``via="engine"``.
    """

    method: str
    cls: Any
    qp: QPUse = "no"
    qp_solvers: tuple[str, ...] | None = None
    rti: bool = False
    partitions: bool = False
    via: QPVia = "engine"
    variants: Mapping[str, Any] = field(default_factory=dict)

    def pattern(self) -> str:
        """The names of this method as a pattern, e.g. ``sqp-<qp>[-rti]``."""
        head = f"{self.method}<K>" if self.partitions else self.method
        qp = "|".join(self.qp_solvers) if self.qp_solvers else "<qp>"
        tail = {"no": "", "optional": f"[-{qp}]", "required": f"-{qp}"}[self.qp]
        return head + tail + ("[-rti]" if self.rti else "")

    def load(self, target: Any = None) -> Any:
        """The class (or factory) ``target`` (default ``cls``), imported if given as a string.

        Raises ``ValueError`` when its module cannot be imported (an optional extra)."""
        target = self.cls if target is None else target
        if not isinstance(target, str):
            return target
        module, _, attr = target.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"backend {self.method!r}: cannot load {target!r}: {exc}") from None


REGISTRY: dict[str, BackendSpec] = {}
"""Every known method by name, in the order of the help texts (read it through
:func:`registry`, which first adds the methods of the entry points)."""

ENTRY_POINT_GROUP = "footstep_opt.backends"
"""Entry point group of the backend methods that installed distributions add."""

_ENTRY_POINTS_READ = False


def registry() -> dict[str, BackendSpec]:
    """:data:`REGISTRY` with the methods of the :data:`ENTRY_POINT_GROUP` entry points."""
    load_entry_points()
    return REGISTRY


def load_entry_points() -> list[str]:
    """Register the methods that installed distributions declare in the entry point group
    :data:`ENTRY_POINT_GROUP`, once per process; returns the methods added.

    Each entry point names a method (its name) and its class or factory (its value,
    ``"module:attribute"``, imported when a backend of the method is first built); the
    method takes no QP solver in its names (for ``-<qp>`` names, call
    :func:`register_backend` with ``qp="required"``). An entry point with a bad or taken
    name is skipped with a warning that names it.
    """
    global _ENTRY_POINTS_READ
    if _ENTRY_POINTS_READ:
        return []
    _ENTRY_POINTS_READ = True
    from footstep_opt.solvers.entry_points import read_group

    return read_group(ENTRY_POINT_GROUP, lambda name, value: _register(name, value))


_METHOD = re.compile(r"[a-z][a-z0-9]*(?:-[a-z0-9]+)*")


def register_backend(
    method: str,
    cls: type | str | Callable[..., Any],
    *,
    qp: QPUse = "no",
    qp_solvers: tuple[str, ...] | None = None,
    rti: bool = False,
    partitions: bool = False,
    via: QPVia = "engine",
    variants: Mapping[str, Any] | None = None,
) -> BackendSpec:
    """Add a method; its names are then accepted by ``make_backend`` and the command line.

    ``cls`` is called as ``cls(horizon, z_bounds, stones, **options)`` and must return a
    :class:`~footstep_opt.solvers.base.Backend`. The other arguments are the fields of
    :class:`BackendSpec`. Example::

        register_backend("my-nlp", MyNLP)                   # --backend my-nlp
        register_backend("my-qp", MyQP, qp="required")      # --backend my-qp-daqp, ...

    With ``qp="required"`` and the default ``via="engine"``, ``MyQP`` reads its QP solver
    from the class attribute ``engine_name`` (set on a subclass per name).
    Raises ``ValueError`` for a method name outside ``[a-z0-9-]``, one ending in ``-rti``,
    or one already registered.
    """
    load_entry_points()
    return _register(method, cls, qp=qp, qp_solvers=qp_solvers, rti=rti,
                     partitions=partitions, via=via, variants=variants)  # fmt: skip


def _register(
    method: str,
    cls: type | str | Callable[..., Any],
    *,
    qp: QPUse = "no",
    qp_solvers: tuple[str, ...] | None = None,
    rti: bool = False,
    partitions: bool = False,
    via: QPVia = "engine",
    variants: Mapping[str, Any] | None = None,
) -> BackendSpec:
    if not _METHOD.fullmatch(method) or method.endswith("-rti"):
        raise ValueError(f"bad backend method name {method!r} (lower case, digits and '-')")
    if method in REGISTRY:
        raise ValueError(f"backend method {method!r} is already registered")
    spec = BackendSpec(
        method, cls, qp, qp_solvers, rti, partitions, via, dict(variants or {})
    )  # fmt: skip
    REGISTRY[method] = spec
    return spec


def _qp_solver_names() -> list[str]:
    from footstep_opt.solvers.engines import qp_solver_names

    return qp_solver_names()


def backend_patterns() -> list[str]:
    """Every accepted backend name as a pattern (``<qp>``: a QP solver, ``<K>``: an integer)."""
    return [spec.pattern() for spec in registry().values()]


def grammar() -> str:
    """The valid names in one line, for help texts and error messages."""
    return (
        ", ".join(backend_patterns())
        + "; <qp>: one of "
        + ", ".join(_qp_solver_names())
        + "; <K>: a partition count"
    )


def _match(spec: BackendSpec, base: str, rti: bool, qps: list[str]) -> BackendName | None:
    """``base`` (a name without ``-rti``) read as a name of ``spec``, or None."""
    if rti and not spec.rti:
        return None
    k: int | None = None
    rest = base
    if spec.partitions:
        m = re.fullmatch(rf"{re.escape(spec.method)}(\d+)(-.*)?", base)
        if m is None:
            return None
        k, rest = int(m.group(1)), spec.method + (m.group(2) or "")
    if rest == spec.method:
        qp = None
    elif rest.startswith(spec.method + "-"):
        qp = rest[len(spec.method) + 1 :]
    else:
        return None
    if qp is None:
        return BackendName(spec.method, None, rti, k) if spec.qp != "required" else None
    allowed = spec.qp_solvers if spec.qp_solvers is not None else qps
    if spec.qp == "no" or qp not in allowed:
        return None
    return BackendName(spec.method, qp, rti, k)


def parse_backend_name(name: str) -> BackendName:
    """Read a backend name (see the module doc for the grammar).

    Raises ``ValueError`` naming the valid names for anything else (an unknown method, a
    QP solver that is not installed, ``-rti`` on a method without it).
    """
    rti = name.endswith("-rti")
    base = name[:-4] if rti else name
    qps = _qp_solver_names()
    # Longest method first: ``mccormick-polished-daqp`` is not ``mccormick`` + a solver.
    for spec in sorted(registry().values(), key=lambda s: -len(s.method)):
        parsed = _match(spec, base, rti, qps)
        if parsed is not None:
            from footstep_opt.limits import MAX_PARTITIONS

            if parsed.partitions is not None and not 1 <= parsed.partitions <= MAX_PARTITIONS:
                raise ValueError(
                    f"backend {name!r}: the partition count K must be in 1..{MAX_PARTITIONS}, "
                    f"got {parsed.partitions}"
                )
            return parsed
    raise ValueError(f"unknown backend {name!r}; valid names: {grammar()}")


def is_backend_name(name: str) -> bool:
    """Whether :func:`~footstep_opt.solvers.make_backend` knows ``name`` (compiles nothing)."""
    try:
        parse_backend_name(name)
    except ValueError:
        return False
    return True


def _check_qp_solver(qp_solver: str) -> None:
    if qp_solver not in _qp_solver_names():
        raise ValueError(
            f"unknown QP solver {qp_solver!r}; installed: {', '.join(_qp_solver_names())}"
        )


def on_qp_solver(name: str, qp_solver: str) -> str:
    """The backend ``name`` with its QP solver replaced by ``qp_solver`` (``--qp-solver``
    of ``run`` and ``sweep``): ``sqp-osqp`` -> ``sqp-daqp``, ``sqp-osqp-rti`` ->
    ``sqp-daqp-rti``, ``bnb`` -> ``bnb-daqp``. Raises ``ValueError`` for a backend that
    solves no QP of a chosen solver (ipopt, scip, shor, alip-qp) or an unknown solver."""
    _check_qp_solver(qp_solver)
    try:
        parsed = parse_backend_name(name)
    except ValueError:
        parsed = None
    spec = registry()[parsed.method] if parsed is not None else None
    if spec is None or spec.qp == "no" or spec.qp_solvers is not None:
        raise ValueError(f"backend {name!r} solves no QP: --qp-solver does not apply to it")
    return str(dataclasses.replace(parsed, qp_solver=qp_solver))


def _register_builtins() -> None:
    s = "footstep_opt.solvers."
    _register("ipopt", s + "ipopt:IpoptBackend")
    _register(
        "sqp", s + "sqp:SQPBackend", qp="required", rti=True,
        variants={"osqp": s + "sqp:SQPOSQP", "clarabel": s + "sqp:SQPClarabel"},
    )  # fmt: skip
    _register(
        "mccormick", s + "mccormick:McCormickBackend", qp="required",
        variants={"osqp": s + "mccormick:McCormickOSQP",
                  "clarabel": s + "mccormick:McCormickClarabel"},
    )  # fmt: skip
    _register("fixed-timing", s + "fixed_timing:FixedTimingOSQP", qp="required")
    _register("bnb", s + "bnb:BranchAndBound", qp="optional", via="option")
    _register("miqp-fixed", s + "field_bnb:FixedTimingMIQP", qp="optional", via="option")
    _register("miqp-t1", s + "field_bnb:FirstStepTimingMIQP", qp="optional", via="option")
    _register("mccormick-polished", s + "bnb:PolishedMcCormick", qp="required")
    _register("mccormick-obbt", s + "relaxations:McCormickOBBT", qp="required", via="option")
    _register(
        "mccormick-pw", s + "relaxations:PiecewiseMcCormick", qp="required", partitions=True,
        via="option",
    )  # fmt: skip
    _register("lagrangian", s + "relaxations:LagrangianBound", qp="required", via="option")
    _register("alip-qp", s + "alip_qp:ALIPQP")
    _register("scip", s + "scip:SCIPBackend", via="name")  # no QP: ignores qp_solver
    _register("gurobi", s + "gurobi:GurobiBackend", via="name")
    # The SDP's conic solver: Clarabel, or SCS (``shor-scs``).
    _register("shor", s + "shor:shor_backend", qp="optional", qp_solvers=("scs",), via="name")


_register_builtins()
