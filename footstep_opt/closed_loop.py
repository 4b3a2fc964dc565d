"""What the reduced-order loop (:mod:`footstep_opt.rom`) and the MuJoCo loop
(:mod:`footstep_opt.sim.loop`) share: the planner protocol, the finite-plan check, the
episode rules and the conversion of a course's pushes to tick windows.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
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
    """

    def __init__(self) -> None:
        self.solve_ms: list[float] = []
        self.errors: list[str] = []
        self.n_fail = 0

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
        if counted and (plan is None or not valid or not plan.ok):
            self.n_fail += 1
        if not valid:
            self.solve_ms.append(wall_ms)
            return None
        sm = float(plan.solve_ms)
        if counted:
            self.solve_ms.append(sm if math.isfinite(sm) and sm > 0 else wall_ms)
        return plan
