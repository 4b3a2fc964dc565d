"""Sub-command ``certify``: global optima by ``bnb`` against every local solver and relaxation."""

from __future__ import annotations

import argparse
import sys

from footstep_opt.cli.errors import UserError


def _names(text: str | None) -> list[str] | None:
    return None if text is None else [t for t in text.split(",") if t]


def _add_certify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "certify",
        help="certified global optima (bnb) vs local solvers, relaxations, SCIP, Gurobi",
    )
    from footstep_opt.experiments.instance_gen import GENERATORS

    p.add_argument("--instances", type=int, default=200, help="random instances, 1..100000")
    p.add_argument("--seed", type=int, default=11)
    p.add_argument(
        "--generator",
        choices=GENERATORS,
        default="paper",
        help="random instances: paper (Profile II-like, N = --horizon) or wide (wider gait "
        "parameters, weights, boxes and states; N and both modes drawn per instance unless "
        "given; docs/outputs.md)",
    )
    p.add_argument("--horizon", type=int, default=None)
    p.add_argument("--z-bounds", choices=("hard", "soft"), default=None)
    p.add_argument("--stones", choices=("paper", "exact"), default=None)
    p.add_argument("--time-limit", type=float, default=1.0, help="bnb limit per instance, s")
    p.add_argument("--local", help="comma-separated local backends (default: ipopt, SQPs, RTI)")
    p.add_argument("--relaxations", help="comma-separated relaxation backends")
    p.add_argument("--scip-instances", type=int, default=20, help="0 skips SCIP")
    p.add_argument("--scip-time-limit", type=float, default=10.0)
    p.add_argument(
        "--gurobi-instances", type=int, default=0, help="Gurobi on the first K instances; 0 skips"
    )
    p.add_argument("--gurobi-time-limit", type=float, default=10.0)
    p.add_argument(
        "--episodes",
        metavar="PROFILE:A:B",
        help="instead of random instances: the planner calls of ROM episodes of PROFILE, "
        "seeds A..B-1 (their planner's z-bound and stone modes)",
    )
    p.add_argument(
        "--fields",
        action="store_true",
        help="instead: the region-choice search (FieldSearch) on random stone-field instances "
        "(footstep_opt.experiments.field_instances), with SCIP and Gurobi beside it",
    )
    p.add_argument("--episode-backend", default="ipopt", help="backend that drives the episodes")
    p.add_argument("--out", required=True, help="output directory (certify.json, .txt, .csv)")
    p.set_defaults(func=cmd_certify)


def check_certify(args: argparse.Namespace) -> tuple[str, range] | None:
    """The ``(profile, seeds)`` of ``certify``'s ``--episodes`` (None without it); a
    :class:`UserError` when an option is out of range or ``--episodes`` is malformed."""
    from footstep_opt.cli.solvers import check_sizes
    from footstep_opt.limits import MAX_SEED, MAX_SEEDS
    from footstep_opt.terrain import ProfileError, make_course

    check_sizes(args)
    if not args.episodes:
        return None
    try:
        prof, a, b = args.episodes.split(":")
        seeds = range(int(a), int(b))
    except ValueError:
        raise UserError(f"--episodes: expected PROFILE:A:B, got {args.episodes!r}") from None
    if not seeds:
        raise UserError(f"--episodes: {args.episodes!r} selects no seed")
    if len(seeds) > MAX_SEEDS or seeds[0] < 0 or seeds[-1] > MAX_SEED:
        raise UserError(
            f"--episodes: at most {MAX_SEEDS} seeds in 0..{MAX_SEED}, got {args.episodes!r}"
        )
    try:
        make_course(prof, seed=seeds[0])
    except ProfileError as exc:
        raise UserError(f"--episodes: {exc}") from None
    return prof, seeds


def cmd_certify(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.certify import (
        episode_instances,
        format_report,
        run_certify,
        write_certify,
    )

    episodes = check_certify(args)
    if args.fields:
        return _cmd_fields(args)
    insts, zb, st, starts = None, args.z_bounds, args.stones, None
    horizon = args.horizon
    if args.generator == "paper" and not args.episodes:
        zb, st, horizon = zb or "hard", st or "paper", horizon or 4
    if episodes is not None:
        prof, seeds = episodes
        insts, starts = [], []
        it = seeds
        if sys.stderr.isatty():
            from tqdm import tqdm

            it = tqdm(seeds, desc=f"episodes of {prof}", file=sys.stderr, leave=False)
        for s in it:
            try:
                got, ws, zb, st = episode_instances(prof, s, args.episode_backend)
            except ValueError as exc:
                raise UserError(f"--episodes: {exc}") from None
            insts += got
            starts += ws
        if not insts:
            raise UserError("--episodes: the episodes made no planner calls")
    try:
        doc, rows = run_certify(
            args.instances,
            args.seed,
            horizon,
            zb,
            st,
            time_limit=args.time_limit,
            local=_names(args.local),
            relaxations=_names(args.relaxations),
            scip_instances=args.scip_instances,
            scip_time_limit=args.scip_time_limit,
            gurobi_instances=args.gurobi_instances,
            gurobi_time_limit=args.gurobi_time_limit,
            generator=args.generator,
            insts=insts,
            starts=starts,
            progress=sys.stderr.isatty(),
        )
    except ValueError as exc:
        raise UserError(f"certify: {exc}") from None
    if args.episodes:
        doc["source"] = (
            f"ROM planner calls {args.episodes} ({args.episode_backend}), each solve "
            "warm-started with the loop's own warm start"
        )
    path = write_certify(doc, rows, args.out)
    print(format_report(doc))
    print(f"-> {path}")
    return 0


def _cmd_fields(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from footstep_opt.experiments.certify_fields import format_fields, run_certify_fields

    if args.episodes:
        raise UserError("--fields: not with --episodes")
    doc, rows = run_certify_fields(
        args.instances,
        args.seed,
        time_limit=args.time_limit,
        scip_instances=args.scip_instances,
        gurobi_instances=args.gurobi_instances,
        scip_time_limit=args.scip_time_limit,
        gurobi_time_limit=args.gurobi_time_limit,
        progress=sys.stderr.isatty(),
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "certify.json"
    path.write_text(json.dumps(doc, indent=2))
    text = format_fields(doc)
    (out / "certify.txt").write_text(text + "\n")
    from footstep_opt.experiments.certify import write_rows

    write_rows(rows, out / "instances.csv")
    print(text)
    print(f"-> {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``certify`` to the ``footstep-opt`` parser."""
    _add_certify(sub)
