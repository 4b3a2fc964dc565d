"""What the reduced-order loop (:mod:`footstep_opt.rom`) and the MuJoCo loop
(:mod:`footstep_opt.sim.loop`) share: the planner protocol, the finite-plan check, the
episode rules, the conversion of a course's pushes to tick windows and the seeded
perturbation of an episode's initial state (:class:`Perturbation`, the trials).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from footstep_opt.terrain import Course, Push
from footstep_opt.types import PlannerInput, StepPlan

BOX_TOL = 1e-3
"""Tolerance of the stone-box check, m: a stone touchdown whose foot centre is outside the
stone's box by more than this is the failure ``"outside stone"``."""

VIABILITY_FACTOR = 3.0
"""A step's initial DCM is a failure (``"DCM outside viability bound"``) when it is outside
the viability bounds (24)-(26) expanded by this factor about their centre."""


class PlannerLike(Protocol):
    """What both loops need from a foot-placement planner.

    Optional attributes read for the summary: ``name``, ``backend_name``, ``horizon``.
    """

    def reset(self, course: Course) -> None:
        """Called once at the start of an episode on ``course``."""
        ...

    def plan(self, inp: PlannerInput) -> StepPlan:
        """The plan of the current step from the measured state ``inp``."""
        ...


def plan_is_finite(plan: StepPlan) -> bool:
    """True when ``plan`` can drive a step: a finite touchdown (x, y) and a finite ``T > 0``.

    Anything that is not such a plan (wrong types, missing attributes) gives False.
    """
    try:
        td = np.asarray(plan.touchdown_world, dtype=float)
        return (
            td.shape[0] >= 2
            and bool(np.all(np.isfinite(td[0:2])))
            and math.isfinite(float(plan.T))
            and float(plan.T) > 0
        )
    except (TypeError, ValueError, AttributeError, IndexError):
        return False


def expand_bounds(bounds: tuple[float, float], factor: float) -> tuple[float, float]:
    """``bounds`` (lo, hi) scaled by ``factor`` about their centre."""
    c = 0.5 * (bounds[0] + bounds[1])
    h = 0.5 * (bounds[1] - bounds[0]) * factor
    return c - h, c + h


PushWindow = tuple[int, int, np.ndarray]
"""A push as ticks of step time: ``(first tick, end tick (exclusive), world force (fx, fy)
N)``."""


def push_windows(pushes: Iterable[Push], dt: float) -> list[PushWindow]:
    """The pushes' windows (s of step time) rounded to ticks of ``dt`` s."""
    return [
        (round(q.t_start / dt), round(q.t_end / dt), np.asarray(q.force, dtype=float))
        for q in pushes
    ]


CALL_COLUMNS: tuple[str, ...] = (
    "step",
    "t",
    "stance_x",
    "stance_y",
    "xi_x",
    "xi_y",
    "swing_side",
    "ok",
)
"""Columns of ``calls.csv`` (one row per planner call): the course step (0-based, approach
included), the step time ``t`` (s since the step's touchdown), the stance foot (world, m),
the measured DCM given to the planner (contact frame, m), the swing side (+1 left) and
``ok`` (1: the planner answered with a usable plan, 0: a solver failure)."""


class PlannerCalls:
    """Planner calls with the loops' failure semantics, and their record.

    A call that raises, returns a non-finite plan (:func:`plan_is_finite`) or ``ok = False``
    is a solver failure: counted in ``n_fail``, never raised. Plans marked
    ``extra["approach"]`` come from a reference approach planner, not from the tested one:
    neither counted nor timed.

    Attributes
    ----------
    solve_ms : list[float]
        Per counted call: the plan's ``solve_ms`` when finite and positive, else the wall
        time of the call (ms; also for failed calls).
    errors : list[str]
        The exceptions raised, as ``"step K t=T: Type: message"``.
    n_fail : int
        Solver failures.
    log : list[tuple]
        One row per call, :data:`CALL_COLUMNS`: the state the planner was given and whether
        it answered with a usable plan (``ok``: finite, and ``plan.ok``; reference-approach
        plans count as answered). The recoverability oracle
        (:mod:`footstep_opt.analysis.recovery`) reads it.
    """

    def __init__(self) -> None:
        self.solve_ms: list[float] = []
        self.errors: list[str] = []
        self.n_fail = 0
        self.log: list[tuple[int, float, float, float, float, float, int, int]] = []

    def call(self, planner: PlannerLike, inp: PlannerInput) -> StepPlan | None:
        """``planner.plan(inp)``; None when it gave no usable (finite) plan."""
        t0 = time.perf_counter()
        try:
            plan = planner.plan(inp)
        except Exception as e:  # noqa: BLE001 - the loop never raises
            plan = None
            self.errors.append(f"step {inp.step} t={inp.t:.3f}: {type(e).__name__}: {e}")
        wall_ms = (time.perf_counter() - t0) * 1e3
        valid = plan is not None and plan_is_finite(plan)
        counted = not (valid and getattr(plan, "extra", {}).get("approach"))
        failed = counted and (plan is None or not valid or not plan.ok)
        if failed:
            self.n_fail += 1
        st, xi = inp.stance_world, inp.xi
        self.log.append(
            (
                int(inp.step),
                float(inp.t),
                float(st[0]),
                float(st[1]),
                float(xi[0]),
                float(xi[1]),
                int(inp.swing_side),
                int(not failed),
            )
        )
        if not valid:
            self.solve_ms.append(wall_ms)
            return None
        sm = float(plan.solve_ms)
        if counted:
            self.solve_ms.append(sm if math.isfinite(sm) and sm > 0 else wall_ms)
        return plan


