"""The Python API: courses, planners, one planner call, episodes, sweeps, registration.

A small surface over the modules the command line uses, with the same meaning: an episode
run here is the episode ``footstep-opt run`` runs with the same arguments (same course,
planner options, reference approach and loop). docs/api.md has a tutorial.

Units and frames: world frame, x forward, y left, metres; times in seconds; DCMs in the
contact frame of the stance foot (world-aligned, origin at the stance foot centre).

Example::

    from footstep_opt import api

    course = api.load_course("II", seed=3)
    planner = api.make_planner("sqp-osqp", horizon=4)
    plan = api.plan_step(planner, course)          # step 0 from the standing start
    result = api.run_episode(course, "sqp-osqp", steps=4)
    result.summary["completed"], api.step_rows(result)[0]["err_m"]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt import alip
from footstep_opt.closed_loop import PlannerLike
from footstep_opt.episode import EpisodeResult
from footstep_opt.experiments.spec import Episode, EpisodeSpec, planner_for, prepare
from footstep_opt.experiments.spec import run_episode as _run_prepared
from footstep_opt.planner import MPCPlanner, PlannerOptions
from footstep_opt.solvers import backend_patterns, register_backend
from footstep_opt.solvers.engines import qp_solver_names, register_qp_solver
from footstep_opt.terrain import Course, Push, build_course, make_course
from footstep_opt.types import PlannerInput, StepPlan

__all__ = [
    "Course",
    "EpisodeResult",
    "MPCPlanner",
    "PlannerInput",
    "PlannerOptions",
    "Push",
    "StepPlan",
    "backend_names",
    "course_from_arrays",
    "load_course",
    "make_planner",
    "plan_step",
    "qp_solver_names",
    "register_backend",
    "register_qp_solver",
    "run_episode",
    "start_input",
    "step_rows",
    "sweep",
]

PLANNER_FIELDS = ("z_target", "z_bounds", "stones", "preset", "beta_base", "approach",
                  "qp_weights", "qp_target")  # fmt: skip
"""The planner options :func:`make_planner` and :func:`run_episode` take as keywords (the
``run`` options of the same names; None: the default)."""


def backend_names() -> list[str]:
    """Every backend name accepted, as patterns (``sqp-<qp>[-rti]``: ``<qp>`` one of
    :func:`qp_solver_names`), registered ones included."""
    return backend_patterns()


# -- courses ---------------------------------------------------------------------------


def load_course(
    profile: str = "II",
    seed: int = 0,
    L: float | None = None,
    W: float | None = None,
    steps: int | None = None,
) -> Course:
    """A course by profile name or TOML file (the ``--profile`` of the command line).

    Parameters
    ----------
    profile : str
        ``I``, ``II``, ``III``, ``IV``, ``push``, ``flat``, ``field``, a shipped profile
        (``zigzag``, ...) or a path to a ``.toml`` profile (docs/courses.md).
    seed : int
        Seed of the random profiles' draw.
    L, W : float, optional
        The constant step of Profile I and ``flat``, m.
    steps : int, optional
        Only the first ``steps`` stones.

    Raises
    ------
    footstep_opt.terrain.ProfileError
        A bad name, file or value (the message names the field).
    """
    course = make_course(profile, seed, L, W)
    return course.truncated(min(steps, course.n_stones)) if steps is not None else course


def course_from_arrays(
    L: Sequence[float],
    W: Sequence[float],
    name: str = "custom",
    pushes: Sequence[Push] = (),
    approach_steps: int = 6,
    flat: bool = False,
) -> Course:
    """A course from its stones' dimensions (the ``L``, ``W`` of a profile file).

    Parameters
    ----------
    L, W : sequences of float
        Per stone: forward distance from the previous stone and lateral offset from the
        nominal step width (Table I of the paper), m; equal lengths.
    name : str
        The course's name (the summary's ``profile``).
    pushes : sequence of Push
        Pushes by stone number (1-based), world force (N) and window (s of step time).
    approach_steps : int
        Unconstrained approach steps before the first stone.
    flat : bool
        Continuous ground: the stones are targets, not constraints of the loop.

    Raises
    ------
    footstep_opt.terrain.ProfileError
        Unequal lengths, non-finite values, stones out of reach, crossing legs.
    """
    return build_course(
        name, np.asarray(L, float), np.asarray(W, float), pushes=list(pushes),
        approach_steps=approach_steps, flat=flat,
    )  # fmt: skip


# -- planners --------------------------------------------------------------------------


def _spec(
    sim: str,
    planner: str,
    backend: str,
    horizon: int,
    options: dict[str, Any],
    **fields: Any,
) -> EpisodeSpec:
    unknown = sorted(set(options) - set(PLANNER_FIELDS))
    if unknown:
        raise TypeError(
            f"unknown planner option(s) {', '.join(unknown)}; expected {', '.join(PLANNER_FIELDS)}"
        )
    opts = dict(options)
    opts.setdefault("approach", "reference")
    return EpisodeSpec(sim=sim, planner=planner, backend=backend, horizon=horizon, **opts, **fields)


def make_planner(
    backend: str = "ipopt",
    horizon: int = 4,
    planner: str = "mpc",
    sim: str = "rom",
    model: str | None = None,
    **options: Any,
) -> PlannerLike:
    """A planner as the command line builds it for an episode.

    Parameters
    ----------
    backend : str
        MPC backend (:func:`backend_names`); ignored by ``planner="qp"``.
    horizon : int
        N, steps planned ahead (the QP: 1).
    planner : str
        ``"mpc"`` (the N-step ALIP-MPC) or ``"qp"`` (the one-step ALIP-QP baseline).
    sim : str
        The loop the planner is for: ``"rom"`` (the exact ALIP) or ``"mujoco"`` (the ALIP
        and first-step map of the calibrated model, ``model`` or the shipped one).
    model : str, optional
        MuJoCo: a model file of ``footstep-opt calibrate``.
    **options
        :data:`PLANNER_FIELDS`: ``z_target``, ``z_bounds``, ``stones``, ``preset``,
        ``beta_base``, ``approach`` (``"reference"``, the default: the approach steps are
        planned by the reference ALIP-MPC, so every planner meets the first stone from the
        same state; ``"self"``), ``qp_weights``, ``qp_target``.

    Raises
    ------
    ValueError
        An unknown backend or a bad option value (the message names it).
    """
    return planner_for(_spec(sim, planner, backend, horizon, options, model=model))


def start_input(
    course: Course,
    step: int = 0,
    xi: Sequence[float] | None = None,
    t: float = 0.0,
    stance: Sequence[float] | None = None,
) -> PlannerInput:
    """The planner's input at time ``t`` of course step ``step``.

    Parameters
    ----------
    course : Course
    step : int
        Course step (0-based, approach steps included); its swing foot lands on
        ``course.targets[step]``.
    xi : (2,) sequence, optional
        The measured DCM in the stance foot's frame, m. Default: at step 0 the loops'
        standing start (at rest on the right foot, the CoM shifted toward the swing side
        by ``w / (sigma_des + 1)``); at a later step the nominal initial DCM (6), (7) of
        that step's target.
    t : float
        Time since the step started, s.
    stance : (2,) sequence, optional
        World position of the stance foot, m; default: the course's nominal one (the
        initial stance foot, or the previous target's centre).
    """
    if not 0 <= step < course.n_steps:
        raise ValueError(f"step: expected 0..{course.n_steps - 1}, got {step}")
    side = course.swing_side(step)
    p = alip.ALIPParams()
    if xi is None:
        if step == 0:
            xi = (0.0, side * course.step_width / (p.sigma_des + 1.0))
        else:
            tgt = course.targets[step]
            xi = alip.nominal_dcm(
                np.array([tgt.L]), np.array([tgt.W]), np.array([side]), p.sigma_des, p.step_width
            )[0]
    st = course.stance_before(step) if stance is None else np.asarray(stance, float)
    return PlannerInput(int(step), float(t), np.array(st, float), np.array(xi, float), side)


def plan_step(
    planner: PlannerLike,
    course: Course,
    step: int = 0,
    xi: Sequence[float] | None = None,
    t: float = 0.0,
    stance: Sequence[float] | None = None,
) -> StepPlan:
    """One planner call on ``course`` (the arguments are :func:`start_input`'s).

    Starts the planner on ``course`` when it is not on it yet (``planner.reset``); calls on
    the same course keep its warm start, as in an episode. Returns the
    :class:`~footstep_opt.types.StepPlan`: ``touchdown_world`` (m, world), ``T`` (s),
    the planned steps ``u`` (N, 2) (m, each from the previous stance foot), ``durations``
    (s), initial DCMs ``z`` (m), ``ok`` and ``solve_ms``.
    """
    if getattr(planner, "course", None) is not course:
        planner.reset(course)
    return planner.plan(start_input(course, step, xi, t, stance))


# -- episodes --------------------------------------------------------------------------


def run_episode(
    course: Course | str = "II",
    backend: str = "ipopt",
    *,
    sim: str = "rom",
    planner: str | PlannerLike = "mpc",
    horizon: int = 4,
    seed: int = 0,
    steps: int | None = None,
    trial: int = 0,
    model: str | None = None,
    render: str | Path | None = None,
    viewer: bool = False,
    progress: bool = False,
    **options: Any,
) -> EpisodeResult:
    """One closed-loop episode, as ``footstep-opt run`` runs it.

    Parameters
    ----------
    course : Course or str
        A course (:func:`load_course`, :func:`course_from_arrays`) or a profile name / TOML
        path.
    backend, horizon, model, **options
        The planner's (:func:`make_planner`).
    sim : str
        ``"rom"`` (the reduced-order loop) or ``"mujoco"`` (the Digit in MuJoCo).
    planner : str or planner
        ``"mpc"``, ``"qp"``, or a planner object (``reset(course)``, ``plan(PlannerInput)
        -> StepPlan``; e.g. :func:`make_planner`'s, built for the same ``sim``).
    seed : int
        The profile's draw (a name) and the episode's seed.
    steps : int, optional
        Only the first ``steps`` stones.
    trial : int
        0, or a seeded perturbation of the initial state (docs/loops.md#trials).
    render : path, optional
        MuJoCo: write an MP4 video there (offscreen GL: ``MUJOCO_GL=egl`` or ``osmesa``).
    viewer : bool
        MuJoCo: show the episode live (needs a display, :mod:`footstep_opt.sim.viewer`).
    progress : bool
        MuJoCo: a progress bar on stderr.

    Returns
    -------
    EpisodeResult
        ``summary`` (the fields of ``summary.json``, docs/outputs.md), ``steps`` (one
        :class:`~footstep_opt.episode.StepRecord` per touchdown, approach included;
        :func:`step_rows`), ``trace``; ``write(DIR)`` writes ``summary.json`` and
        ``steps.csv``.
    """
    kind = planner if isinstance(planner, str) else "mpc"
    given = None if isinstance(planner, str) else planner
    if isinstance(course, str):
        fields = {"profile": course, "seed": seed, "steps": steps, "trial": trial, "model": model}
        episode = prepare(_spec(sim, kind, backend, horizon, options, **fields))
    else:
        fields = {"profile": "flat", "seed": seed, "trial": trial, "model": model}
        base = prepare(_spec(sim, kind, backend, horizon, options, **fields))
        c = course.truncated(min(steps, course.n_stones)) if steps is not None else course
        episode = Episode(replace(base.spec, profile=c.name, steps=steps), c, base.model,
                          base.params, base.options, base.qp_alpha)  # fmt: skip
    result = _run_prepared(
        episode,
        render=str(render) if render is not None else None,
        progress=progress,
        planner=given,
        viewer=viewer,
    )
    if render is not None:  # the video is written in the background: the file, now
        from footstep_opt.sim.video import wait_for_videos

        wait_for_videos()
    return result


def step_rows(result: EpisodeResult, stones_only: bool = False) -> list[dict[str, Any]]:
    """The step records of an episode as dicts (one per touchdown, the ``steps.csv``
    fields and more: ``course_step``, ``stone`` (1-based, None on approach and exit
    steps), ``touchdown_x``, ``planned_T``, ``err_m``, ``failed``, ...; m, s, world
    frame). ``stones_only``: the stone steps only."""
    recs = result.stone_steps if stones_only else result.steps
    return [asdict(r) for r in recs]


# -- sweeps ----------------------------------------------------------------------------


def sweep(
    out: str | Path,
    *,
    sim: str = "rom",
    profile: Sequence[str] | str = "II",
    planner: Sequence[str] | str = "mpc",
    backend: Sequence[str] | str = "ipopt",
    horizon: Sequence[int] | int = 4,
    seeds: Sequence[int] | range = range(0, 4),
    steps: int | None = None,
    workers: int = 1,
    engine: str = "local",
    scheduler: str = "local-cluster",
    shard: tuple[int, int] | None = None,
    progress: bool = False,
    **options: Any,
) -> dict[str, Any]:
    """A sweep, as ``footstep-opt sweep``: one episode per element of the product of the
    lists and ``seeds``, written to ``out/episodes.csv`` and ``out/aggregate.json``
    (docs/outputs.md; resumable); returns the aggregate (``{"groups": [...]}``).

    ``shard=(i, n)`` runs only shard ``i`` of ``n`` (``--shard i/n``; merge the shard
    folders with ``footstep-opt merge``). ``engine="dask"`` runs on a Dask cluster
    (``scheduler``: its address, or ``local-cluster``; docs/cluster.md). ``options``:
    single values of :data:`PLANNER_FIELDS`.
    """
    from footstep_opt.experiments.spec import prepare_all
    from footstep_opt.experiments.sweep import expand, run_sweep, select_shard, shard_manifest

    def listed(v: Any) -> list:
        return [v] if isinstance(v, str | int) else list(v)

    base = _spec(sim, "mpc", "ipopt", 4, options, steps=steps)
    specs = expand(
        base, list(seeds), profile=listed(profile), planner=listed(planner),
        backend=listed(backend), horizon=listed(horizon),
    )  # fmt: skip
    manifest = None
    if shard is not None:
        manifest = shard_manifest(specs, *shard)
        specs = select_shard(specs, *shard)
    return run_sweep(prepare_all(specs), out, workers=workers, engine=engine,
                     address=scheduler, progress=progress, manifest=manifest)  # fmt: skip
