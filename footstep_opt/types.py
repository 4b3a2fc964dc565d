"""Data passed between the simulators (ROM, MuJoCo) and the receding-horizon planner.

Both closed loops build a :class:`PlannerInput` every planner period (40 ms) and receive a
:class:`StepPlan`. World frame: x forward, y left, metres; times in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlannerInput:
    """What the planner is told about the robot at one planner call.

    Attributes
    ----------
    step : int
        0-based index of the step in progress over the whole course (approach steps
        included): the swing foot of this step lands on ``course.targets[step]``.
    t : float
        Time since the start of the current step (last touchdown), s.
    stance_world : (2,) array
        World position of the stance foot centre, m.
    xi : (2,) array
        Measured DCM (2) in the current contact frame, m.
    swing_side : int
        +1 when the left foot swings, -1 when the right foot swings.
    swing_world, swing_vel : (2,) arrays or None
        Horizontal position (m) and velocity (m/s) of the swing foot centre, world frame,
        when the loop has a swing foot with dynamics (MuJoCo); None in the ROM, whose
        swing reaches any target.
    """

    step: int
    t: float
    stance_world: np.ndarray
    xi: np.ndarray
    swing_side: int
    swing_world: np.ndarray | None = None
    swing_vel: np.ndarray | None = None


@dataclass
class StepPlan:
    """The planner's answer.

    Attributes
    ----------
    touchdown_world : (2,) array
        World position where the current swing foot must land, m.
    T : float
        Duration of the current step measured from its start, s (touchdown at ``t = T``).
    u : (N, 2) array
        Planned step positions, each relative to the previous stance foot, m.
    durations : (N,) array
        Planned step durations, s.
    z : (N, 2) array
        Planned initial DCMs of the following steps, m.
    ok : bool
        False when this call's solve failed and the plan is the previous one, shifted.
    solve_ms : float
        Wall time of the solve, ms.
    status : str
        The solve's status (:data:`footstep_opt.solvers.base.STATUSES`): ``"optimal"``, or
        ``"time_limit"`` / ``"node_limit"`` for a ``bnb`` incumbent used as the plan
        (``ok``); a failed status when ``ok`` is False.
    """

    touchdown_world: np.ndarray
    T: float
    u: np.ndarray
    durations: np.ndarray
    z: np.ndarray
    ok: bool = True
    solve_ms: float = 0.0
    status: str = "optimal"
    extra: dict = field(default_factory=dict)
