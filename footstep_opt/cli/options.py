"""Options shared by the episode commands (``run``, ``sweep``, ``compare``, ``paper``)
and their parsing into an :class:`~footstep_opt.experiments.spec.EpisodeSpec`, checked and
built once into an :class:`~footstep_opt.experiments.spec.Episode` (:func:`episode_from`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from footstep_opt.cli.errors import UserError

if TYPE_CHECKING:
    from footstep_opt.experiments.spec import Episode, EpisodeSpec


def planner_options(p: argparse.ArgumentParser, lists: bool) -> None:
    """Add the planner and loop options (lists allowed when ``lists``)."""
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
        "--beta-base",
        type=str if lists else float,
        default=None,
        help="step weight beta^k = base^(4-k) (default 0.5, chosen on ROM tuning courses; "
        "the paper's 10 with --preset paper)" + suffix,
    )
    p.add_argument(
        "--ankle",
        default="off",
        help="MuJoCo: stance-ankle strategy, off (zero ankle torque, the paper's) or on" + suffix,
    )
    model_option(p)
    p.add_argument(
        "--pushes",
        default=None,
        help="random:K:FMIN:FMAX: K seeded random pushes per episode (stones, directions, "
        "magnitudes in [FMIN, FMAX] N, 0.1 s each)",
    )
    qp_options(p, lists)


def model_option(p: argparse.ArgumentParser) -> None:
    """``--model FILE``: the MuJoCo loop's calibrated model (``footstep-opt calibrate``)."""
    p.add_argument(
        "--model",
        default=None,
        help="MuJoCo: model file from footstep-opt calibrate (default: the shipped one)",
    )


def qp_options(p: argparse.ArgumentParser, lists: bool) -> None:
    """Add ``--qp-weights`` and ``--qp-target`` (the ALIP-QP's options)."""
    suffix = " (comma-separated list)" if lists else ""
    p.add_argument(
        "--qp-weights",
        default=None,
        help="ALIP-QP weights: tuned (default; the tuning protocol's, docs/baseline.md), "
        "khadiv (Khadiv et al.'s ratio) or A:B:C:D:E for (z_x, z_y, sigma, u_x, u_y)" + suffix,
    )
    p.add_argument(
        "--qp-target",
        default=None,
        help="ALIP-QP DCM-offset target: stone (the next stone's nominal gait) or gait (the "
        "course's desired average gait, Khadiv et al.'s); default: the tuned selection's" + suffix,
    )


@contextmanager
def as_user_error() -> Iterator[None]:
    """Turn the errors of checking a spec into one-line :class:`UserError` s: a
    :class:`~footstep_opt.experiments.spec.SpecError` prefixed with its option, any other
    ValueError (a bad profile, pushes, planner option) as it is."""
    from footstep_opt.experiments.spec import SpecError

    try:
        yield
    except SpecError as exc:
        raise err(f"{exc.option}: {exc}" if exc.option else str(exc)) from None
    except ValueError as exc:
        raise err(str(exc)) from None


def episode_from(spec: EpisodeSpec, models: dict | None = None) -> Episode:
    """The checked :class:`~footstep_opt.experiments.spec.Episode` of ``spec`` (a one-line
    error otherwise); ``models``: loaded model files shared across calls."""
    from footstep_opt.experiments.spec import prepare

    with as_user_error():
        return prepare(spec, models)


def err(msg: str) -> UserError:
    """A :class:`UserError` to raise (``raise err(...)``)."""
    return UserError(msg)


def spec_from(args: argparse.Namespace) -> EpisodeSpec:
    """The episode spec of ``run``'s parsed arguments (checked by :func:`episode_from`)."""
    from footstep_opt.experiments.spec import EpisodeSpec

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
        ankle=parse_ankle(args.ankle),
        model=args.model,
        pushes=args.pushes,
        qp_weights=args.qp_weights,
        qp_target=args.qp_target,
        trial=getattr(args, "trial", 0),
    )


def parse_ankle(v: str) -> bool:
    """``--ankle on|off`` as a bool (a :class:`UserError` for anything else)."""
    if v not in ("on", "off"):
        raise err(f"--ankle: expected on or off, got {v!r}")
    return v == "on"


