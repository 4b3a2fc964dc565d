"""Sub-command ``tune``: the ALIP-QP tuning protocol (:mod:`footstep_opt.experiments.tune`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune", help="ALIP-QP tuning protocol: weights and target rule on the tuning set"
    )
    p.add_argument("--out", required=True, help="output directory (alip_qp_tuned.json)")
    p.add_argument("--workers", type=int, default=1, help="processes of every stage, 1..256")
    p.add_argument(
        "--confirm", type=int, default=3, help="ROM-best candidates run on MuJoCo, 1..100"
    )
    p.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo confirmation")
    for name in ("sigma", "position", "lateral"):
        p.add_argument(f"--grid-{name}", default=None, help="comma list (default: full grid)")
    p.add_argument("--grid-target", default=None, help="comma list of stone, gait")
    p.set_defaults(func=cmd_tune)


def _relative_out(argv: list[str]) -> list[str]:
    """``argv`` with the ``--out`` directory relative to the working directory: the command
    recorded in ``alip_qp_tuned.json`` names no path of the machine it ran on."""
    out = list(argv)
    for i, a in enumerate(out):
        if a == "--out" and i + 1 < len(out):
            out[i + 1] = os.path.relpath(out[i + 1])
        elif a.startswith("--out="):
            out[i] = "--out=" + os.path.relpath(a[len("--out=") :])
    return out


def cmd_tune(args: argparse.Namespace) -> int:
    from footstep_opt.cli.errors import UserError
    from footstep_opt.experiments.tune import format_scores, run_tune

    grid = {}
    for name in ("sigma", "position", "lateral"):
        v = getattr(args, f"grid_{name}")
        if v is not None:
            try:
                grid[name] = [float(x) for x in v.split(",") if x.strip()]
            except ValueError:
                raise UserError(
                    f"--grid-{name}: expected a comma list of numbers, got {v!r}"
                ) from None
            if not grid[name] or any(not x >= 0 for x in grid[name]):
                raise UserError(f"--grid-{name}: expected numbers >= 0, got {v!r}")
    if args.grid_target is not None:
        grid["target"] = [x.strip() for x in args.grid_target.split(",") if x.strip()]
        if not grid["target"] or not set(grid["target"]) <= {"stone", "gait"}:
            raise UserError(f"--grid-target: expected stone and/or gait, got {args.grid_target!r}")
    if args.workers < 1 or args.confirm < 1:
        raise UserError("--workers and --confirm must be at least 1")
    argv = sys.argv[1:] if sys.argv[1:2] == ["tune"] else ["tune", "--out", args.out]
    doc = run_tune(
        args.out,
        grid=grid,
        confirm=args.confirm,
        mujoco=not args.no_mujoco,
        workers=args.workers,
        progress=True,
        command=" ".join(["footstep-opt", *_relative_out(argv)]),
    )
    table = format_scores(doc)
    out = Path(args.out)
    (out / "tune.md").write_text(table + "\n")
    print(table)
    sel = doc["selected"]
    print(
        f"selected: --qp-weights {':'.join(f'{a:g}' for a in sel['alpha'])} "
        f"--qp-target {sel['qp_target']}"
    )
    print(f"-> {out / 'alip_qp_tuned.json'} (copy to footstep_opt/data/ to make it the default)")
    return 0
