"""``footstep-opt calibrate``: fit the MuJoCo loop's model from randomised flat walking."""

from __future__ import annotations

import argparse
import sys

from footstep_opt.cli.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``calibrate`` to the ``footstep-opt`` parser."""
    p = sub.add_parser(
        "calibrate",
        help="fit the MuJoCo model (planner ALIP, estimator DCM, in-step offset) on flat ground",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the randomised commands")
    p.add_argument("--steps", type=int, default=36, help="commanded steps per walk, 1..1000")
    p.add_argument("--walks", type=int, default=2, help="walks per round, 1..100")
    p.add_argument("--rounds", type=int, default=2, help="walk-and-fit rounds, 1..100")
    p.add_argument("--prior", default=None, help="model file of the first walk")
    p.add_argument(
        "--beta-base",
        type=float,
        default=None,
        help="step weight base of the calibration's planners (default: the paper's 10, "
        "which the shipped model was calibrated with)",
    )
    p.add_argument("--out", required=True, help="model file to write (TOML)")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.calibrate import run_calibrate
    from footstep_opt.sim.calibration import ModelFileError, load_model

    for name in ("steps", "walks", "rounds"):
        if getattr(args, name) < 1:
            raise UserError(f"--{name}: must be at least 1")
    try:
        prior = load_model(args.prior) if args.prior else None
    except ModelFileError as exc:
        raise UserError(f"--prior: {exc}") from None
    kw = {}
    if args.beta_base is not None:
        from footstep_opt.planner import PlannerOptions

        try:  # the planner's own check of the base, before any walk
            PlannerOptions(beta_base=args.beta_base)
        except ValueError as exc:
            raise UserError(f"--{exc}") from None
        kw["beta_base"] = args.beta_base
    try:
        path = run_calibrate(
            args.seed, args.out, progress=True, steps=args.steps, episodes=args.walks,
            iterations=args.rounds, prior=prior, **kw,
        )  # fmt: skip
    except RuntimeError as exc:
        raise UserError(str(exc)) from None
    m = load_model(path)
    f = m.fit
    print(
        f"alip_height {m.alip_height:.4f} m, dcm_height ({m.dcm_height[0]:.4f}, "
        f"{m.dcm_height[1]:.4f}) m; fit on {f.get('steps')} steps: model residual RMS "
        f"({f['residual_rms_m'][0]:.4f}, {f['residual_rms_m'][1]:.4f}) m, from every "
        f"planner call ({f['planner_call_rms_m'][0]:.4f}, {f['planner_call_rms_m'][1]:.4f}) m"
    )
    print(f"-> {path}", file=sys.stderr)
    return 0