def qp_solver_option(p: argparse.ArgumentParser) -> None:
    """``--qp-solver NAME`` of ``run`` and ``sweep``: the MPC backends' QP solver."""
    p.add_argument(
        "--qp-solver",
        default=None,
        help="QP solver of the QP-based MPC backends (osqp, clarabel, daqp, or any "
        "installed qpsolvers one): --backend sqp-osqp --qp-solver daqp runs sqp-daqp",
    )


def with_qp_solver(backend: str, qp_solver: str | None) -> str:
    """``backend`` on ``qp_solver`` (unchanged when None); a one-line error otherwise."""
    if qp_solver is None:
        return backend
    from footstep_opt.solvers import on_qp_solver

    try:
        return on_qp_solver(backend, qp_solver)
    except ValueError as exc:
        raise err(f"--qp-solver: {exc}") from None


def split_list(v: str | None, cast: Callable[[str], Any] = str, name: str = "list") -> list:
    """A comma-separated option as a list (``[None]`` when the option was not given);
    ``name`` (the option) is where an error says it is."""
    if v is None:
        return [None]
    try:
        out = [cast(x.strip()) for x in str(v).split(",") if x.strip()]
    except ValueError:
        raise err(f"{name}: cannot parse the list {v!r}") from None
    if not out:
        raise err(f"{name}: empty list {v!r}")
    return out


def _int_in(text: str, lo: int, hi: int) -> int:
    """``text`` as an integer in ``lo .. hi`` (inclusive), else argparse's type error."""
    try:
        k = int(text)
    except ValueError:
        msg = f"expected an integer in {lo}..{hi}, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    if not lo <= k <= hi:
        raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}, got {k}")
    return k


def trial_count(text: str) -> int:
    """``--trials K``: an integer in ``1 .. MAX_TRIALS`` (argparse type)."""
    from footstep_opt.closed_loop import MAX_TRIALS

    return _int_in(text, 1, MAX_TRIALS)


def trial_number(text: str) -> int:
    """``--trial T``: an integer in ``0 .. MAX_TRIALS - 1`` (argparse type)."""
    from footstep_opt.closed_loop import MAX_TRIALS

    return _int_in(text, 0, MAX_TRIALS - 1)


TRIAL_HELP = (
    "seeded perturbation of the initial state (ROM: CoM 1 mm, 1 mm/s; MuJoCo: pelvis 1 mm, "
    "5 mm/s; docs/loops.md#trials)"
)


def trial_option(p: argparse.ArgumentParser) -> None:
    """``--trial T`` of ``run`` and ``compare``."""
    p.add_argument(
        "--trial",
        type=trial_number,
        default=0,
        help=f"trial T: 0 the episode itself, 1..999 a {TRIAL_HELP}",
    )


def trials_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--trials K`` of ``sweep``, ``compare`` and ``paper``: trials 0..K-1 of ``what``."""
    p.add_argument(
        "--trials",
        type=trial_count,
        default=None,
        help=f"trials 0..K-1 of {what}, K in 1..1000; trial t > 0: a {TRIAL_HELP}; "
        "outcomes as k/K completed with the Wilson interval",
    )


def check_sizes(args: argparse.Namespace) -> None:
    """The size limits (:mod:`footstep_opt.limits`) of a command's ``--seed``, ``--steps``,
    ``--workers``, ``--walks``, ``--rounds`` and ``--confirm`` (those it has); a
    :class:`UserError` naming the limit."""
    from footstep_opt.limits import (
        MAX_CALIBRATE_WALKS,
        MAX_CONFIRM,
        MAX_SEED,
        MAX_STONES,
        MAX_WORKERS,
    )

    seed = getattr(args, "seed", None)
    if seed is not None and not 0 <= seed <= MAX_SEED:
        raise err(f"--seed: must be in 0..{MAX_SEED}, got {seed}")
    steps = getattr(args, "steps", None)
    if steps is not None and not 1 <= steps <= MAX_STONES:
        raise err(f"--steps: must be in 1..{MAX_STONES}, got {steps}")
    workers = getattr(args, "workers", None)
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise err(f"--workers: must be in 1..{MAX_WORKERS}, got {workers}")
    for name, hi in (("walks", MAX_CALIBRATE_WALKS), ("rounds", MAX_CALIBRATE_WALKS),
                     ("confirm", MAX_CONFIRM)):  # fmt: skip
        v = getattr(args, name, None)
        if isinstance(v, int) and not 1 <= v <= hi:
            raise err(f"--{name}: must be in 1..{hi}, got {v}")
