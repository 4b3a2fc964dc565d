"""Sub-commands on problem instances: ``solve`` and ``bench``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from footstep_opt.cli.errors import UserError

SOLVE_TIME_LIMIT_S = 60.0
"""``solve``'s default wall-time limit of the global backends (``bnb``, ``scip``,
``gurobi``), s: they run until certified, at most this long."""

TIMED_METHODS = ("bnb", "scip", "gurobi")
"""The backend methods that take ``--time-limit`` (the global solvers)."""


def _add_solve(sub: argparse._SubParsersAction) -> None:
    from footstep_opt.solvers import backend_patterns

    p = sub.add_parser("solve", help="solve one problem instance (JSON)")
    p.add_argument("--instance", required=True, help="problem instance JSON file")
    p.add_argument(
        "--backend",
        default="ipopt",
        help=f"one of {', '.join(backend_patterns())} (<qp>: a QP solver, <K>: an integer)",
    )
    p.add_argument("--z-bounds", choices=("hard", "soft"), default="hard")
    p.add_argument(
        "--stones",
        choices=("paper", "exact"),
        default="paper",
        help="paper: boxes on each u^k; exact: boxes on cumulative touchdowns",
    )
    p.add_argument(
        "--qp-solver",
        help="QP solver of a QP-based backend (osqp, clarabel, daqp, or any qpsolvers one)",
    )
    p.add_argument(
        "--time-limit",
        type=float,
        metavar="SECONDS",
        help="bnb, scip and gurobi: wall-time limit of the solve, s "
        f"(default {SOLVE_TIME_LIMIT_S:g}: until certified, at most that long; bnb has no "
        "node limit here). Stopped by it, "
        'the solve reports "status": "time_limit" with its best plan, lower_bound and gap',
    )
    p.add_argument("--json", required=True, help="output JSON file ('-' for stdout)")
    p.set_defaults(func=cmd_solve)


def _time_options(method: str, time_limit: float | None) -> dict:
    """``make_backend`` options of ``--time-limit`` for a backend of ``method``."""
    from footstep_opt.limits import MAX_TIME_LIMIT_S

    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise UserError(
            f"--time-limit: must be a positive finite number of seconds, got {time_limit}"
        )
    if time_limit is not None and time_limit > MAX_TIME_LIMIT_S:
        raise UserError(f"--time-limit: at most {MAX_TIME_LIMIT_S:g} s, got {time_limit:g}")
    if method not in TIMED_METHODS:
        if time_limit is not None:
            raise UserError(
                f"--time-limit: backend {method!r} takes no time limit "
                f"(only {', '.join(TIMED_METHODS)} do)"
            )
        return {}
    opts = {"time_limit": SOLVE_TIME_LIMIT_S if time_limit is None else time_limit}
    if method == "bnb":
        opts["max_nodes"] = None  # until certified or the time limit
    return opts


def _g(v: float | None) -> str:
    """A cost for the summary line: 6 significant digits (``-`` when there is none)."""
    return "-" if v is None else f"{v:.6g}"


def cmd_solve(args: argparse.Namespace) -> int:
    from footstep_opt.instance import ProblemInstance
    from footstep_opt.limits import MAX_FILE_BYTES, MAX_HORIZON
    from footstep_opt.solvers import make_backend, parse_backend_name

    try:
        size = Path(args.instance).stat().st_size
    except OSError:
        size = 0  # ProblemInstance.load names the unreadable file
    if size > MAX_FILE_BYTES:
        raise UserError(
            f"--instance: {args.instance} has {size} bytes, more than the limit {MAX_FILE_BYTES}"
        )
    inst = ProblemInstance.load(args.instance)
    if inst.horizon > MAX_HORIZON:
        raise UserError(
            f"{args.instance}: 'horizon' must be at most {MAX_HORIZON}, got {inst.horizon}"
        )
    try:
        method = parse_backend_name(args.backend).method
    except ValueError as exc:
        raise UserError(f"--backend: {exc}") from None
    opts = _time_options(method, args.time_limit)
    try:
        backend = make_backend(
            args.backend,
            inst.horizon,
            args.z_bounds,
            args.stones,
            qp_solver=args.qp_solver,
            **opts,
        )
    except ValueError as exc:
        where = "--qp-solver" if "QP solver" in str(exc) else "--backend"
        raise UserError(f"{where}: {exc}") from None
    sol = backend.solve(inst)
    text = json.dumps(sol.to_dict(), indent=2)
    if args.json == "-":
        print(text)
    else:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text)
        gap = "" if sol.gap is None else f", gap {sol.gap:.3g}"
        print(
            f"{sol.backend}: {sol.status}, cost {_g(sol.cost)}{gap}, {sol.solve_ms:.2f} ms "
            f"-> {args.json}"
        )
    return 0


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="every backend on the same random instances")
    p.add_argument("--instances", type=int, default=200)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--horizon", type=int, default=4)
    p.add_argument("--z-bounds", choices=("hard", "soft"), default="hard")
    p.add_argument("--no-scaling", action="store_true", help="skip the time-vs-N table")
    p.add_argument("--scaling-instances", type=int, default=40)
    p.add_argument(
        "--qp-solvers",
        default="daqp",
        help="comma-separated QP solvers whose sqp/mccormick/fixed-timing variants are also "
        "benchmarked ('all': every installed one)",
    )
    p.add_argument("--out", required=True, help="output directory (bench.json, bench.txt)")
    p.set_defaults(func=cmd_bench)


def check_sizes(args: argparse.Namespace) -> None:
    """The size limits (:mod:`footstep_opt.limits`) of ``bench``'s and ``certify``'s
    ``--instances``, ``--scaling-instances``, ``--scip-instances``, ``--gurobi-instances``,
    ``--horizon``,
    ``--seed`` and time limits (those it has); a :class:`UserError` naming the range."""
    from footstep_opt.limits import MAX_HORIZON, MAX_INSTANCES, MAX_SEED, MAX_TIME_LIMIT_S

    ranges = {
        "instances": (1, MAX_INSTANCES),
        "scaling_instances": (1, MAX_INSTANCES),
        "scip_instances": (0, MAX_INSTANCES),
        "gurobi_instances": (0, MAX_INSTANCES),
        "horizon": (1, MAX_HORIZON),
        "seed": (0, MAX_SEED),
    }
    for name, (lo, hi) in ranges.items():
        v = getattr(args, name, None)
        if v is not None and not lo <= v <= hi:
            raise UserError(f"--{name.replace('_', '-')}: must be in {lo}..{hi}, got {v}")
    for name in ("time_limit", "scip_time_limit", "gurobi_time_limit"):
        v = getattr(args, name, None)
        if v is not None and not (math.isfinite(v) and 0 < v <= MAX_TIME_LIMIT_S):
            raise UserError(
                f"--{name.replace('_', '-')}: must be in (0, {MAX_TIME_LIMIT_S:g}] s, got {v:g}"
            )


def check_bench(args: argparse.Namespace) -> list[str]:
    """The QP solvers of ``bench``'s parsed arguments (a :class:`UserError` when an option is
    out of range or names a QP solver that is not installed)."""
    from footstep_opt.solvers.engines import qp_solver_names

    check_sizes(args)
    qps = qp_solver_names() if args.qp_solvers == "all" else args.qp_solvers.split(",")
    bad = [q for q in qps if q and q not in qp_solver_names()]
    if bad:
        raise UserError(
            f"--qp-solvers: unknown {', '.join(bad)}; installed: " + ", ".join(qp_solver_names())
        )
    return [q for q in qps if q]


def cmd_bench(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.bench import format_table, run_bench, write_bench

    qps = check_bench(args)
    doc = run_bench(
        args.instances,
        args.seed,
        args.horizon,
        args.z_bounds,
        scaling=not args.no_scaling,
        scaling_instances=args.scaling_instances,
        progress=sys.stderr.isatty(),
        qp_solvers=qps,
    )
    path = write_bench(doc, args.out)
    print(format_table(doc))
    print(f"-> {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``solve`` and ``bench`` to the ``footstep-opt`` parser."""
    _add_solve(sub)
    _add_bench(sub)