MAX_TRIALS = 1000
"""Largest number of trials per episode (``--trials``); trials are ``0 .. K - 1``."""

ROM_POSITION_OFFSET_M = 1e-3
"""ROM trials: size of the initial CoM offset from the stance foot, m (the DCM moves by the
same amount plus the velocity term). About thirteen orders of magnitude above the rounding
differences of one BLAS kernel against another, so a trial's outcome does not depend on
the CPU's; and small against the task: 1/50 of a stone's 0.05 m half width. It does not
die out (each step's duration is rounded to a 1 ms tick, about 0.5 mm of DCM travel): on
Profile II a trial's initial DCMs and touchdowns stay a few millimetres from trial 0's,
well inside the stones."""

ROM_VELOCITY_OFFSET_MPS = 1e-3
"""ROM trials: size of the initial CoM velocity, m/s (the ALIP starts at rest; this adds
``1/lambda`` ~ 0.3 mm to the initial DCM)."""

MUJOCO_PELVIS_OFFSET_M = 1e-3
"""MuJoCo trials: horizontal offset of the whole standing robot (its pelvis, feet with it)
from the course, m: of the order of the estimator's and the whole-body controller's own
millimetre errors, far below the stones' size."""

MUJOCO_PELVIS_VELOCITY_MPS = 5e-3
"""MuJoCo trials: horizontal pelvis velocity of the initial standing state, m/s (the rest
of the robot starts at rest). The standing controller absorbs it within the 2.1 s standing
start (settle, weight shift, unload) after about 1 mm more of travel (measured 1.06-1.08
mm), so a trial starts its first step 0.7-2 mm from trial 0's pelvis position; on the way
it changes every contact force of the start, so the rounding of the start no longer
decides the outcome."""

_TRIAL_STREAM = 0x545249
"""Third word of a trial's random stream (``np.random.default_rng([seed, trial, it])``),
so that it is independent of the ROM's touchdown-noise stream of the same seed."""


@dataclass(frozen=True)
class Perturbation:
    """A trial's seeded offset of an episode's initial state (horizontal, world axes).

    Trial 0 is the unperturbed episode (:meth:`from_trial` gives None and the loops run
    exactly as without a trial); trial ``t > 0`` draws two independent directions,
    uniform on the circle, from ``np.random.default_rng([seed mod 2^32, t, 0x545249])``
    and has exactly the loop's magnitudes along them: the ROM offsets the CoM from the
    stance foot by :data:`ROM_POSITION_OFFSET_M` and gives it the velocity
    :data:`ROM_VELOCITY_OFFSET_MPS`; the MuJoCo loop shifts the standing robot by
    :data:`MUJOCO_PELVIS_OFFSET_M` and gives the pelvis the velocity
    :data:`MUJOCO_PELVIS_VELOCITY_MPS`. The pushes' timing is not perturbed: it is the
    push test's definition (docs/loops.md#trials).

    Attributes
    ----------
    trial : int
        The trial number (> 0).
    position : (float, float)
        Initial position offset, m.
    velocity : (float, float)
        Initial velocity, m/s.
    """

    trial: int
    position: tuple[float, float]
    velocity: tuple[float, float]

    @classmethod
    def from_trial(cls, sim: str, seed: int, trial: int) -> Perturbation | None:
        """The perturbation of trial ``trial`` of the episode with ``seed`` in loop ``sim``
        (``"rom"`` or ``"mujoco"``); None for trial 0. Raises ValueError for a trial
        outside ``0 .. MAX_TRIALS - 1`` or an unknown loop."""
        trial = check_trial(trial)
        if sim not in ("rom", "mujoco"):
            raise ValueError(f"unknown simulator {sim!r} (expected 'rom' or 'mujoco')")
        if trial == 0:
            return None
        if sim == "rom":
            a_p, a_v = ROM_POSITION_OFFSET_M, ROM_VELOCITY_OFFSET_MPS
        else:
            a_p, a_v = MUJOCO_PELVIS_OFFSET_M, MUJOCO_PELVIS_VELOCITY_MPS
        rng = np.random.default_rng([int(seed) % 2**32, trial, _TRIAL_STREAM])
        th_p, th_v = rng.uniform(0.0, 2.0 * math.pi, 2)
        return cls(
            trial=trial,
            position=(a_p * math.cos(th_p), a_p * math.sin(th_p)),
            velocity=(a_v * math.cos(th_v), a_v * math.sin(th_v)),
        )


def check_trial(trial: object) -> int:
    """``trial`` as an int in ``0 .. MAX_TRIALS - 1`` (ValueError otherwise)."""
    if isinstance(trial, bool) or not isinstance(trial, int | np.integer):
        raise ValueError(f"trial must be an integer, got {trial!r}")
    if not 0 <= int(trial) < MAX_TRIALS:
        raise ValueError(f"trial must be in 0..{MAX_TRIALS - 1}, got {trial}")
    return int(trial)


def trial_of(perturbation: Perturbation | None) -> int:
    """The trial number of a loop's ``perturbation`` argument (0 for None)."""
    return 0 if perturbation is None else int(perturbation.trial)
