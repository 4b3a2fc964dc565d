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
    trial_option,
    trials_option,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``compare`` and ``paper`` to the ``footstep-opt`` parser."""
    p = sub.add_parser("compare", help="ALIP-MPC against ALIP-QP on one course (main job)")
    p.add_argument("--sim", choices=("rom", "mujoco"), default="mujoco")
    p.add_argument("--profile", default="II")
    p.add_argument("--seed", type=int, default=0)
    trial_option(p)
    trials_option(p, "both planners (trial 0 is the recorded one; not with --trial)")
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
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes, 1..256 (default: all cores)"
    )
    p.add_argument("--videos", action="store_true", help="MP4 of every MuJoCo episode")
    trials_option(p, "the Profile I and push experiments")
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
    if args.trials is not None and args.trial != 0:
        raise err("--trials: runs trials 0..K-1; not with --trial")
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
            trial=args.trial,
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
    if args.sim == "mujoco" and not args.no_video:
        from footstep_opt.sim.video import wait_for_videos

        wait_for_videos()  # rendered in the background while the ALIP-QP walked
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
    if args.trials is not None and args.trials > 1:
        table += "\n\n" + _compare_trials(
            {"ALIP-MPC": mpc, "ALIP-QP": qp}, results, args.trials, out
        )
    qs = results["ALIP-QP"].summary
    note = (
        f"ALIP-MPC: the paper's alpha, step weight base {BEST_BETA_BASE:g} (chosen on ROM "
        "tuning courses, docs/decisions.md). ALIP-QP: "
        f"--qp-weights {qs.get('qp_weights')} (alpha {qs.get('qp_alpha')}), "
        f"--qp-target {qs.get('qp_target')} (docs/baseline.md, the tuning protocol)."
    )
    trial = f", trial {args.trial}" if args.trial else ""
    (out / "compare.md").write_text(
        f"{args.sim}, {course.label}, seed {args.seed}{trial}\n\n" + table + "\n\n" + note + "\n"
    )
    print(table)
    print(note)
    print(
        f"-> {out}/compare.md, footprints.png, timing.png"
        + (", mpc.mp4" if args.sim == "mujoco" and not args.no_video else "")
        + (", trials.csv" if args.trials is not None and args.trials > 1 else "")
    )
    return 0


def _compare_trials(episodes: dict, results: dict, trials: int, out: Path) -> str:
    """Trials 1..K-1 of both planners (trial 0: ``results``); writes ``out/trials.csv`` (one
    row per planner and trial) and returns the k/K table."""
    import csv
    from dataclasses import replace

    from footstep_opt.analysis.figures import wilson_interval
    from footstep_opt.episode import csv_cells
    from footstep_opt.experiments.spec import run_episode

    rows = []
    for label, episode in episodes.items():
        for t in range(trials):
            if t == 0:
                s = results[label].summary
            else:
                print(f"{label}: trial {t} of {trials - 1} ...", file=sys.stderr)
                s = run_episode(replace(episode, spec=replace(episode.spec, trial=t))).summary
            f = s["failure"]
            rows.append(
                {
                    "planner": label,
                    "trial": t,
                    "completed": bool(s["completed"]),
                    "steps_completed": s["steps_completed"],
                    "failure_step": f["step"] if f else "",
                    "failure": f["reason"] if f else "",
                    "rmse_m": s["rmse_m"],
                }
            )
    with (out / "trials.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(map(csv_cells, rows))  # booleans 0/1, as every CSV of the project
    lines = [
        f"Trials 0..{trials - 1} (trial t > 0: a seeded perturbation of the initial state, "
        "docs/loops.md#trials):",
        "",
        "| planner | completed k/K | 95% CI (Wilson) | failure steps |",
        "|---|---|---|---|",
    ]
    for label in episodes:
        rs = [r for r in rows if r["planner"] == label]
        k = sum(r["completed"] for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        steps = sorted(int(r["failure_step"]) for r in rs if r["failure_step"] != "")
        lines.append(
            f"| {label} | {k}/{len(rs)} | [{lo:.2f}, {hi:.2f}] | "
            + (", ".join(map(str, steps)) or "-")
            + " |"
        )
    return "\n".join(lines)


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
            trials=args.trials,
        )
    except SpecError as exc:  # raised before any episode runs, as the next two
        raise err(f"{exc.option}: {exc}" if exc.option else str(exc)) from None
    except (ConfigError, ProfileError) as exc:
        raise err(str(exc)) from None
    print((Path(args.out) / "results.md").read_text())
    print(f"-> {args.out}: results.md, results.csv, fig4..fig8 (PNG, PDF), runs/")
    return 0 if rows else 1
