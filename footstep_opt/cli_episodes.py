"""Sub-commands that run closed-loop episodes: ``run``, ``sweep``, ``viability``, ``plot``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _planner_options(p: argparse.ArgumentParser, lists: bool) -> None:
    kw = {"default": None}
    suffix = " (comma-separated list)" if lists else ""
    p.add_argument("--z-target", help="next|paper" + suffix, **kw)
    p.add_argument("--z-bounds", help="soft|hard" + suffix, **kw)
    p.add_argument("--stones", help="exact|paper" + suffix, **kw)
    p.add_argument(
        "--preset",
        choices=("paper", "best"),
        default=None,
        help="paper: the paper's reading (z-target paper, hard bounds, paper "
        "stones); default: the best measured set",
    )
    p.add_argument(
        "--approach",
        choices=("reference", "self"),
        default="reference",
        help="who plans the 6 approach steps (default: the reference ALIP-MPC, "
        "so that every planner meets the stones from the same state)",
    )
    p.add_argument(
        "--beta-base", type=float, default=None, help="step weight beta^k = base^(4-k) (paper: 10)"
    )
    p.add_argument(
        "--ankle",
        default="off",
        help="MuJoCo: stance-ankle strategy, off (zero ankle torque, the paper's) or on" + suffix,
    )
    _qp_options(p, lists)


def _qp_options(p: argparse.ArgumentParser, lists: bool) -> None:
    suffix = " (comma-separated list)" if lists else ""
    p.add_argument(
        "--qp-weights",
        default=None,
        help="ALIP-QP weights: tuned (default; the tuning protocol's, docs/backends.md), "
        "khadiv (Khadiv et al.'s ratio) or A:B:C:D:E for (z_x, z_y, sigma, u_x, u_y)" + suffix,
    )
    p.add_argument(
        "--qp-target",
        default=None,
        help="ALIP-QP DCM-offset target: stone (the next stone's nominal gait) or gait (the "
        "course's desired average gait, Khadiv et al.'s); default: the tuned selection's" + suffix,
    )


def _check_qp(weights: list, targets: list) -> None:
    from footstep_opt.planner import qp_alpha

    for w in weights:
        if w is not None:
            try:
                qp_alpha(w)
            except ValueError:
                raise _err(
                    f"--qp-weights: expected tuned, khadiv or five weights A:B:C:D:E, got {w!r}"
                ) from None
    for t in targets:
        if t not in (None, "stone", "gait"):
            raise _err(f"--qp-target: expected stone or gait, got {t!r}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the episode sub-commands to the ``footstep-opt`` parser."""
    p = sub.add_parser("run", help="one closed-loop episode")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="rom")
    p.add_argument("--profile", default="II", help="I, II, III, IV, push, flat or FILE.toml")
    p.add_argument("--L", type=float, default=None, help="constant step length (I, flat), m")
    p.add_argument("--W", type=float, default=None, help="constant lateral offset (I, flat), m")
    p.add_argument("--planner", choices=("mpc", "qp"), default="mpc")
    p.add_argument("--backend", default="ipopt")
    p.add_argument("--horizon", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None, help="only the first K stones")
    p.add_argument("--render", action="store_true", help="write DIR/episode.mp4 (MuJoCo)")
    p.add_argument("--plots", action="store_true", help="also write the episode figures")
    _planner_options(p, lists=False)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", help="many episodes: product of the lists, resumable")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="rom")
    p.add_argument("--profile", default="II", help="comma list of profiles")
    p.add_argument("--L", type=float, default=None)
    p.add_argument("--W", type=float, default=None)
    p.add_argument("--planner", default="mpc", help="comma list of mpc, qp")
    p.add_argument("--backend", default="ipopt", help="comma list of backends")
    p.add_argument("--horizon", default="4", help="comma list of N")
    p.add_argument("--seeds", default="0:20", help="A:B (B exclusive) or a comma list")
    p.add_argument("--steps", type=int, default=None)
    _planner_options(p, lists=True)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--engine", choices=("local", "dask"), default="local")
    p.add_argument(
        "--scheduler", default="local-cluster", help="dask scheduler address, or local-cluster"
    )
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("viability", help="full-preview oracle: is each seed crossable?")
    p.add_argument("--profile", default="II")
    p.add_argument("--seeds", default="0:200")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_viability)

    p = sub.add_parser("compare", help="ALIP-MPC against ALIP-QP on one course (main job)")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="mujoco")
    p.add_argument("--profile", default="II")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--L", type=float, default=None)
    p.add_argument("--W", type=float, default=None)
    p.add_argument("--backend", default="ipopt", help="backend of the MPC")
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--no-video", action="store_true", help="skip the MP4 (MuJoCo only)")
    p.add_argument("--ankle", default="off", help="stance-ankle strategy for both planners: off|on")
    _qp_options(p, lists=False)
    p.add_argument("--out", default="runs/compare")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("paper", help="the paper's experiments (Section V): figures + tables")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="mujoco", help="default: mujoco")
    p.add_argument("--config", default=None, help="experiment TOML (default: packaged)")
    p.add_argument("--workers", type=int, default=None, help="default: all cores")
    p.add_argument("--videos", action="store_true", help="MP4 of every MuJoCo episode")
    p.add_argument("--out", default="runs/paper", help="output directory (default: runs/paper)")
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("plot", help="figures of a run directory or a sweep aggregate")
    p.add_argument("dirs", nargs="+", help="run directories (summary.json + steps.csv)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plot)


def _err(msg: str):
    from footstep_opt.cli import UserError

    return UserError(msg)


def _spec_from(args: argparse.Namespace):
    from footstep_opt.experiment import EpisodeSpec

    return EpisodeSpec(
        sim=args.sim,
        profile=args.profile,
        planner=args.planner,
        backend=args.backend,
        horizon=args.horizon,
        seed=args.seed,
        L=args.L,
        W=args.W,
        z_target=args.z_target,
        z_bounds=args.z_bounds,
        stones=args.stones,
        preset=args.preset,
        steps=args.steps,
        approach=args.approach,
        beta_base=args.beta_base,
        ankle=_ankle(args.ankle),
        qp_weights=args.qp_weights,
        qp_target=args.qp_target,
    )


def _ankle(v: str) -> bool:
    if v not in ("on", "off"):
        raise _err(f"--ankle: expected on or off, got {v!r}")
    return v == "on"


def _validate_backend(name: str) -> None:
    from footstep_opt.solvers import BACKENDS

    if name not in BACKENDS and not (name.endswith("-rti") and name[:-4] in BACKENDS):
        valid = ", ".join([*BACKENDS, "sqp-osqp-rti", "sqp-clarabel-rti"])
        raise _err(f"unknown backend {name!r}; valid names: {valid}")


def cmd_run(args: argparse.Namespace) -> int:
    from footstep_opt.experiment import course_for, run_spec
    from footstep_opt.terrain import ProfileError

    if args.planner == "mpc":
        _validate_backend(args.backend)
    _check_qp([args.qp_weights], [args.qp_target])
    spec = _spec_from(args)
    try:
        course = course_for(spec)
        from footstep_opt.experiment import planner_for

        planner_for(spec)  # option errors before any simulation
    except (ProfileError, ValueError) as exc:
        raise _err(str(exc)) from None
    out = Path(args.out)
    render = str(out / "episode.mp4") if args.render else None
    if render and args.sim != "mujoco":
        raise _err("--render needs --sim mujoco")
    res = run_spec(spec, render=render, progress=sys.stderr.isatty(), course=course)
    res.write(out)
    s = res.summary
    fail = s["failure"]
    print(
        f"{s['sim']} {s['profile']} {s['planner']}/{s['backend']} N={s['horizon']} "
        f"seed {s['seed']}: {'completed' if s['completed'] else 'FAILED'} "
        f"{s['steps_completed']}/{s['steps_total']} stones"
        + (f" (step {fail['step']}: {fail['reason']})" if fail else "")
        + (f", RMSE {s['rmse_m']:.4f} m" if s["rmse_m"] is not None else "")
        + f", solve median {s['solve_ms']['median']:.2f} ms"
        if s["solve_ms"]["median"] is not None
        else ""
    )
    if args.plots:
        from footstep_opt import figures

        figures.plot_footprints(res, out / "footprints", course=course)
        figures.plot_timing(res, out / "timing")
        figures.plot_tracking(res, out / "tracking")
        if course.pushes:
            figures.plot_push(res, out / "push", course=course)
    print(f"-> {out / 'summary.json'}, {out / 'steps.csv'}")
    return 0


def _split(v: str | None, cast=str) -> list:
    if v is None:
        return [None]
    try:
        return [cast(x.strip()) for x in str(v).split(",") if x.strip()]
    except ValueError:
        raise _err(f"cannot parse list {v!r}") from None


def cmd_sweep(args: argparse.Namespace) -> int:
    from footstep_opt.experiment import EpisodeSpec, course_for, planner_for
    from footstep_opt.sweep import expand, format_aggregate, parse_seeds, run_sweep
    from footstep_opt.terrain import ProfileError

    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise _err(str(exc)) from None
    planners = _split(args.planner)
    for pl in planners:
        if pl not in ("mpc", "qp"):
            raise _err(f"unknown planner {pl!r} (expected mpc or qp)")
    backends = _split(args.backend)
    if "mpc" in planners:
        for b in backends:
            _validate_backend(b)
    lists = {
        "profile": _split(args.profile),
        "planner": planners,
        "backend": backends,
        "horizon": _split(args.horizon, int),
        "z_target": _split(args.z_target),
        "z_bounds": _split(args.z_bounds),
        "stones": _split(args.stones),
        "ankle": [_ankle(v) for v in _split(args.ankle)],
        "qp_weights": _split(args.qp_weights),
        "qp_target": _split(args.qp_target),
    }
    _check_qp(lists["qp_weights"], lists["qp_target"])
    base = EpisodeSpec(
        sim=args.sim,
        L=args.L,
        W=args.W,
        preset=args.preset,
        steps=args.steps,
        approach=args.approach,
        beta_base=args.beta_base,
    )
    specs = expand(base, seeds, **lists)
    try:  # validate every distinct course and option set once, before running anything
        for s in {(x.profile, x.L, x.W): x for x in specs}.values():
            course_for(s)
        for s in {
            (x.planner, x.z_target, x.z_bounds, x.stones, x.horizon, x.qp_weights, x.qp_target): x
            for x in specs
        }.values():
            planner_for(s)
    except (ProfileError, ValueError) as exc:
        raise _err(str(exc)) from None
    if args.workers < 1:
        raise _err("--workers must be at least 1")
    print(f"{len(specs)} episodes -> {args.out}", file=sys.stderr)
    doc = run_sweep(
        specs,
        args.out,
        workers=args.workers,
        engine=args.engine,
        address=args.scheduler,
        progress=True,
    )
    table = format_aggregate(doc)
    (Path(args.out) / "aggregate.md").write_text(table + "\n")
    print(table)
    print(f"-> {Path(args.out) / 'episodes.csv'}, {Path(args.out) / 'aggregate.json'}")
    return 0


def cmd_viability(args: argparse.Namespace) -> int:
    from footstep_opt.sweep import parse_seeds
    from footstep_opt.terrain import ProfileError, make_course
    from footstep_opt.viability import run_viability

    try:
        seeds = parse_seeds(args.seeds)
        make_course(args.profile, seeds[0])
    except (ProfileError, ValueError) as exc:
        raise _err(str(exc)) from None
    res = run_viability(args.profile, seeds, args.out, workers=args.workers, progress=True)
    n_v = sum(r.viable for r in res)
    n_s = sum(r.viable_strict for r in res)
    print(
        f"{args.profile}: {n_v}/{len(res)} viable, {n_s}/{len(res)} viable with the strict "
        f"bounds -> {Path(args.out) / 'viability.csv'}"
    )
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from footstep_opt import figures

    results = []
    for d in args.dirs:
        if not (Path(d) / "summary.json").exists():
            raise _err(f"{d}: no summary.json (not a run directory)")
        results.append(figures.load_episode(d))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figures.plot_footprints(results, out / "footprints")
    figures.plot_timing(results, out / "timing")
    print(json.dumps([str(p) for p in sorted(out.iterdir())]))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Both planners on the same course and start: table, footprints, timing, video."""
    from footstep_opt import figures
    from footstep_opt.episode import fmt_optional as fo
    from footstep_opt.experiment import EpisodeSpec, course_for, run_spec
    from footstep_opt.terrain import ProfileError

    _validate_backend(args.backend)
    _check_qp([args.qp_weights], [args.qp_target])
    out = Path(args.out)
    common = dict(
        sim=args.sim,
        profile=args.profile,
        seed=args.seed,
        L=args.L,
        W=args.W,
        steps=args.steps,
        ankle=_ankle(args.ankle),
    )
    specs = {
        "ALIP-MPC": EpisodeSpec(planner="mpc", backend=args.backend, **common),
        "ALIP-QP": EpisodeSpec(
            planner="qp", qp_weights=args.qp_weights, qp_target=args.qp_target, **common
        ),
    }
    try:
        course = course_for(specs["ALIP-MPC"])
    except (ProfileError, ValueError) as exc:
        raise _err(str(exc)) from None
    results = {}
    for label, spec in specs.items():
        sub_dir = out / ("mpc" if label == "ALIP-MPC" else "qp")
        video = None
        if args.sim == "mujoco" and not args.no_video and label == "ALIP-MPC":
            video = str(out / "mpc.mp4")
        print(f"{label}: running {args.sim} {course.label} ...", file=sys.stderr)
        res = run_spec(spec, render=video, progress=sys.stderr.isatty(), course=course)
        res.write(sub_dir)
        results[label] = res
    figures.plot_footprints(
        list(results.values()), out / "footprints", course=course, labels=list(results)
    )
    figures.plot_timing(list(results.values()), out / "timing")
    rows = [
        "| planner | completed | stones | failure | RMSE (m) | max err (m) | "
        "solve median (ms) | solve p99 (ms) | real-time factor |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, res in results.items():
        s = res.summary
        f = s["failure"]
        fail = f"step {f['step']}: {f['reason']}" if f else "-"

        rows.append(
            f"| {label} ({s['backend']}) | {s['completed']} | {s['steps_completed']}/"
            f"{s['steps_total']} | {fail} | {fo(s['rmse_m'])} | {fo(s['max_err_m'])} | "
            f"{fo(s['solve_ms']['median'], '{:.2f}')} | {fo(s['solve_ms']['p99'], '{:.2f}')} | "
            f"{fo(s['realtime_factor'], '{:.2f}')} |"
        )
    table = "\n".join(rows)
    qs = results["ALIP-QP"].summary
    note = (
        "ALIP-MPC: the paper's weights, untuned. ALIP-QP: "
        f"--qp-weights {qs.get('qp_weights')} (alpha {qs.get('qp_alpha')}), "
        f"--qp-target {qs.get('qp_target')} (docs/backends.md, 'ALIP-QP tuning protocol')."
    )
    (out / "compare.md").write_text(
        f"{args.sim}, {course.label}, seed {args.seed}\n\n" + table + "\n\n" + note + "\n"
    )
    print(table)
    print(note)
    print(
        f"-> {out}/compare.md, footprints.png, timing.png"
        + (", mpc.mp4" if args.sim == "mujoco" and not args.no_video else "")
    )
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    from footstep_opt.paper import ConfigError, run_paper
    from footstep_opt.terrain import ProfileError

    try:
        rows = run_paper(
            args.out,
            sim=args.sim,
            config=args.config,
            workers=args.workers,
            videos=args.videos,
            progress=True,
        )
    except (ConfigError, ProfileError) as exc:
        raise _err(str(exc)) from None
    print((Path(args.out) / "results.md").read_text())
    print(f"-> {args.out}: results.md, results.csv, fig4..fig8 (PNG, PDF), runs/")
    return 0 if rows else 1
