"""MuJoCo closed loop: the Digit model walking a :class:`~footstep_opt.terrain.Course`.

Mirrors the reduced-order loop (:mod:`footstep_opt.rom.simulator`) and returns the same
:class:`~footstep_opt.episode.EpisodeResult` (``summary["sim"] == "mujoco"``).

Episode
-------
Standing start (double support, weight shift onto the right foot, unloading of the left
one: ``WalkerConfig.t_settle + t_shift + t_unload`` s), then the course's approach steps,
then the stones. During every step the planner is called at ``t = 0, 40, 80 ... ms`` of
step time (40 simulation ticks of 1 ms) while ``t`` is before the latest planned touchdown
time; ``PlannerInput.step`` is the course step, ``stance_world`` the measured stance sole
centre, ``xi`` the measured DCM (2) in the stance frame. ``planner.reset(course)`` is called
once. Touchdown is the contact event of the swing foot (see
:class:`~footstep_opt.sim.estimation.TouchdownDetector`), not the planned time.

Scene
-----
``course.flat``: the packaged plane at ``z = 0``. Otherwise every stone is a raised box
whose top, at ``stone_height`` above the floor, is the stone's 0.2 x 0.1 m bound box grown by
the foot's half sizes (a 0.235 x 0.08 m foot centred anywhere in the bound box is fully
supported), and an approach strip at the same height carries the standing start and the
approach targets. The floor is ``stone_height`` below the walking surface, more than the
legs can reach, so a missed stone is a fall. The controller walks at ``ground_z =
stone_height``.

Exit: after the last stone the course's exit steps (two) land on the ``exit_strip`` (a
raised box from the back of the exit targets' boxes forward and sideways over the planners'
boxes about them, ``MujocoOptions.exit_half_size`` = 0.5 x 0.2 m half sizes, grown by the
foot, with the approach strip's side margin); the robot
then stands in double support (CoM to the middle of the feet) for
``MujocoOptions.exit_stand`` (1 s). Completion needs it; ``summary["exit"]`` records
``steps``, ``reached``, ``stand_s`` and ``ok``.

Failures (``summary["failure"]``, ``step`` = stone number of the step in progress, 0 during
the standing start and the approach, ``n_stones + j`` on exit step ``j``, ``n_stones +
exit_steps`` while standing after the exit)
-----------------------------------------------------------------------------------------
* ``"outside stone"``: a stone touchdown foot centre outside its box beyond ``box_tol``
  (1 mm; stones only, not on ``course.flat``);
* ``"DCM outside viability bound"``: a step's initial DCM outside ``viability_factor``
  times the bounds (24)-(26) about their centre (as in the ROM loop);
* ``"fell: pelvis height ..."`` (pelvis less than ``WalkerConfig.fall_height`` = 0.55 m above
  the walking surface), ``"fell: torso tilt ..."`` (pelvis z axis more than
  ``WalkerConfig.fall_tilt`` = 0.6 rad from vertical), ``"fell: non-foot contact"`` (any
  robot geom other than a foot touching the environment), ``"fell: self-collision"`` (a
  foot, shin or thigh touching one of the other leg: the contact pairs of ``digit.xml``;
  actuated arms also collide with the torso and thighs, which is not a fall);
* ``"step too long: ..."`` (no touchdown after ``WalkerConfig.max_step_time``);
* ``"simulation unstable: <warnings> at tick k (t = ... s)"``: a MuJoCo warning (bad
  ``qpos``/``qvel``/``qacc``, full contact or constraint buffer; read every tick) or a
  non-finite state. MuJoCo's automatic reset is disabled
  (:func:`~footstep_opt.sim.model.disable_autoreset`): with it, a blow-up silently put the
  robot back at ``qpos0`` and was blamed on something else. ``summary["unstable_tick"]``
  is that tick (None otherwise).

A planner call that raises, returns a non-finite plan or ``ok = False`` is a solver failure:
counted; the last valid plan of the step is kept (the target centre and ``T_des`` when there
is none yet); never fatal.

Pushes: ``course.pushes`` (stone number, world force (fx, fy) N, window relative to that
step's start) are applied at the pelvis origin through ``data.xfrc_applied``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from footstep_opt.alip import ALIPParams, z_bounds_x, z_bounds_y
from footstep_opt.closed_loop import (
    BOX_TOL,
    VIABILITY_FACTOR,
    Perturbation,
    PlannerCalls,
    expand_bounds,
    push_windows,
    trial_of,
)
from footstep_opt.episode import EpisodeResult, StepRecord, build_summary, planner_model
from footstep_opt.planner import PlannerOptions
from footstep_opt.sim import settings
from footstep_opt.sim.model import ARM_MODES, FOOT_HALF, SCENE_XML, DigitModel, actuate_arms
from footstep_opt.sim.settings import WalkerConfig, WBCGains
from footstep_opt.sim.video import VideoRecorder
from footstep_opt.sim.walker import Walker, WalkResult, WalkStep, load_kernels
from footstep_opt.terrain import EXIT_STAND_S, Course
from footstep_opt.types import PlannerInput, StepPlan


def mujoco_alip_params(model: Any = None, mass: float = 47.96) -> ALIPParams:
    """The planner's ALIP for the MuJoCo loop: the calibrated model's ``alip_height``.

    ``model``: a :class:`~footstep_opt.sim.calibration.LoopModel` (None: the shipped
    ``footstep_opt/sim/model.toml``).
    """
    from footstep_opt.sim.calibration import load_model

    m = model if model is not None else load_model()
    return ALIPParams(mass=mass, height=m.alip_height)


@dataclass(frozen=True)
class MujocoOptions:
    """Options of the MuJoCo loop: the scene, the episode rules, the controller and the
    outputs. The controller defaults are those of the loop's tuned settings
    (:data:`footstep_opt.sim.settings.LOOP`, read when the options are built).

    Attributes
    ----------
    stone_height : float
        Height of the stone tops and the approach strip above the floor, m.
    arms : str
        ``"fixed"`` or ``"actuated"`` (default ``LOOP.arms``; :func:`build_scene`).
    strip_back : float
        The approach strip extends this far behind the standing feet, m.
    strip_side : float
        ... and this far beyond the approach boxes (grown by the foot) on both sides, m
        (the approach is unconstrained: the strip must not be what the robot falls off).
    box_tol : float
        Tolerance of the stone-box check, m (:data:`~footstep_opt.closed_loop.BOX_TOL`).
    viability_factor : float
        Initial-DCM bounds (24)-(26) expanded by this factor before they count as a failure
        (:data:`~footstep_opt.closed_loop.VIABILITY_FACTOR`).
    T_des : float
        Fallback step duration when the planner has not given a valid plan yet, s.
    alip : ALIPParams or None
        ALIP parameters of the loop's DCM estimate (2) and viability check (None: the
        robot's mass, ``walker.com_height``). Pass the planner's effective parameters so
        that the planner receives the DCM it models (see ``docs/loops.md``).
    dcm_height : (float, float) or None
        Per-axis heights ``(H_x, H_y)`` (m) of the estimator's DCM
        (:class:`~footstep_opt.sim.estimation.StateEstimator`): the coordinates in which the
        robot's step-to-step map is the planner's ALIP map (identified by ``footstep-opt
        calibrate``). None: the ALIP's own height on both axes.
    walker : WalkerConfig
        Controller timing and fall thresholds (default: ``LOOP.walker_config()``).
    gains : WBCGains or None
        Whole-body controller gains (default: ``LOOP.wbc_gains()``; None: the controller's
        own defaults).
    fps : float
        Video frame rate, 1/s.
    width, height : int
        Video size, pixels.
    trace_every : int
        Trace decimation, ticks.
    exit_stand : float
        After the course's exit steps the robot must stand upright in double support this
        long, s (1 s); courses without exit steps end at the last touchdown.
    exit_half_size : (float, float)
        Half sizes (m) of the box about each exit target that the ``exit_strip`` carries
        (grown by the foot): the planners' box of a non-stone target
        (``PlannerOptions.approach_half_size``), so that every exit foothold a planner may
        choose is fully supported.
    """

    stone_height: float = 0.2
    arms: str = field(default_factory=lambda: settings.LOOP.arms)
    strip_back: float = 0.4
    strip_side: float = 0.25
    box_tol: float = BOX_TOL
    viability_factor: float = VIABILITY_FACTOR
    T_des: float = 0.5
    alip: ALIPParams | None = None
    dcm_height: tuple[float, float] | None = None
    walker: WalkerConfig = field(default_factory=lambda: settings.LOOP.walker_config())
    gains: WBCGains | None = field(default_factory=lambda: settings.LOOP.wbc_gains())
    fps: float = 30.0
    width: int = 640
    height: int = 360
    trace_every: int = 10
    exit_stand: float = EXIT_STAND_S
    exit_half_size: tuple[float, float] = PlannerOptions.approach_half_size


# ---------------------------------------------------------------------------------------
# Scene
# ---------------------------------------------------------------------------------------


def build_scene(
    course: Course, options: MujocoOptions | None = None
) -> tuple[mujoco.MjModel, float]:
    """Compile the scene for ``course``.

    Returns
    -------
    model : mujoco.MjModel
        Robot, floor and (non-flat courses) stones ``stone_1 .. stone_n``, the
        ``approach_strip`` box and (with exit steps) the ``exit_strip`` box, all
        world-body geoms (``contype 1``, ``conaffinity 2``).
    ground_z : float
        Height of the walking surface, m (0 on flat courses).
    """
    o = options or MujocoOptions()
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    if o.arms not in ARM_MODES:
        raise ValueError(f"arms must be one of {ARM_MODES}, got {o.arms!r}")
    if o.arms == "actuated":
        actuate_arms(spec)
    if course.flat:
        return spec.compile(), 0.0
    h = float(o.stone_height)
    wb = spec.worldbody
    fh = np.asarray(FOOT_HALF, dtype=float)
    common = dict(
        type=mujoco.mjtGeom.mjGEOM_BOX, contype=1, conaffinity=2, condim=3,
        friction=[0.8, 0.01, 0.005],
    )  # fmt: skip
    regions = getattr(course, "regions", None)
    if regions is not None:  # a stone field: every stone and both strips
        for r in regions:
            half = np.asarray(r.half, dtype=float) + fh
            name = "approach_strip" if r.id == 0 else (
                "exit_strip" if r is regions[-1] else f"stone_{r.id}"
            )  # fmt: skip
            wb.add_geom(
                name=name,
                size=[half[0], half[1], 0.5 * h],
                pos=[r.center[0], r.center[1], 0.5 * h],
                rgba=[0.45 + 0.1 * (r.id % 2), 0.42, 0.35, 1.0],
                **common,
            )
        return spec.compile(), h
    k = 0
    for tgt in course.targets:
        if not tgt.is_stone:
            continue
        k += 1
        half = np.asarray(tgt.half_size, dtype=float) + fh
        shade = 0.45 + 0.1 * (k % 2)
        wb.add_geom(
            name=f"stone_{k}",
            size=[half[0], half[1], 0.5 * h],
            pos=[tgt.center[0], tgt.center[1], 0.5 * h],
            rgba=[shade, 0.42, 0.35, 1.0],
            **common,
        )
    # approach strip: the standing feet and every approach box (grown by the foot)
    pts_lo = [np.asarray(course.initial_stance) - fh, np.asarray(course.initial_swing_foot) - fh]
    pts_hi = [np.asarray(course.initial_stance) + fh, np.asarray(course.initial_swing_foot) + fh]
    for tgt in course.targets:
        if not tgt.is_stone and not tgt.is_exit:
            pts_lo.append(tgt.center - tgt.half_size - fh)
            pts_hi.append(tgt.center + tgt.half_size + fh)
    lo = np.min(pts_lo, axis=0) - np.array([o.strip_back, o.strip_side])
    hi = np.max(pts_hi, axis=0) + np.array([0.0, o.strip_side])
    wb.add_geom(
        name="approach_strip",
        size=[0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.5 * h],
        pos=[0.5 * (hi[0] + lo[0]), 0.5 * (hi[1] + lo[1]), 0.5 * h],
        rgba=[0.5, 0.5, 0.45, 1.0],
        **common,
    )
    # exit strip: from the back of the course's exit boxes (0.2 x 0.1 m half sizes, grown
    # by the foot; it must not reach back under the stones) forward and sideways over every
    # foothold the planners may choose for an exit step (the boxes of half sizes
    # ``exit_half_size`` about the exit targets, grown by the foot), with the approach
    # strip's side margin. Built from the course's boxes alone it ended 0.32 m beyond the
    # last exit target, while the planners' boxes reach 0.5 m beyond it: a foot planned
    # inside its box could land on the strip's edge.
    ex = course.exit_targets
    if ex:
        eh = np.maximum(np.asarray(o.exit_half_size, dtype=float), [t.half_size for t in ex])
        lo = np.min([t.center - eh[j] - fh for j, t in enumerate(ex)], axis=0)
        lo[0] = np.min([t.center[0] - t.half_size[0] - fh[0] for t in ex])
        hi = np.max([t.center + eh[j] + fh for j, t in enumerate(ex)], axis=0)
        lo = lo - [0.0, o.strip_side]
        hi = hi + [0.0, o.strip_side]
        wb.add_geom(
            name="exit_strip",
            size=[0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.5 * h],
            pos=[0.5 * (hi[0] + lo[0]), 0.5 * (hi[1] + lo[1]), 0.5 * h],
            rgba=[0.45, 0.5, 0.45, 1.0],
            **common,
        )
    return spec.compile(), h


# ---------------------------------------------------------------------------------------
# Planner adapter (solver failures, timing)
# ---------------------------------------------------------------------------------------


class _PlannerAdapter:
    """The planner as the walker calls it, with the ROM loop's failure semantics
    (:class:`~footstep_opt.closed_loop.PlannerCalls`): a failed call gives the last valid
    plan of the step, or the target centre and ``T_des`` when there is none yet."""

    def __init__(self, planner: Any, course: Course, T_des: float) -> None:
        self.planner, self.course, self.T_des = planner, course, float(T_des)
        self.calls = PlannerCalls()
        self._step = -1
        self._last: StepPlan | None = None

    def reset(self, course: Course) -> None:
        self.planner.reset(course)

    def plan(self, inp: PlannerInput) -> StepPlan:
        if inp.step != self._step:
            self._step, self._last = inp.step, None
        plan = self.calls.call(self.planner, inp)
        if plan is not None:
            self._last = plan
            return plan
        if self._last is not None:
            return self._last
        c = self.course.targets[min(inp.step, self.course.n_steps - 1)].center
        return StepPlan(
            touchdown_world=np.array(c, dtype=float),
            T=max(self.T_des, inp.t + 1e-3),
            u=np.zeros((1, 2)),
            durations=np.array([self.T_des]),
            z=np.zeros((1, 2)),
            ok=False,
            status="fallback",
        )


# ---------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------
# Episode
# ---------------------------------------------------------------------------------------


def run_mujoco_episode(
    course: Course,
    planner: Any,
    seed: int = 0,
    options: MujocoOptions | None = None,
    render: str | Path | None = None,
    progress: bool = False,
    tick_hook: Any = None,
    perturbation: Perturbation | None = None,
    viewer: bool = False,
) -> EpisodeResult:
    """Run one MuJoCo episode on ``course``.

    Parameters
    ----------
    course : Course
        Approach targets, stones, pushes (``course.flat``: continuous ground).
    planner : object
        ``reset(course)`` and ``plan(PlannerInput) -> StepPlan``; optional ``name``,
        ``backend_name``, ``horizon`` for the summary.
    seed : int
        Recorded in the summary (the simulation is deterministic).
    options : MujocoOptions, optional
    render : path, optional
        Write an MP4 video there (offscreen EGL, OSMesa fallback; RuntimeError if neither).
    progress : bool
        tqdm progress bar on stderr (touchdowns out of ``course.n_steps``).
    tick_hook : callable, optional
        ``tick_hook(walker)`` every tick after the physics step (recording: the walker's
        ``estimate``, ``t_step``, ``step_idx``, ``walking``), e.g. for calibration.
    perturbation : Perturbation, optional
        A trial's offset of the standing state (the ``perturbation`` of
        :class:`~footstep_opt.sim.walker.Walker`); None: trial 0, the unperturbed start.
    viewer : bool
        Show the episode live in MuJoCo's passive viewer, paced to real time
        (:class:`~footstep_opt.sim.viewer.LiveViewer`; raises
        :class:`~footstep_opt.sim.viewer.ViewerError` before the walk when no display
        can show it).

    Returns
    -------
    EpisodeResult
        ``summary`` with the fields of docs/outputs.md (``sim = "mujoco"``; ``sim_s`` includes the
        standing start) plus ``timing_us_per_tick`` (wall time per 1 ms tick and part:
        ``sim`` (MuJoCo's step), ``contacts``, ``estimation``, ``command``, ``qp_build``,
        ``qp_solve``, ``planner``, ``checks``, ``monitor`` (the walker's parts,
        :class:`~footstep_opt.sim.walker.WalkResult`), ``other`` (episode set-up and
        touchdowns), ``total``; the episode's clock starts after the process's one-time
        kernel load, :func:`~footstep_opt.sim.walker.load_kernels`),
        ``wbc_failures``, ``wbc_relaxed``, ``wbc_safe_ticks`` (ticks on which both QP
        solves failed and the WBC's safe command was applied), ``ankle_limit_ticks``
        (single-support ticks with a joint-limit moment on the stance ankle),
        ``unstable_tick``, ``ticks``, ``stone_height_m``, ``ankle_strategy``,
        ``ankle_active_s`` (time with a nonzero ankle CoP offset, s); ``steps`` (approach
        included); ``trace`` (``t``, ``pelvis`` (n, 3), ``com`` (n, 3), ``cop`` (n, 2: the
        ankle strategy's CoP offset from the stance sole centre), world, m, every
        ``trace_every`` ticks); ``errors`` (planner exceptions).
    """
    o = options or MujocoOptions()
    load_kernels()  # once per process, before the episode's clock
    wall0 = time.perf_counter()
    model, ground_z = build_scene(course, o)
    dm = DigitModel(model=model, ground_z=ground_z)
    cfg = o.walker
    if (
        cfg.first_swing != course.first_swing_side
        or abs(cfg.stance_width - course.step_width) > 1e-12
    ):
        cfg = replace(cfg, first_swing=course.first_swing_side, stance_width=course.step_width)
    if o.alip is not None:
        params = replace(o.alip, mass=dm.mass)
    else:
        params = ALIPParams(mass=dm.mass, height=cfg.com_height)
    adapter = _PlannerAdapter(planner, course, o.T_des)
    walker = Walker(
        dm, adapter, params=params, config=cfg, gains=o.gains, dcm_height=o.dcm_height,
        course=course, perturbation=perturbation,
    )  # fmt: skip
    mon = _EpisodeMonitor(course, o, dm, params, tick_hook)
    mon.open(model, render, progress, viewer)
    try:
        stand = float(o.exit_stand) if course.exit_steps > 0 else 0.0
        res = walker.run(
            course.n_steps, callback=mon.tick, on_touchdown=mon.on_touchdown, final_stand=stand
        )
    finally:
        mon.close()
    failure = mon.failure_record(walker, res)
    wall_s = time.perf_counter() - wall0
    summary = build_summary(
        sim="mujoco",
        profile=course.name,
        planner=planner,
        seed=seed,
        trial=trial_of(perturbation),
        records=mon.records,
        steps_total=course.n_stones,
        failure=failure,
        solve_ms=adapter.calls.solve_ms,
        solver_failures=adapter.calls.n_fail,
        sim_s=res.sim_time,
        wall_s=wall_s,
        model=planner_model(planner, params),
        exit_info={
            "steps": int(course.exit_steps),
            "reached": sum(1 for r in mon.records if course.exit_index(r.course_step) is not None),
            "stand_s": round(walker.final_stand_s, 3),
            "ok": bool(failure is None and course.exit_steps > 0),
        },
    )
    if o.dcm_height is not None:
        summary["planner_model"]["dcm_height_m"] = [float(h) for h in o.dcm_height]
    _add_loop_fields(summary, walker, res, wall_s, ground_z)
    calls = adapter.calls
    return EpisodeResult(summary, mon.records, mon.trace(), calls.errors, calls.log,
                         planner_calls=len(calls.solve_ms))  # fmt: skip


def _add_loop_fields(
    summary: dict[str, Any], walker: Walker, res: WalkResult, wall_s: float, ground_z: float
) -> None:
    """The MuJoCo loop's own summary fields: timing per tick, WBC counts, ankle figures."""
    n = max(res.ticks, 1)
    tm = res.timing
    per = {
        "sim": tm["sim"],
        "contacts": tm["contacts"],
        "estimation": tm["estimator"],
        "command": tm["command"],
        "qp_build": tm["wbc_build"],
        "qp_solve": tm["wbc_solve"],
        "planner": tm["planner"],
        "checks": tm["checks"],
        "monitor": tm["monitor"],
    }
    per["other"] = max(wall_s - sum(per.values()), 0.0)
    per["total"] = wall_s
    summary["timing_us_per_tick"] = {k: round(1e6 * v / n, 2) for k, v in per.items()}
    summary["wbc_failures"] = int(res.wbc_failures)
    summary["unstable_tick"] = res.unstable_tick
    summary["wbc_safe_ticks"] = int(getattr(walker.wbc, "safe_count", 0))
    summary["ankle_limit_ticks"] = int(walker.ankle_limit_ticks)
    summary["wbc_relaxed"] = int(getattr(walker.wbc, "relaxed_count", 0))
    summary["ticks"] = int(res.ticks)
    summary["stone_height_m"] = float(ground_z)
    summary["ankle_strategy"] = bool(walker.cfg.ankle_strategy)
    summary["ankle_active_s"] = round(walker.ankle_ticks * walker.dm.dt, 3)


class _EpisodeMonitor:
    """The episode around the walker: the per-tick initial-DCM check and pushes, the step
    records, the trace, the video and the progress bar."""

    def __init__(
        self,
        course: Course,
        options: MujocoOptions,
        dm: DigitModel,
        params: ALIPParams,
        tick_hook: Any,
    ) -> None:
        self.course, self.o, self.tick_hook = course, options, tick_hook
        dt = self.dt = dm.dt
        self.data = dm.data
        self.pelvis = dm.pelvis_body
        # push windows per course step
        self.pushes = {i: push_windows(course.pushes_at(i), dt) for i in range(course.n_steps)}
        self.zx = expand_bounds(z_bounds_x(params), options.viability_factor)
        self.zy = {
            s: expand_bounds(z_bounds_y(params, s), options.viability_factor) for s in (1, -1)
        }
        self.records: list[StepRecord] = []
        self.failure: str | None = None
        """A failure found here (initial DCM), which stops the walker."""
        self.t_start = 0.0
        self.checked = -1
        self.ticks = 0
        self.tr_t: list[float] = []
        self.tr_p: list[np.ndarray] = []
        self.tr_c: list[np.ndarray] = []
        self.tr_cop: list[np.ndarray] = []
        self.video: VideoRecorder | None = None
        self.viewer: Any = None
        self.bar: Any = None

    def open(
        self, model: mujoco.MjModel, render: str | Path | None, progress: bool, viewer: bool
    ) -> None:
        """Start the live viewer (``viewer``), the video (``render``: its path) and the
        progress bar."""
        o = self.o
        if viewer:
            from footstep_opt.sim.viewer import LiveViewer

            self.viewer = LiveViewer(model, self.data)
        self.video = VideoRecorder(model, render, o.fps, o.width, o.height) if render else None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=self.course.n_steps, desc=f"mujoco {self.course.label}",
                            unit="step", file=sys.stderr, leave=False)  # fmt: skip

    def close(self) -> None:
        """Finish the video, the viewer and the progress bar."""
        if self.video is not None:
            self.video.close(wait=False)  # written on in the background: wait_for_videos
        if self.viewer is not None:
            self.viewer.close()
        if self.bar is not None:
            self.bar.close()

    def tick(self, w: Walker, phase_id: int) -> bool:
        """The walker's callback, every tick after the physics step; True stops the walk."""
        if self.tick_hook is not None:
            self.tick_hook(w)
        self.ticks += 1
        n = self.ticks
        dt, d = self.dt, self.data
        if w.walking:
            k = w.step_idx
            if w.t_step == 0.0 and self.checked != k:
                self.checked = k
                self.t_start = (n - 1) * dt
                z0 = w.z0
                lo, hi = self.zx
                ylo, yhi = self.zy[w.side]
                if not np.all(np.isfinite(z0)):
                    self.failure = "non-finite state"
                elif not (lo <= z0[0] <= hi and ylo <= z0[1] <= yhi):
                    self.failure = "DCM outside viability bound"
            # force for the next physics step (step time t_step + dt)
            j = round(w.t_step / dt) + 1
            f = d.xfrc_applied[self.pelvis]
            f[:] = 0.0
            for a, b, F in self.pushes.get(k, ()):
                if a <= j < b:
                    f[0:2] += F
        if n % self.o.trace_every == 0:
            self.tr_t.append(n * dt)
            self.tr_p.append(d.qpos[0:3].copy())
            self.tr_c.append(d.subtree_com[self.pelvis].copy())
            self.tr_cop.append(np.array(w.cop, dtype=float) if w.walking else np.zeros(2))
        if self.video is not None and n % self.video.every == 0:
            self.video.frame(d)
        if self.viewer is not None:
            self.viewer.tick(n)
        return self.failure is not None

    def on_touchdown(self, w: Walker, rec: WalkStep) -> str | None:
        """Record the step; the failure reason of :meth:`Course.landing` (``"outside
        stone"`` when the foot missed its stone; on a field also ``"beyond reach"``)."""
        course = self.course
        i = rec.step
        td = np.asarray(rec.touchdown_world, dtype=float)[:2]
        ref, reason = course.landing(i, td, self.o.box_tol, rec.stance_world[:2])
        failed = reason is not None
        self.records.append(
            StepRecord(
                course_step=i,
                stone=course.stone_index(i),
                side=int(rec.swing_side),
                stone_x=float(ref[0]),
                stone_y=float(ref[1]),
                touchdown_x=float(td[0]),
                touchdown_y=float(td[1]),
                planned_x=float(rec.planned_world[0]),
                planned_y=float(rec.planned_world[1]),
                planned_T=float(rec.planned_T),
                actual_T=float(rec.actual_T),
                z0_x=float(rec.z0[0]),
                z0_y=float(rec.z0[1]),
                err_m=float(np.hypot(*(td - ref))),
                failed=failed,
                stance_x=float(rec.stance_world[0]),
                stance_y=float(rec.stance_world[1]),
                t_start=float(self.t_start),
            )
        )
        if self.bar is not None:
            self.bar.update(1)
        return reason

    def failure_record(self, walker: Walker, res: WalkResult) -> dict[str, Any] | None:
        """``summary["failure"]``: the reason and the stone number of the step in progress."""
        course = self.course
        reason = self.failure if self.failure is not None else res.failure
        if reason is None and course.exit_steps > 0:
            tds = [np.array([r.touchdown_x, r.touchdown_y]) for r in self.records]
            reason = course.goal_failure(tds)
            if reason is not None:
                return {"step": int(course.failure_step(course.n_steps)), "reason": reason}
        if reason is None:
            return None
        if reason in ("outside stone", "beyond reach"):
            k = course.failure_step(self.records[-1].course_step)
        elif walker.walking:
            k = course.failure_step(walker.step_idx)
        elif walker.final:
            k = course.failure_step(course.n_steps)  # standing after the exit
        else:
            k = 0  # standing start
        return {"step": int(k), "reason": str(reason)}

    def trace(self) -> dict[str, np.ndarray]:
        """The trace: ``t`` (s), ``pelvis``, ``com`` (n, 3) and ``cop`` (n, 2), world, m."""
        return {
            "t": np.asarray(self.tr_t),
            "pelvis": np.asarray(self.tr_p).reshape(-1, 3),
            "com": np.asarray(self.tr_c).reshape(-1, 3),
            "cop": np.asarray(self.tr_cop).reshape(-1, 2),
        }
