"""Sub-commands of whole studies: ``compare`` (the README's main job) and ``paper``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from footstep_opt.cli.options import (
    as_user_error,
    episode_from,
    err,
    model_option,
    parse_ankle,
    qp_options,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``compare`` and ``paper`` to the ``footstep-opt`` parser."""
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
    model_option(p)
    qp_options(p, lists=False)
    p.add_argument("--out", default="runs/compare")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("paper", help="the paper's experiments (Section V): figures + tables")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="mujoco", help="default: mujoco")
    p.add_argument("--config", default=None, help="experiment TOML (default: packaged)")
    p.add_argument("--workers", type=int, default=None, help="default: all cores")
    p.add_argument("--videos", action="store_true", help="MP4 of every MuJoCo episode")
    model_option(p)
    p.add_argument("--out", default="runs/paper", help="output directory (default: runs/paper)")
    p.set_defaults(func=cmd_paper)


def cmd_compare(args: argparse.Namespace) -> int:
    """Both planners on the same course and start: table, footprints, timing, video."""
    from footstep_opt.analysis import figures
    from footstep_opt.episode import fmt_optional as fo
    from footstep_opt.experiments.spec import EpisodeSpec, run_episode
    from footstep_opt.planner import BEST_BETA_BASE

    out = Path(args.out)
    mpc = episode_from(
        EpisodeSpec(
            planner="mpc",
            backend=args.backend,
            model=args.model,
            sim=args.sim,
            profile=args.profile,
            seed=args.seed,
            L=args.L,
            W=args.W,
            steps=args.steps,
            ankle=parse_ankle(args.ankle),
        )
    )
    with as_user_error():  # both planners on the same course, built once
        qp = mpc.with_planner(planner="qp", qp_weights=args.qp_weights, qp_target=args.qp_target)
    course = mpc.course
    results = {}
    for label, episode in {"ALIP-MPC": mpc, "ALIP-QP": qp}.items():
        sub_dir = out / ("mpc" if label == "ALIP-MPC" else "qp")
        video = None
        if args.sim == "mujoco" and not args.no_video and label == "ALIP-MPC":
            video = str(out / "mpc.mp4")
        print(f"{label}: running {args.sim} {course.label} ...", file=sys.stderr)
        res = run_episode(episode, render=video, progress=sys.stderr.isatty())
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
        f"ALIP-MPC: the paper's alpha, step weight base {BEST_BETA_BASE:g} (chosen on ROM "
        "tuning courses, docs/decisions.md). ALIP-QP: "
        f"--qp-weights {qs.get('qp_weights')} (alpha {qs.get('qp_alpha')}), "
        f"--qp-target {qs.get('qp_target')} (docs/baseline.md, the tuning protocol)."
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
    from footstep_opt.experiments.paper import ConfigError, run_paper
    from footstep_opt.experiments.spec import SpecError
    from footstep_opt.terrain import ProfileError

    try:
        rows = run_paper(
            args.out,
            model=args.model,
            sim=args.sim,
            config=args.config,
            workers=args.workers,
            videos=args.videos,
            progress=True,
        )
    except SpecError as exc:  # raised before any episode runs, as the next two
        raise err(f"{exc.option}: {exc}" if exc.option else str(exc)) from None
    except (ConfigError, ProfileError) as exc:
        raise err(str(exc)) from None
    print((Path(args.out) / "results.md").read_text())
    print(f"-> {args.out}: results.md, results.csv, fig4..fig8 (PNG, PDF), runs/")
    return 0 if rows else 1
