"""Sub-commands that run closed-loop episodes: ``run``, ``sweep``, ``merge``, ``viability``,
``plot``."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from footstep_opt.cli.options import (
    as_user_error,
    check_sizes,
    episode_from,
    err,
    parse_ankle,
    planner_options,
    qp_solver_option,
    spec_from,
    split_list,
    trial_option,
    trials_option,
    with_qp_solver,
)
from footstep_opt.limits import MAX_HORIZON


def backend_help() -> str:
    """The help of ``--backend``: every registered MPC backend name."""
    from footstep_opt.solvers import backend_patterns

    names = [n for n in backend_patterns() if n != "alip-qp"]
    return f"MPC backend: {', '.join(names)} (<qp>: a QP solver, <K>: an integer; docs/backends.md)"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the episode sub-commands to the ``footstep-opt`` parser."""
    p = sub.add_parser("run", help="one closed-loop episode")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="rom")
    p.add_argument(
        "--profile", default="II", help="I, II, III, IV, push, flat, field or FILE.toml"
    )
    p.add_argument("--L", type=float, default=None, help="constant step length (I, flat), m")
    p.add_argument("--W", type=float, default=None, help="constant lateral offset (I, flat), m")
    p.add_argument("--planner", choices=("mpc", "qp"), default="mpc")
    p.add_argument("--backend", default="ipopt", help=backend_help())
    qp_solver_option(p)
    p.add_argument("--horizon", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    trial_option(p)
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--render", action="store_true", help="write DIR/episode.mp4 (MuJoCo)")
    p.add_argument(
        "--viewer",
        action="store_true",
        help="MuJoCo: show the episode live in MuJoCo's viewer, paced to real time (needs a "
        "display: DISPLAY or WAYLAND_DISPLAY)",
    )
    p.add_argument("--plots", action="store_true", help="also write the episode figures")
    planner_options(p, lists=False)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", help="many episodes: product of the lists, resumable")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="rom")
    p.add_argument("--profile", default="II", help="comma list of profiles")
    p.add_argument("--L", type=float, default=None)
    p.add_argument("--W", type=float, default=None)
    p.add_argument("--planner", default="mpc", help="comma list of mpc, qp")
    p.add_argument("--backend", default="ipopt", help="comma list of " + backend_help())
    qp_solver_option(p)
    p.add_argument(
        "--horizon", default="4", help=f"comma list of MPC horizons N, each 1..{MAX_HORIZON}"
    )
    p.add_argument("--seeds", default="0:20")
    trials_option(p, "every episode")
    p.add_argument("--steps", type=int, default=None)
    planner_options(p, lists=True)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--engine", choices=("local", "dask"), default="local")
    p.add_argument(
        "--scheduler", default="local-cluster", help="dask scheduler address, or local-cluster"
    )
    p.add_argument(
        "--shard",
        default=None,
        metavar="I/N",
        help="run only shard I of N (0 <= I < N): the episodes whose index in the sweep's "
        "order is I mod N, for array jobs; join the shard folders with footstep-opt merge",
    )
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("merge", help="join the shard folders of one sweep into a sweep folder")
    p.add_argument("shards", nargs="+", metavar="SHARD_DIR", help="the N folders of sweep --shard")
    p.add_argument("--out", required=True, help="the merged sweep folder (new)")
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("viability", help="full-preview oracle: is each seed crossable?")
    p.add_argument("--profile", default="II")
    p.add_argument("--seeds", default="0:200")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument(
        "--budget",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stone fields only: wall-time budget of the search per field, s (default 60); "
        "a field not decided within it is unknown",
    )
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_viability)

    p = sub.add_parser("plot", help="figures of run folders and sweep folders")
    p.add_argument(
        "dirs",
        nargs="+",
        help="run folders (summary.json, steps.csv: footprints, timing) or sweep folders "
        "(aggregate.json or episodes.csv: success against N, RMSE per group)",
    )
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plot)


