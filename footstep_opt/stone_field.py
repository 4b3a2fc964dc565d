"""Stone fields: courses where each step may land on any of several stones.

Geometry (world frame, x forward, y left, metres; the robot starts standing at the origin,
feet at ``y = +/- w/2``, facing +x, and swings its left foot first)
--------------------------------------------------------------------------------------
* The **start strip** holds the standing feet and the approach steps (the same
  ``approach_steps`` ramp as the stepping-stone profiles, unchecked targets on it).
* The **field**: stones (boxes, any sizes) between the start strip and ``goal_x``.
* The **exit strip** begins at ``goal_x``. The field is crossed when the last two
  touchdowns (both feet) lie on the exit strip and the DCM is then inside its bounds.
* A step of the field or of the exit fails when its touchdown (foot centre) lies on no
  stone and on neither strip (with the loops' ``box_tol``).

The planner's **gait** is the course's ``targets``: after the approach, ``n_field`` steps of
``gait_length`` forward at ``y = side * w / 2`` (the gait toward the goal that the field
planners track instead of stone centres), then :data:`FIELD_EXIT_STEPS` exit steps. Which
stone each step takes is the planner's choice (:mod:`footstep_opt.field_planner`); the
step position error of a step is measured to the centre of the stone it landed on (0 on a
strip), and a field's RMSE is over the steps that landed on field stones.

Files (TOML)
------------
::

    name = "my_field"
    kind = "field"
    goal_x = 4.2                  # m: the exit strip begins here
    gait_length = 0.3             # optional: forward step of the gait, m
    approach_steps = 6            # optional
    start_x = 1.65                # optional: the start strip ends here (default: 0.15 m
                                  # beyond the last approach step)

    [[stone]]
    center = [1.95, 0.14]         # m
    half = [0.1, 0.05]            # half sizes, m

    [[push]]                      # optional; step = field step number (1-based)
    step = 4
    force = [0.0, 60.0]

Profile name ``field`` is :func:`random_field` with the episode's seed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.limits import MAX_FILE_BYTES, MAX_PUSHES, MAX_STONES
from footstep_opt.terrain import (
    APPROACH_HALF_SIZE,
    COURSE_KINDS,
    MIN_LATERAL,
    REACH_L,
    REACH_W_OUT,
    STEP_WIDTH,
    STONE_HALF_SIZE,
    Course,
    CourseKind,
    ProfileError,
    Push,
    Target,
    _check_push,
    _float_array,
    _push_from_dict,
    _scalar,
    approach_lengths,
)

GAIT_LENGTH = 0.3
"""Forward step of the field gait, m (the approach ramp's last step)."""

FIELD_EXIT_STEPS = 4
"""Exit steps of a field's gait: two to reach the exit strip past ``goal_x`` and two of
slack for a planner that took shorter steps on the field."""

STRIP_HALF_Y = 0.6
"""Half width of the start and exit strips, m."""

EXIT_STRIP_LENGTH = 2.0
"""Length of the exit strip beyond ``goal_x``, m."""

START_MARGIN = 0.15
"""Default distance from the last approach step to the end of the start strip, m."""

FIELD_ROWS = 14
"""Rows of a random field (:func:`random_field`)."""


@dataclass(frozen=True)
class Stone:
    """One box a foot may land on (world frame, m); ``id`` 0 is the start strip, 1..n the
    field's stones in file order, n + 1 the exit strip."""

    id: int
    center: np.ndarray
    half: np.ndarray

    @property
    def lower(self) -> np.ndarray:
        return self.center - self.half

    @property
    def upper(self) -> np.ndarray:
        return self.center + self.half

    def contains(self, p: np.ndarray, tol: float = 1e-3) -> bool:
        """True when world point ``p`` (m) lies in the box enlarged by ``tol`` (m)."""
        return bool(np.all(np.abs(np.asarray(p, float) - self.center) <= self.half + tol))


@dataclass
class FieldCourse(Course):
    """A stone field (see the module docstring).

    Attributes
    ----------
    stones_field : list[Stone]
        The field's stones (ids 1..n).
    start_strip, exit_strip : Stone
        The strips (ids 0 and n + 1).
    goal_x : float
        Start of the exit strip, m.
    gait_length : float
        Forward step of the gait, m.
    """

    stones_field: list[Stone] = field(default_factory=list)
    start_strip: Stone | None = None
    exit_strip: Stone | None = None
    goal_x: float = 0.0
    gait_length: float = GAIT_LENGTH

    @property
    def regions(self) -> list[Stone]:
        """Every box a foot may land on: the start strip, the stones, the exit strip."""
        return [self.start_strip, *self.stones_field, self.exit_strip]

    @property
    def label(self) -> str:
        return f"field_seed{self.seed}" if self.seed is not None else self.name

    def landing(
        self, step: int, td: np.ndarray, tol: float, stance: np.ndarray | None = None
    ) -> tuple[np.ndarray, str | None]:
        """``(reference point, failure reason or None)`` of a touchdown ``td`` (world, m) of
        course step ``step``: the centre of the stone it landed on (the touchdown itself on
        a strip). ``"outside stone"`` when it lies on no region (boxes enlarged by ``tol``,
        m); ``"beyond reach"`` when, from the stance foot ``stance``, it is no step the legs
        can take (forward :data:`~footstep_opt.terrain.REACH_L`, lateral toward the swing
        side ``[MIN_LATERAL, w + REACH_W_OUT]``, each widened by ``tol``). Approach steps are
        not checked."""
        td = np.asarray(td, float)
        if step < self.approach_steps:
            return self.targets[step].center, None
        best, dbest = None, math.inf
        for s in self.stones_field:
            if s.contains(td, tol):
                d = float(np.hypot(*(td - s.center)))
                if d < dbest:
                    best, dbest = s, d
        ref = None if best is None else best.center
        if ref is None:
            for strip in (self.exit_strip, self.start_strip):
                if strip.contains(td, tol):
                    ref = td.copy()
                    break
        if ref is None:
            near = min(self.stones_field, key=lambda s: float(np.hypot(*(td - s.center))))
            return near.center, "outside stone"
        if stance is not None and not reachable(stance, td, self.swing_side(step), tol):
            return ref, "beyond reach"
        return ref, None

    def goal_failure(self, touchdowns: list[np.ndarray]) -> str | None:
        """None when the last two touchdowns (world, m) lie beyond ``goal_x``, else the
        failure reason ``"goal not reached"``."""
        if len(touchdowns) >= 2 and all(float(t[0]) >= self.goal_x for t in touchdowns[-2:]):
            return None
        return "goal not reached"

    def truncated(self, n_stones: int) -> Course:
        raise ProfileError("steps: a stone field is crossed whole (no --steps)")


def reachable(stance: np.ndarray, td: np.ndarray, side: int, tol: float = 0.0) -> bool:
    """Whether a touchdown ``td`` is a step the legs can take from the stance foot
    ``stance`` (world, m) with swing side ``side`` (+1 left): forward in
    :data:`~footstep_opt.terrain.REACH_L`, ``side * dy`` in
    ``[MIN_LATERAL, STEP_WIDTH + REACH_W_OUT]``, each widened by ``tol`` (m)."""
    d = np.asarray(td, float) - np.asarray(stance, float)
    lat = side * d[1]
    return bool(
        REACH_L[0] - tol <= d[0] <= REACH_L[1] + tol
        and MIN_LATERAL - tol <= lat <= STEP_WIDTH + REACH_W_OUT + tol
    )


def field_course(
    name: str,
    stones: list[tuple[tuple[float, float], tuple[float, float]]] | np.ndarray,
    goal_x: float,
    *,
    pushes: list[Push] | None = None,
    approach_steps: int = 6,
    gait_length: float = GAIT_LENGTH,
    start_x: float | None = None,
    seed: int | None = None,
    step_width: float = STEP_WIDTH,
) -> FieldCourse:
    """Lay out a stone field from its stones ``[(center, half), ...]`` (world, m).

    Raises
    ------
    ProfileError
        No stones, a non-positive half size, non-finite values, ``goal_x`` not beyond the
        start strip, a stone beyond ``goal_x`` or overlapping the start strip, an invalid push.
    """
    if not isinstance(approach_steps, int) or isinstance(approach_steps, bool):
        raise ProfileError(f"approach_steps: must be an integer, got {approach_steps!r}")
    if not 1 <= approach_steps <= 100:
        raise ProfileError(f"approach_steps: must be in 1..100, got {approach_steps}")
    gait_length = _scalar(gait_length, "gait_length")
    if not 0.1 <= gait_length <= 0.45:
        raise ProfileError(f"gait_length: must be in [0.1, 0.45] m, got {gait_length}")
    if len(stones) == 0:
        raise ProfileError("stone: a field needs at least one [[stone]]")
    if len(stones) > MAX_STONES:
        raise ProfileError(f"stone: at most {MAX_STONES} stones, got {len(stones)}")
    half_w = 0.5 * step_width
    stance = np.array([0.0, -half_w])
    targets: list[Target] = []
    prev, side = stance.copy(), 1
    for i, Li in enumerate(approach_lengths(approach_steps)):
        c = np.array([prev[0] + Li, side * half_w])
        targets.append(Target(i, c, np.array(APPROACH_HALF_SIZE), side, False, float(Li), 0.0))
        prev, side = c, -side
    x_app = float(prev[0])
    start_x = x_app + START_MARGIN if start_x is None else _scalar(start_x, "start_x")
    if start_x < x_app + 0.05:
        raise ProfileError(
            f"start_x: the start strip must hold the approach (end at >= {x_app + 0.05:.2f} m), "
            f"got {start_x}"
        )
    goal_x = _scalar(goal_x, "goal_x")
    if goal_x <= start_x:
        raise ProfileError(
            f"goal_x: must lie beyond the start strip ({start_x:.2f} m), got {goal_x}"
        )
    out = _stones(stones, start_x, goal_x)
    lo_start = -0.5
    start = Stone(
        0,
        np.array([0.5 * (lo_start + start_x), 0.0]),
        np.array([0.5 * (start_x - lo_start), STRIP_HALF_Y]),
    )
    exit_ = Stone(
        len(out) + 1,
        np.array([goal_x + 0.5 * EXIT_STRIP_LENGTH, 0.0]),
        np.array([0.5 * EXIT_STRIP_LENGTH, STRIP_HALF_Y]),
    )
    # The gait toward the goal: field steps until the goal is within one step, then exits.
    n_field = max(1, math.ceil((goal_x - x_app) / gait_length) - 1)
    L = np.full(n_field, gait_length)
    for k in range(n_field):
        c = np.array([prev[0] + gait_length, side * half_w])
        targets.append(
            Target(approach_steps + k, c, np.array(STONE_HALF_SIZE), side, True, gait_length, 0.0)
        )
        prev, side = c, -side
    for j in range(FIELD_EXIT_STEPS):
        x = (
            max(prev[0] + gait_length, goal_x + 0.15)
            if j == 0
            else prev[0] + (gait_length if j < FIELD_EXIT_STEPS - 1 else 0.0)
        )
        c = np.array([x, side * half_w])
        targets.append(
            Target(
                approach_steps + n_field + j, c, np.array(APPROACH_HALF_SIZE), side, False,
                float(x - prev[0]), 0.0, True,
            )
        )  # fmt: skip
        prev, side = c, -side
    pushes = list(pushes or [])
    for j, p in enumerate(pushes):
        _check_push(p, j, n_field)
    return FieldCourse(
        name=name,
        L=L,
        W=np.zeros(n_field),
        approach_steps=approach_steps,
        targets=targets,
        pushes=pushes,
        initial_stance=stance,
        initial_swing_foot=np.array([0.0, half_w]),
        first_swing_side=1,
        flat=False,
        seed=seed,
        step_width=step_width,
        exit_steps=FIELD_EXIT_STEPS,
        stones_field=out,
        start_strip=start,
        exit_strip=exit_,
        goal_x=float(goal_x),
        gait_length=float(gait_length),
    )


def _stones(stones: Any, start_x: float, goal_x: float) -> list[Stone]:
    """The field's stones, checked (ids 1..n in the given order)."""
    out: list[Stone] = []
    for j, (c, h) in enumerate(stones):
        c = _float_array(c, f"stone[{j}].center")
        h = _float_array(h, f"stone[{j}].half")
        if c.shape != (2,) or h.shape != (2,):
            raise ProfileError(f"stone[{j}]: center and half must be [x, y]")
        if np.any(h <= 0) or np.any(h > 1.0):
            raise ProfileError(f"stone[{j}].half: must be in (0, 1] m, got {h.tolist()}")
        if c[0] + h[0] > goal_x + 1e-9 or c[0] - h[0] < start_x - 1e-9:
            raise ProfileError(
                f"stone[{j}]: must lie between the start strip ({start_x:.2f} m) and goal_x "
                f"({goal_x:.2f} m), spans x {c[0] - h[0]:.3f}..{c[0] + h[0]:.3f}"
            )
        out.append(Stone(j + 1, c, h))
    return out


def random_field(
    seed: int,
    rows: int = FIELD_ROWS,
    *,
    gap_prob: float = 0.2,
    distractors: float = 0.6,
    pushes: list[Push] | None = None,
) -> FieldCourse:
    """A seeded random stone field.

    Rows ``r = 1..rows`` lie ``GAIT_LENGTH`` apart after the start strip (x jitter
    U(-0.05, 0.05) m). Each row has a stone in each lane (``y = +/- w/2``, y jitter
    U(-0.08, 0.08) m, x jitter U(-0.04, 0.04) m), each missing with probability
    ``gap_prob`` (gaps), and with probability ``distractors`` one more stone anywhere in
    the row's band (|y| <= 0.4 m) that overlaps no other. Stones are 0.2 x 0.1 m. The draw
    is ``numpy.random.default_rng([seed, 0x5F1E1D])``; the same seed gives the same field.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ProfileError(f"seed: must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([int(seed), 0x5F1E1D])
    half = np.array(STONE_HALF_SIZE)
    x_app = float(np.sum(approach_lengths(6)))
    start_x = x_app + START_MARGIN
    stones: list[tuple[np.ndarray, np.ndarray]] = []

    def free(c: np.ndarray) -> bool:
        return all(np.any(np.abs(c - s) >= 2 * half + 0.02) for s, _ in stones)

    x0 = x_app + GAIT_LENGTH
    for r in range(rows):
        xr = x0 + r * GAIT_LENGTH + rng.uniform(-0.05, 0.05)
        for lane in (1.0, -1.0):
            c = np.array(
                [xr + rng.uniform(-0.04, 0.04), lane * 0.5 * STEP_WIDTH + rng.uniform(-0.08, 0.08)]
            )
            gap = rng.uniform() < gap_prob
            if not gap and free(c):
                stones.append((c, half.copy()))
        if rng.uniform() < distractors:
            c = np.array([xr + rng.uniform(-0.1, 0.1), rng.uniform(-0.4, 0.4)])
            if free(c):
                stones.append((c, half.copy()))
    stones = [(c, h) for c, h in stones if c[0] - h[0] >= start_x]
    goal_x = x0 + rows * GAIT_LENGTH
    return field_course(
        "field", [(tuple(c), tuple(h)) for c, h in stones], goal_x, pushes=pushes, seed=int(seed)
    )


_FIELD_KEYS = {
    "name", "kind", "goal_x", "gait_length", "approach_steps", "start_x", "stone", "push",
    "description",
}  # fmt: skip


def field_from_dict(data: dict[str, Any]) -> FieldCourse:
    """A :class:`FieldCourse` from a parsed TOML table (format in the module docstring)."""
    unknown = sorted(set(data) - _FIELD_KEYS)
    if unknown:
        raise ProfileError(
            f"{unknown[0]}: unknown field of a stone field "
            f"(allowed: {', '.join(sorted(_FIELD_KEYS))})"
        )
    for key in ("name", "goal_x", "stone"):
        if key not in data:
            raise ProfileError(f"{key}: missing required field")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ProfileError(f"name: must be a non-empty string, got {name!r}")
    raw = data["stone"]
    if not isinstance(raw, list):
        raise ProfileError("stone: must be an array of tables ([[stone]])")
    stones = []
    for j, s in enumerate(raw):
        if not isinstance(s, dict):
            raise ProfileError(f"stone[{j}]: must be a table with center and half")
        bad = sorted(set(s) - {"center", "half"})
        if bad:
            raise ProfileError(f"stone[{j}].{bad[0]}: unknown field (allowed: center, half)")
        for key in ("center", "half"):
            if key not in s:
                raise ProfileError(f"stone[{j}].{key}: missing required field")
            if not isinstance(s[key], list) or len(s[key]) != 2:
                raise ProfileError(f"stone[{j}].{key}: must be [x, y] in m, got {s[key]!r}")
        stones.append((s["center"], s["half"]))
    raw_pushes = data.get("push", [])
    if not isinstance(raw_pushes, list):
        raise ProfileError("push: must be an array of tables ([[push]])")
    if len(raw_pushes) > MAX_PUSHES:
        raise ProfileError(f"push: at most {MAX_PUSHES} pushes, got {len(raw_pushes)}")
    if "description" in data and not isinstance(data["description"], str):
        raise ProfileError("description: must be a string")
    pushes = [_push_from_dict(p, j) for j, p in enumerate(raw_pushes)]
    return field_course(
        name.strip(),
        stones,
        data["goal_x"],
        pushes=pushes,
        approach_steps=data.get("approach_steps", 6),
        gait_length=data.get("gait_length", GAIT_LENGTH),
        start_x=data.get("start_x"),
    )


def field_to_toml(course: FieldCourse) -> str:
    """The TOML text of a field (loads back to the same stones, goal and pushes)."""
    lines = [
        f'name = "{course.name}"',
        'kind = "field"',
        f"goal_x = {course.goal_x!r}",
        f"gait_length = {course.gait_length!r}",
        f"approach_steps = {course.approach_steps}",
        f"start_x = {float(course.start_strip.upper[0])!r}",
    ]
    for s in course.stones_field:
        lines += [
            "",
            "[[stone]]",
            f"center = [{float(s.center[0])!r}, {float(s.center[1])!r}]",
            f"half = [{float(s.half[0])!r}, {float(s.half[1])!r}]",
        ]
    for p in course.pushes:
        lines += [
            "",
            "[[push]]",
            f"step = {p.step}",
            f"force = [{float(p.force[0])!r}, {float(p.force[1])!r}]",
            f"t_start = {p.t_start!r}",
            f"t_end = {p.t_end!r}",
        ]
    return "\n".join(lines) + "\n"


def load_field(path: str | Path) -> FieldCourse:
    """Load a stone-field TOML file; raises :class:`ProfileError` naming the field."""
    path = Path(path)
    where = f"field file {path}"
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ProfileError(f"{where}: larger than the limit {MAX_FILE_BYTES} bytes")
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ProfileError(f"{where}: cannot read ({e.strerror or e})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ProfileError(f"{where}: {e}") from None
    try:
        return field_from_dict(data)
    except ProfileError as e:
        raise ProfileError(f"{where}: {e}") from None


COURSE_KINDS["field"] = CourseKind(random=random_field, from_dict=field_from_dict)