def cmd_run(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.spec import run_episode

    check_sizes(args)
    if args.planner == "mpc":
        args.backend = with_qp_solver(args.backend, args.qp_solver)
    elif args.qp_solver is not None:
        raise err("--qp-solver: applies to --planner mpc (the ALIP-QP planner runs on Clarabel)")
    episode = episode_from(spec_from(args))
    with as_user_error():
        planner = episode.planner()  # construction errors before any simulation
    course = episode.course
    out = Path(args.out)
    render = str(out / "episode.mp4") if args.render else None
    if render and args.sim != "mujoco":
        raise err("--render needs --sim mujoco")
    if args.viewer:
        from footstep_opt.sim.viewer import ViewerError, check_display

        if args.sim != "mujoco":
            raise err("--viewer needs --sim mujoco")
        try:
            check_display()
        except ViewerError as exc:
            raise err(f"--viewer: {exc}") from None
    try:
        res = run_episode(
            episode,
            render=render,
            progress=sys.stderr.isatty(),
            planner=planner,
            viewer=args.viewer,
        )
    except RuntimeError as exc:
        from footstep_opt.sim.viewer import ViewerError

        if not isinstance(exc, ViewerError):
            raise
        raise err(f"--viewer: {exc}") from None
    if render:
        from footstep_opt.sim.video import wait_for_videos

        wait_for_videos()
    res.write(out)
    from footstep_opt.experiments.recover import write_spec

    write_spec(episode.spec, out)
    print(summary_line(res.summary, res.planner_calls))
    if args.plots:
        from footstep_opt.analysis import figures

        figures.plot_footprints(res, out / "footprints", course=course)
        figures.plot_timing(res, out / "timing")
        figures.plot_tracking(res, out / "tracking")
        if course.pushes:
            figures.plot_push(res, out / "push", course=course)
    print(f"-> {out / 'summary.json'}, {out / 'steps.csv'}")
    return 0


def summary_line(s: dict, planner_calls: int | None = None) -> str:
    """``run``'s one-line result: outcome, stones, failure, failed planner calls (always
    named when there are any: a stone can still be reached on a fallback plan), RMSE and
    the median solve time (ms, two decimals)."""
    fail = s["failure"]
    n_fail = int(s.get("solver_failures") or 0)
    calls = f"/{planner_calls}" if planner_calls else ""
    if n_fail and planner_calls and n_fail >= planner_calls:
        failures = f", every planner call failed ({n_fail}{calls} solver failures)"
    elif n_fail:
        failures = f", solver failures {n_fail}{calls}"
    else:
        failures = ""
    med = s["solve_ms"]["median"]
    return (
        f"{s['sim']} {s['profile']} {s['planner']}/{s['backend']} N={s['horizon']} "
        f"seed {s['seed']}"
        + (f" trial {s['trial']}" if s["trial"] else "")
        + f": {'completed' if s['completed'] else 'FAILED'} "
        f"{s['steps_completed']}/{s['steps_total']} stones"
        + (f" (step {fail['step']}: {fail['reason']})" if fail else "")
        + failures
        + (f", RMSE {s['rmse_m']:.4f} m" if s["rmse_m"] is not None else "")
        + (f", solve median {med:.2f} ms" if med is not None else "")
    )


def seed_free_notes(episodes: list) -> list[str]:
    """Notes for the courses swept over several seeds that do not depend on the seed (no
    random profile: ``Course.seed`` None; no ``--pushes``): each seed repeats the same
    episode (``episodes``: :class:`~footstep_opt.experiments.spec.Episode` s)."""
    seeds: dict[tuple, set[int]] = {}
    free: dict[tuple, bool] = {}
    for e in episodes:
        x = e.spec
        k = (x.profile, x.L, x.W, x.pushes)
        seeds.setdefault(k, set()).add(x.seed)
        free.setdefault(k, e.course.seed is None)
    out = []
    for (profile, L, W, pushes), ss in sorted(seeds.items(), key=str):
        if len(ss) < 2 or pushes is not None:
            continue
        if free[(profile, L, W, pushes)]:
            where = profile if L is None and W is None else f"{profile} (L={L}, W={W})"
            out.append(
                f"note: {where} does not depend on the seed: its {len(ss)} seeds run the same "
                "episode (--seeds 0:1 runs it once)"
            )
    return out


def sweep_specs(args: argparse.Namespace) -> list:
    """The specs of ``sweep``'s parsed arguments: the product of its lists."""
    from footstep_opt.experiments.spec import EpisodeSpec, check_qp_options
    from footstep_opt.experiments.sweep import expand, parse_seeds
    from footstep_opt.limits import MAX_EPISODES

    check_sizes(args)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise err(str(exc)) from None
    planners = split_list(args.planner, name="--planner")
    for pl in planners:
        if pl not in ("mpc", "qp"):
            raise err(f"--planner: unknown planner {pl!r} (expected mpc or qp)")
    backends = split_list(args.backend, name="--backend")
    if args.qp_solver is not None and "mpc" not in planners:
        raise err("--qp-solver: applies to --planner mpc (the ALIP-QP planner runs on Clarabel)")
    if "mpc" in planners:
        backends = [with_qp_solver(b, args.qp_solver) for b in backends]
    lists = {
        "profile": split_list(args.profile, name="--profile"),
        "planner": planners,
        "backend": backends,
        "horizon": split_list(args.horizon, int, name="--horizon"),
        "z_target": split_list(args.z_target, name="--z-target"),
        "z_bounds": split_list(args.z_bounds, name="--z-bounds"),
        "stones": split_list(args.stones, name="--stones"),
        "ankle": [parse_ankle(v) for v in split_list(args.ankle, name="--ankle")],
        "qp_weights": split_list(args.qp_weights, name="--qp-weights"),
        "qp_target": split_list(args.qp_target, name="--qp-target"),
        "beta_base": split_list(args.beta_base, float, name="--beta-base"),
    }
    if "qp" not in planners:  # the MPC specs drop the QP options: refuse bad ones here
        with as_user_error():
            for w in lists["qp_weights"]:
                check_qp_options(w, None)
            for t in lists["qp_target"]:
                check_qp_options(None, t)
    n = len(seeds) * (args.trials or 1)
    for v in lists.values():
        n *= len(v)
    if n > MAX_EPISODES:
        raise err(
            f"sweep: the lists and seeds make {n} episodes, more than the limit {MAX_EPISODES}"
        )
    base = EpisodeSpec(
        sim=args.sim,
        L=args.L,
        W=args.W,
        preset=args.preset,
        steps=args.steps,
        approach=args.approach,
        model=args.model,
        pushes=args.pushes,
    )
    return expand(base, seeds, trials=args.trials or 1, **lists)


def cmd_sweep(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.sweep import (
        ShardError,
        WorkerMismatch,
        errors_note,
        format_aggregate,
        parse_shard,
        run_sweep,
        select_shard,
        shard_manifest,
    )

    specs = sweep_specs(args)
    manifest = None
    if args.shard is not None:
        try:
            index, count = parse_shard(args.shard)
        except ShardError as exc:
            raise err(str(exc)) from None
        manifest = shard_manifest(specs, index, count)
        specs = select_shard(specs, index, count)
        if not specs:
            raise err(f"--shard {args.shard}: the sweep has only {manifest['episodes']} episodes")
    models: dict = {}  # every episode is checked and built before anything runs
    episodes = [episode_from(x, models) for x in specs]
    planners = {}
    for e in episodes:  # and a planner of every distinct option set is constructed once
        x = e.spec
        planners.setdefault(
            (x.planner, x.z_target, x.z_bounds, x.stones, x.horizon)
            + (x.qp_weights, x.qp_target, x.beta_base),
            e,
        )
    with as_user_error():
        for e in planners.values():
            e.planner()
    for note in seed_free_notes(episodes):
        print(note, file=sys.stderr)
    from footstep_opt.episode import write_atomic
    from footstep_opt.experiments.sweep import (
        EngineError,
        SweepFolderError,
        SweepLocked,
    )

    if args.engine == "dask":
        from footstep_opt.experiments.sweep import check_scheduler

        try:
            check_scheduler(args.scheduler)
        except EngineError as exc:
            raise err(str(exc)) from None
    print(f"{len(specs)} episodes -> {args.out}", file=sys.stderr)
    try:
        doc = run_sweep(
            episodes,
            args.out,
            workers=args.workers,
            engine=args.engine,
            address=args.scheduler,
            progress=True,
            manifest=manifest,
        )
    except (SweepLocked, ShardError, SweepFolderError) as exc:
        raise err(f"--out {exc}") from None
    except WorkerMismatch as exc:
        raise err(f"--engine dask: {exc}") from None
    except EngineError as exc:
        raise err(str(exc)) from None
    except KeyboardInterrupt:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a further Ctrl-C: it is ending
        from footstep_opt.experiments.sweep import read_rows

        kept = len(read_rows(Path(args.out) / "episodes.csv"))
        print(
            f"interrupted: {kept} rows are in {Path(args.out) / 'episodes.csv'}; the same "
            "command resumes",
            file=sys.stderr,
        )
        return 130
    table = format_aggregate(doc)
    write_atomic(Path(args.out) / "aggregate.md", table + "\n")
    print(table)
    print(f"-> {Path(args.out) / 'episodes.csv'}, {Path(args.out) / 'aggregate.json'}")
    note = errors_note(doc)
    if note:
        print(f"error: {note}", file=sys.stderr)
        return 1
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.sweep import ShardError, format_aggregate, merge_shards

    try:
        doc = merge_shards(args.shards, args.out)
    except ShardError as exc:
        raise err(str(exc)) from None
    print(format_aggregate(doc))
    n = sum(g["episodes"] for g in doc["groups"])
    print(f"{len(args.shards)} shards, {n} episodes -> {Path(args.out) / 'episodes.csv'}, "
          f"{Path(args.out) / 'aggregate.json'}")  # fmt: skip
    return 0


def viability_seeds(args: argparse.Namespace) -> list[int]:
    """The seeds of ``viability``'s parsed arguments (a user error for a bad profile, seed
    list or worker count)."""
    from footstep_opt.experiments.sweep import parse_seeds
    from footstep_opt.stone_field import FieldCourse
    from footstep_opt.terrain import ProfileError, make_course

    check_sizes(args)
    try:
        seeds = parse_seeds(args.seeds)
        course = make_course(args.profile, seeds[0])
    except (ProfileError, ValueError) as exc:
        raise err(str(exc)) from None
    budget = getattr(args, "budget", None)
    if budget is not None:
        if not isinstance(course, FieldCourse):
            raise err(
                f"--budget: applies to stone fields only (profile field or a field file), "
                f"not {args.profile!r}"
            )
        if not (math.isfinite(budget) and 0 < budget <= MAX_FIELD_BUDGET_S):
            raise err(f"--budget: must be in (0, {MAX_FIELD_BUDGET_S:g}] s, got {budget:g}")
    return seeds


def _field_viability(args: argparse.Namespace, seeds: list[int]) -> int:
    """``viability`` on a stone field: the field oracle."""
    from collections import Counter

    from footstep_opt.analysis.field_oracle import DEFAULT_BUDGET_S, run_field_viability

    t0 = time.perf_counter()
    budget = DEFAULT_BUDGET_S if args.budget is None else args.budget
    res = run_field_viability(args.profile, seeds, args.out, args.workers, budget)
    c = Counter(r.verdict for r in res)
    print(
        f"{args.profile}: {c['crossable']}/{len(res)} crossable, {c['not crossable']} not "
        f"crossable (certified), {c['unknown']} unknown, in {time.perf_counter() - t0:.1f} s "
        f"-> {Path(args.out) / 'viability.csv'}"
    )
    return 0


MAX_FIELD_BUDGET_S = 86400.0
"""Largest ``viability --budget`` per field, s."""


def cmd_viability(args: argparse.Namespace) -> int:
    from footstep_opt.analysis.viability import run_viability
    from footstep_opt.stone_field import FieldCourse
    from footstep_opt.terrain import make_course

    seeds = viability_seeds(args)
    if isinstance(make_course(args.profile, seeds[0]), FieldCourse):
        return _field_viability(args, seeds)
    res = run_viability(args.profile, seeds, args.out, workers=args.workers, progress=True)
    n_v = sum(r.viable for r in res)
    n_s = sum(r.viable_strict for r in res)
    print(
        f"{args.profile}: {n_v}/{len(res)} viable, {n_s}/{len(res)} viable with the strict "
        f"bounds -> {Path(args.out) / 'viability.csv'}"
    )
    return 0


def sweep_groups(d: str | Path) -> list[dict]:
    """The aggregate groups of a sweep folder: its ``aggregate.json``, else aggregated from
    its ``episodes.csv`` (an interrupted sweep)."""
    from footstep_opt.experiments.sweep import aggregate, read_rows

    d = Path(d)
    try:
        if (d / "aggregate.json").is_file():
            return list(json.loads((d / "aggregate.json").read_text(encoding="utf-8"))["groups"])
        rows = [r for r in read_rows(d / "episodes.csv") if r.get("seed") or r.get("spec_seed")]
        return list(aggregate(rows)["groups"])
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise err(f"{d}: not a readable sweep folder ({type(exc).__name__}: {exc})") from None


def cmd_plot(args: argparse.Namespace) -> int:
    """Figures of run folders (footprints, timing) and of sweep folders (success against
    horizon with Wilson intervals, RMSE median per group)."""
    from footstep_opt.analysis import figures

    results, groups = [], []
    for d in args.dirs:
        p = Path(d)
        if (p / "summary.json").exists():
            results.append(figures.load_episode(d))
        elif (p / "aggregate.json").exists() or (p / "episodes.csv").exists():
            groups += sweep_groups(p)
        else:
            raise err(
                f"{d}: neither a run folder (summary.json) nor a sweep folder "
                "(aggregate.json or episodes.csv)"
            )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if results:
        figures.plot_footprints(results, out / "footprints")
        figures.plot_timing(results, out / "timing")
    if groups:
        figures.plot_success_vs_horizon(groups, out / "success")
        rows = [
            {
                "case": f"{g['profile']} N={g['horizon']}"
                + ("" if g.get("options") in (None, "", "default") else f" {g['options']}"),
                "planner": f"{g['planner']}/{g['backend']}",
                "rmse_m": g.get("rmse_median_m"),
                "completed": g.get("completed", 0) == g.get("episodes"),
            }
            for g in groups
        ]
        figures.plot_rmse_bars(
            rows,
            out / "rmse",
            title="RMSE median per sweep group (hatched: not every episode completed)",
        )
    print(json.dumps([str(p) for p in sorted(out.iterdir())]))
    return 0
