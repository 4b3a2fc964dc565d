"""Stepping-stone courses: profiles I-IV (Table I), the push test (Table II), profile files.

Geometry (world frame, x forward, y left, metres)
-------------------------------------------------
* The robot starts standing with its feet at ``y = +/- w/2`` (``w = 0.28``), ``x = 0``.
  The first step swings the LEFT foot: the initial stance foot is the right one at
  ``(0, -w/2)``.
* ``approach_steps`` (default 6) unconstrained approach steps follow, with forward steps
  ``L_i = min(0.1 (i + 1), 0.3)``, ``W = 0`` and wide boxes (half sizes 0.2 x 0.1 m).
  Their boxes are not checked for failure; they are targets for the planner.
* Stone ``k`` (1-based) lies at ``p^k = p^(k-1) + [L^k, side_k w + W^k]`` with ``p^0`` the
  last approach target; swing sides alternate over the whole course, starting with +1
  (left). Stone boxes are 0.2 x 0.1 m (half sizes 0.1 x 0.05) centred on ``p^k``.
* ``exit_steps`` (default 2) exit steps follow the last stone, onto an exit strip: targets
  with the approach's wide boxes, forward steps :data:`EXIT_LENGTHS` (0.2 m, then 0: the
  feet side by side), ``W = 0``. The episode is completed only after them and a stand
  (MuJoCo: 1 s upright in double support; ROM: the DCM inside its bounds at the start of
  each exit step and after the last one), so that a plan reaching the last stone in a
  doomed state does not count as a success. Their boxes are not checked (the MuJoCo exit
  strip is one raised box under all of them).

Indices
-------
* *Course step* ``i`` (0-based over ``targets``, approach included): the swing foot of
  step ``i`` lands on ``targets[i]``. This is ``PlannerInput.step``.
* *Stone number* ``k`` (1-based over the stones only): ``targets[approach_steps + k - 1]``.
* *Exit step* ``j`` (1-based): ``targets[approach_steps + n_stones + j - 1]``; a failure
  there is reported as step ``n_stones + j`` (:meth:`Course.failure_step`).
  :class:`Push` ``step`` and the ``step`` column of ``steps.csv`` use stone numbers.

Profile files (TOML)
--------------------
::

    name = "zigzag"
    L = [0.3, 0.3, ...]          # forward step of every stone, m
    W = [0.1, -0.1, ...]         # lateral deviation from the in-place width, m
    approach_steps = 6           # optional
    exit_steps = 2               # optional (0: no exit, the episode ends on the last stone)
    flat = false                 # optional: continuous ground (boxes not checked)

    [[push]]                     # optional, any number
    step = 3                     # stone number (1-based)
    force = [150.0, 0.0]         # (fx, fy) on the CoM / pelvis, N
    t_start = 0.1                # s, relative to the start of that step
    t_end = 0.2

Every malformed file raises :class:`ProfileError` with one message naming the field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.limits import MAX_APPROACH_STEPS, MAX_FILE_BYTES, MAX_PUSHES, MAX_STONES

STEP_WIDTH = 0.28
"""In-place step width ``w`` between foot centres, m."""

STONE_HALF_SIZE = (0.1, 0.05)
"""Half sizes of a stone box (0.2 x 0.1 m), m."""

APPROACH_HALF_SIZE = (0.2, 0.1)
"""Half sizes of the 'wide' approach boxes (0.4 x 0.2 m), m."""

N_STONES = 32
"""Stones per random / constant profile (Table I)."""

EXIT_STEPS = 2
"""Exit steps after the last stone: two steps onto the exit strip (docs/courses.md)."""

EXIT_LENGTHS = (0.2, 0.0)
"""Forward steps of the exit steps, m (a step beyond these has L = 0)."""

EXIT_STAND_S = 1.0
"""Time the MuJoCo robot must then stand upright in double support, s."""

REACH_L = (-0.5, 0.5)
"""Forward step limits ``[L_min, L_max]`` of the ALIP's mechanical limits (21), m
(``alip.ALIPParams``): a stone farther than ``L_max`` plus its box half length (0.1 m)
from the previous one cannot be reached from its nearest edge, and the course is refused."""

REACH_W_OUT = 0.22
"""Outward lateral deviation limit ``W_l_max`` of (23), m: a stone with ``side * W`` above
this plus the box half width (0.05 m) cannot be reached, and the course is refused."""

MIN_LATERAL = 0.1
"""Smallest lateral distance between the feet, m: ``side * (side * w + W) >= MIN_LATERAL``.

It equals ``w + W_l_min`` of the paper's limits (23), so the legs never cross."""

PROFILE_NAMES = ("I", "II", "III", "IV", "push", "flat", "field")
"""Built-in profile names accepted by :func:`make_course`."""

PROFILE_I_L = (0.2, 0.4, 0.55)
PROFILE_I_W = (-0.15, 0.15)


class ProfileError(ValueError):
    """An invalid profile or profile file; the message names the offending field."""


@dataclass(frozen=True)
class CourseKind:
    """Another kind of course than a sequence of stones (stone fields,
    :mod:`footstep_opt.stone_field`, register ``"field"`` when the package is imported):
    ``random(seed)`` builds the profile of the kind's name, ``from_dict(table)`` a course
    from a profile file whose ``kind`` is that name."""

    random: Any
    from_dict: Any


COURSE_KINDS: dict[str, CourseKind] = {}
"""Course kinds by name: a profile name and a profile file's ``kind``."""


# ---------------------------------------------------------------------------------------
# Data classes
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """One footstep target.

    Attributes
    ----------
    index : int
        0-based course step index (approach included) whose swing foot lands here.
    center : (2,) array
        Box centre, world frame, m.
    half_size : (2,) array
        Box half sizes (x, y), m. Stones: (0.1, 0.05); approach targets: (0.2, 0.1).
    side : int
        Swing side of the step landing here: +1 if the left foot lands here, -1 right.
    is_stone : bool
        True for stones, False for approach and exit targets.
    L, W : float
        Nominal step ``[L, side * w + W]`` from the previous target to this one, m.
    is_exit : bool
        True for the exit targets after the last stone.
    """

    index: int
    center: np.ndarray
    half_size: np.ndarray
    side: int
    is_stone: bool
    L: float = 0.0
    W: float = 0.0
    is_exit: bool = False

    def contains(self, p: np.ndarray, tol: float = 1e-3) -> bool:
        """True when world point ``p`` (m) lies in the box, enlarged by ``tol`` (m)."""
        d = np.abs(np.asarray(p, dtype=float) - self.center)
        return bool(np.all(d <= self.half_size + tol))

    @property
    def lower(self) -> np.ndarray:
        """Lower corner of the box, world frame, m."""
        return self.center - self.half_size

    @property
    def upper(self) -> np.ndarray:
        """Upper corner of the box, world frame, m."""
        return self.center + self.half_size


@dataclass(frozen=True)
class Push:
    """A horizontal push on the CoM (ROM) or pelvis (MuJoCo).

    Attributes
    ----------
    step : int
        Stone number (1-based over the stones): the push acts during the step whose swing
        foot lands on stone ``step``.
    force : (2,) tuple
        (fx, fy), world frame, N.
    t_start, t_end : float
        Window relative to that step's start (last touchdown), s.
    """

    step: int
    force: tuple[float, float]
    t_start: float = 0.1
    t_end: float = 0.2


@dataclass
class Course:
    """A complete course: approach targets, stones, pushes and the initial stance.

    Attributes
    ----------
    name : str
        Profile name (``"I"``, ``"II"``, ..., or the ``name`` of a profile file).
    L, W : (n_stones,) arrays
        Stone dimensions of Table I, m.
    approach_steps : int
        Number of unconstrained approach steps before the first stone.
    targets : list[Target]
        Approach targets, then stones, then exit targets, in course-step order.
    pushes : list[Push]
        Pushes, by stone number.
    initial_stance : (2,) array
        World position of the initial stance (right) foot, m.
    initial_swing_foot : (2,) array
        World position of the initial swing (left) foot, m.
    first_swing_side : int
        Swing side of course step 0 (+1: left).
    flat : bool
        Continuous ground: stone boxes are targets for the error but are not checked.
    seed : int or None
        Seed of the random draws (None for deterministic profiles).
    step_width : float
        ``w``, m.
    exit_steps : int
        Exit steps after the last stone (their targets end ``targets``).
    """

    name: str
    L: np.ndarray
    W: np.ndarray
    approach_steps: int = 6
    targets: list[Target] = field(default_factory=list)
    pushes: list[Push] = field(default_factory=list)
    initial_stance: np.ndarray = field(default_factory=lambda: np.array([0.0, -0.14]))
    initial_swing_foot: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.14]))
    first_swing_side: int = 1
    flat: bool = False
    seed: int | None = None
    step_width: float = STEP_WIDTH
    exit_steps: int = 0

    @property
    def stones(self) -> list[Target]:
        """The stone targets only (approach excluded)."""
        return [t for t in self.targets if t.is_stone]

    @property
    def n_stones(self) -> int:
        """Number of stones."""
        return int(len(self.L))

    @property
    def n_steps(self) -> int:
        """Number of course steps (approach + stones)."""
        return len(self.targets)

    @property
    def label(self) -> str:
        """A descriptive label, e.g. ``I_L0.40_W+0.15`` for constant profiles."""
        if self.name in ("I", "flat"):
            return f"{self.name}_L{self.L[0]:.2f}_W{self.W[0]:+.2f}"
        if self.seed is not None:
            return f"{self.name}_seed{self.seed}"
        return self.name

    @property
    def exit_targets(self) -> list[Target]:
        """The exit targets only."""
        return [t for t in self.targets if t.is_exit]

    def exit_index(self, step: int) -> int | None:
        """Exit step number (1-based) of course step ``step`` (0-based), or None."""
        j = step - self.approach_steps - self.n_stones + 1
        return j if 1 <= j <= self.exit_steps else None

    def failure_step(self, step: int) -> int:
        """The ``failure.step`` of course step ``step``: its stone number, 0 during the
        approach, ``n_stones + j`` on exit step ``j`` (and after it)."""
        if step < self.approach_steps:
            return 0
        return min(step - self.approach_steps + 1, self.n_stones + self.exit_steps)

    def stone_index(self, step: int) -> int | None:
        """Stone number (1-based) landed on by course step ``step`` (0-based), or None."""
        k = step - self.approach_steps + 1
        return k if 1 <= k <= self.n_stones else None

    def course_step(self, stone: int) -> int:
        """Course step index (0-based) whose swing foot lands on stone ``stone`` (1-based)."""
        if not 1 <= stone <= self.n_stones:
            raise IndexError(f"stone {stone} out of range 1..{self.n_stones}")
        return self.approach_steps + stone - 1

    def swing_side(self, step: int) -> int:
        """Swing side of course step ``step`` (0-based); valid beyond the last target too."""
        return self.first_swing_side if step % 2 == 0 else -self.first_swing_side

    def pushes_at(self, step: int) -> list[Push]:
        """Pushes acting during course step ``step`` (0-based)."""
        k = self.stone_index(step)
        return [p for p in self.pushes if k is not None and p.step == k]

    def stance_before(self, step: int) -> np.ndarray:
        """Nominal world stance foot position at the start of course step ``step``, m."""
        if step == 0:
            return np.array(self.initial_stance, dtype=float)
        return np.array(self.targets[step - 1].center, dtype=float)

    def landing(
        self, step: int, td: np.ndarray, tol: float, stance: np.ndarray | None = None
    ) -> tuple[np.ndarray, str | None]:
        """``(reference point, failure reason or None)`` of the touchdown ``td`` (world, m)
        of course step ``step`` from the stance foot ``stance``: the target's centre (the
        step position error is measured to it), ``"outside stone"`` when a stone's box
        enlarged by ``tol`` (m) does not hold ``td`` (approach and exit targets, and every
        target of a flat course, are not checked)."""
        tgt = self.targets[step]
        failed = tgt.is_stone and not self.flat and not tgt.contains(td, tol)
        return tgt.center, "outside stone" if failed else None

    def goal_failure(self, touchdowns: list[np.ndarray]) -> str | None:
        """A failure reason once every step is taken, or None: a course of stones has none
        (stone fields check that the goal was reached)."""
        return None

    def truncated(self, n_stones: int) -> Course:
        """A copy with only the first ``n_stones`` stones (pushes beyond them dropped), the
        exit steps laid out after the new last stone."""
        if not 1 <= n_stones <= self.n_stones:
            raise ProfileError(f"steps: need 1..{self.n_stones} stones, got {n_stones}")
        out = build_course(
            self.name,
            self.L[:n_stones].copy(),
            self.W[:n_stones].copy(),
            pushes=[p for p in self.pushes if p.step <= n_stones],
            approach_steps=self.approach_steps,
            flat=self.flat,
            seed=self.seed,
            step_width=self.step_width,
            exit_steps=self.exit_steps,
            reach_check=False,  # checked when this course was built
        )
        return replace(out, initial_stance=self.initial_stance.copy(),
                       initial_swing_foot=self.initial_swing_foot.copy())  # fmt: skip


# ---------------------------------------------------------------------------------------
# Construction
# ---------------------------------------------------------------------------------------


def approach_lengths(n: int) -> np.ndarray:
    """Forward steps of the approach ramp: ``min(0.1 (i + 1), 0.3)``, i = 0..n-1, m."""
    return np.minimum(0.1 * (np.arange(n) + 1.0), 0.3)


def build_course(
    name: str,
    L: np.ndarray,
    W: np.ndarray,
    *,
    pushes: list[Push] | None = None,
    approach_steps: int = 6,
    flat: bool = False,
    seed: int | None = None,
    step_width: float = STEP_WIDTH,
    exit_steps: int = EXIT_STEPS,
    reach_check: bool = True,
) -> Course:
    """Lay out a course from its stone dimensions (see the module docstring).

    Parameters
    ----------
    name : str
        Profile name.
    L, W : (n,) array_like
        Stone dimensions, m.
    pushes : list[Push], optional
        Pushes by stone number.
    approach_steps : int
        Approach steps before the first stone (>= 0).
    flat : bool
        Continuous ground.
    seed : int, optional
        Seed recorded in the course.
    step_width : float
        ``w``, m.
    exit_steps : int
        Exit steps after the last stone (>= 0; see the module docstring).
    reach_check : bool
        Refuse stones beyond the reach limit (:data:`REACH_L`, :data:`REACH_W_OUT`).
        False only for analyses of deliberately unreachable courses (the viability
        oracle's certificates); every user path (names, files, ``--L``/``--W``) checks.

    Raises
    ------
    ProfileError
        On unequal lengths, non-finite values, crossing legs, invalid pushes.
    """
    L = _float_array(L, "L")
    W = _float_array(W, "W")
    approach_steps, exit_steps = _check_layout(L, W, approach_steps, exit_steps)
    pushes = list(pushes or [])
    half_w = 0.5 * step_width
    stance = np.array([0.0, -half_w])
    swing = np.array([0.0, half_w])
    first_side = 1

    targets: list[Target] = []
    prev = stance.copy()
    side = first_side
    for i, Li in enumerate(approach_lengths(approach_steps)):
        c = prev + np.array([Li, side * step_width])
        targets.append(Target(i, c, np.array(APPROACH_HALF_SIZE), side, False, float(Li), 0.0))
        prev, side = c, -side
    for k, (Lk, Wk) in enumerate(zip(L, W, strict=True)):
        lateral = side * step_width + Wk
        _check_stone(k, float(Lk), float(Wk), side, lateral, reach_check)
        c = prev + np.array([Lk, lateral])
        targets.append(
            Target(
                approach_steps + k, c, np.array(STONE_HALF_SIZE), side, True, float(Lk), float(Wk)
            )
        )
        prev, side = c, -side
    n0 = approach_steps + len(L)
    for j in range(exit_steps):
        Lj = EXIT_LENGTHS[j] if j < len(EXIT_LENGTHS) else 0.0
        c = prev + np.array([Lj, side * step_width])
        targets.append(
            Target(n0 + j, c, np.array(APPROACH_HALF_SIZE), side, False, float(Lj), 0.0, True)
        )
        prev, side = c, -side

    for j, p in enumerate(pushes):
        _check_push(p, j, len(L))
    return Course(
        name=name,
        L=L,
        W=W,
        approach_steps=approach_steps,
        targets=targets,
        pushes=pushes,
        initial_stance=stance,
        initial_swing_foot=swing,
        first_swing_side=first_side,
        flat=flat,
        seed=seed,
        step_width=step_width,
        exit_steps=exit_steps,
    )


def _check_layout(
    L: np.ndarray, W: np.ndarray, approach_steps: Any, exit_steps: Any
) -> tuple[int, int]:
    """Refuse unequal or empty stone arrays and bad step counts; the counts as ints."""
    if len(L) != len(W):
        raise ProfileError(f"L and W: unequal lengths ({len(L)} vs {len(W)})")
    if len(L) == 0:
        raise ProfileError("L: at least one stone is needed")
    if isinstance(approach_steps, bool) or not isinstance(approach_steps, int | np.integer):
        raise ProfileError(f"approach_steps: must be an integer, got {approach_steps!r}")
    if not 0 <= approach_steps <= MAX_APPROACH_STEPS:
        raise ProfileError(
            f"approach_steps: must be in 0..{MAX_APPROACH_STEPS}, got {approach_steps}"
        )
    if len(L) > MAX_STONES:
        raise ProfileError(f"L: at most {MAX_STONES} stones, got {len(L)}")
    if isinstance(exit_steps, bool) or not isinstance(exit_steps, int | np.integer):
        raise ProfileError(f"exit_steps: must be an integer, got {exit_steps!r}")
    if not 0 <= exit_steps <= 10:
        raise ProfileError(f"exit_steps: must be in 0..10, got {exit_steps}")
    return int(approach_steps), int(exit_steps)


def _check_stone(k: int, Lk: float, Wk: float, side: int, lateral: float, reach: bool) -> None:
    """Refuse stone ``k`` (0-based; ``Lk``, ``Wk`` m, on the ``side`` foot, lateral step
    ``lateral`` m) when the legs would cross or, with ``reach``, beyond the reach limit."""
    if side * lateral < MIN_LATERAL - 1e-12:
        raise ProfileError(
            f"W[{k}]: W = {Wk:+.3f} m on stone {k + 1} ({'left' if side > 0 else 'right'}"
            f" foot) gives a lateral step of {lateral:+.3f} m: the legs would cross"
            f" (need side*(side*w + W) >= {MIN_LATERAL} m)"
        )
    hx, hy = STONE_HALF_SIZE
    if reach and not REACH_L[0] - hx <= Lk <= REACH_L[1] + hx:
        raise ProfileError(
            f"L[{k}]: L = {Lk:g} m on stone {k + 1} is beyond the reach limit: a stone "
            f"is reachable for L in [{REACH_L[0] - hx:g}, {REACH_L[1] + hx:g}] m (step "
            f"limits L in [{REACH_L[0]:g}, {REACH_L[1]:g}] m (21) plus the {hx:g} m box "
            "half length)"
        )
    if reach and side * Wk > REACH_W_OUT + hy + 1e-12:
        raise ProfileError(
            f"W[{k}]: W = {Wk:+g} m on stone {k + 1} is beyond the reach limit: the "
            f"outward lateral deviation is at most {REACH_W_OUT + hy:g} m (W_l_max = "
            f"{REACH_W_OUT:g} m (23) plus the {hy:g} m box half width)"
        )


def profile_I_cases() -> list[tuple[float, float]]:
    """The six (L, W) combinations of Profile I, m: L in (0.2, 0.4, 0.55), W in (-0.15, 0.15)."""
    return [(Lc, Wc) for Lc in PROFILE_I_L for Wc in PROFILE_I_W]


def push_scenario() -> list[Push]:
    """The four pushes of Table II (stone numbers 5, 10, 15, 20; 0.1 s to 0.2 s)."""
    return [
        Push(5, (150.0, 0.0), 0.1, 0.2),
        Push(10, (-150.0, 0.0), 0.1, 0.2),
        Push(15, (0.0, 75.0), 0.1, 0.2),
        Push(20, (0.0, -75.0), 0.1, 0.2),
    ]


def make_course(name: str, seed: int = 0, L: float | None = None, W: float | None = None) -> Course:
    """Build a course by profile name or from a profile file.

    Parameters
    ----------
    name : str
        ``I``, ``II``, ``III``, ``IV``, ``push``, ``flat``; the name of a file shipped in
        ``footstep_opt/profiles/`` (e.g. ``zigzag``); or a path to a ``.toml`` file.
    seed : int
        Seed of ``numpy.random.default_rng`` for the random profiles II-IV (ignored by the
        others). Draw order: II draws L then W; III draws W; IV draws L (32 each).
    L, W : float, optional
        Constant stone dimensions, m; only for ``I`` (defaults 0.4, 0.15) and ``flat``
        (defaults 0.3, 0.0).

    Raises
    ------
    ProfileError
        Unknown name, L/W given for a profile that does not take them, invalid file.
    """
    if not isinstance(name, str | Path):
        raise ProfileError(f"profile: expected a name or a path, got {name!r}")
    sname = str(name)
    key = _builtin_key(sname)
    if key is None:
        path = _profile_path(sname)
        if path is None:
            raise ProfileError(
                f"profile: unknown profile {sname!r} (expected one of "
                f"{', '.join(PROFILE_NAMES)}, a shipped profile {list_profile_files()}, "
                "or a path to a .toml file)"
            )
        if L is not None or W is not None:
            raise ProfileError("L/W: constant L and W only apply to profiles I and flat")
        return load_profile(path)

    if key in COURSE_KINDS:
        if L is not None or W is not None:
            raise ProfileError("L/W: constant L and W only apply to profiles I and flat")
        return COURSE_KINDS[key].random(seed)
    if key not in ("I", "flat") and (L is not None or W is not None):
        raise ProfileError(f"L/W: profile {key} does not take constant L and W (only I, flat)")
    if key in ("I", "flat"):
        L0 = 0.4 if key == "I" else 0.3
        W0 = 0.15 if key == "I" else 0.0
        Lc = _scalar(L0 if L is None else L, "L")
        Wc = _scalar(W0 if W is None else W, "W")
        n = N_STONES if key == "I" else 20
        return build_course(key, np.full(n, Lc), np.full(n, Wc), flat=key == "flat")
    if key == "push":
        return build_course("push", np.full(24, 0.4), np.zeros(24), pushes=push_scenario())

    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ProfileError(f"seed: must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(seed)
    n = N_STONES
    if key == "II":
        Ls = rng.uniform(0.2, 0.5, n)
        Ws = rng.uniform(-0.15, 0.15, n)
    elif key == "III":
        Ls = np.tile(np.repeat([0.2, 0.5], 8), 2)
        Ws = rng.uniform(-0.15, 0.15, n)
    else:  # IV
        Ls = rng.uniform(0.2, 0.5, n)
        Ws = np.tile(np.repeat([-0.1, 0.1], 8), 2)
    return build_course(key, Ls, Ws, seed=int(seed))


def list_profile_files() -> list[str]:
    """Names (without ``.toml``) of the profile files shipped in ``footstep_opt/profiles``."""
    try:
        d = resources.files("footstep_opt") / "profiles"
        return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))
    except (FileNotFoundError, NotADirectoryError, ModuleNotFoundError):
        return []


def load_profile(path: str | Path) -> Course:
    """Load a profile TOML file (format in the module docstring).

    Raises
    ------
    ProfileError
        Missing file, TOML syntax error, missing/unknown/ill-typed field, unequal lengths,
        crossing legs, a push on a step that does not exist, ``t_end <= t_start``.
    """
    path = Path(path)
    where = f"profile file {path}"
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ProfileError(f"{where}: {size} bytes, larger than the limit {MAX_FILE_BYTES}")
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ProfileError(f"{where}: cannot read ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise ProfileError(
            f"{where}: not a UTF-8 text file (byte 0x{e.object[e.start]:02x} at offset {e.start})"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProfileError(f"{where}: TOML syntax error: {e}") from None
    try:
        kind = data.get("kind", "stones")
        if kind in COURSE_KINDS:
            return COURSE_KINDS[kind].from_dict(data)
        if kind != "stones":
            kinds = ", ".join(repr(k) for k in ("stones", *COURSE_KINDS))
            raise ProfileError(f"kind: must be one of {kinds}, got {kind!r}")
        data = {k: v for k, v in data.items() if k != "kind"}
        return _course_from_dict(data)
    except ProfileError as e:
        raise ProfileError(f"{where}: {e}") from None


# ---------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------

_FILE_KEYS = {"name", "L", "W", "approach_steps", "exit_steps", "push", "flat", "description"}
_PUSH_KEYS = {"step", "force", "t_start", "t_end"}


def _course_from_dict(data: dict[str, Any]) -> Course:
    unknown = sorted(set(data) - _FILE_KEYS)
    if unknown:
        raise ProfileError(
            f"{unknown[0]}: unknown field (allowed: {', '.join(sorted(_FILE_KEYS))})"
        )
    for key in ("name", "L", "W"):
        if key not in data:
            raise ProfileError(f"{key}: missing required field")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ProfileError(f"name: must be a non-empty string, got {name!r}")
    for key in ("L", "W"):
        if not isinstance(data[key], list):
            raise ProfileError(f"{key}: must be an array of numbers, got {data[key]!r}")
    L = _float_array(data["L"], "L")
    W = _float_array(data["W"], "W")
    approach = data.get("approach_steps", 6)
    exit_steps = data.get("exit_steps", EXIT_STEPS)
    flat = data.get("flat", False)
    if not isinstance(flat, bool):
        raise ProfileError(f"flat: must be true or false, got {flat!r}")
    if "description" in data and not isinstance(data["description"], str):
        raise ProfileError("description: must be a string")
    raw_pushes = data.get("push", [])
    if not isinstance(raw_pushes, list):
        raise ProfileError("push: must be an array of tables ([[push]])")
    if len(raw_pushes) > MAX_PUSHES:
        raise ProfileError(f"push: at most {MAX_PUSHES} pushes, got {len(raw_pushes)}")
    pushes = [_push_from_dict(p, j) for j, p in enumerate(raw_pushes)]
    return build_course(
        name.strip(), L, W, pushes=pushes, approach_steps=approach, flat=flat,
        exit_steps=exit_steps,
    )  # fmt: skip


def _push_from_dict(p: Any, j: int) -> Push:
    tag = f"push[{j}]"
    if not isinstance(p, dict):
        raise ProfileError(f"{tag}: must be a table with step, force, t_start, t_end")
    unknown = sorted(set(p) - _PUSH_KEYS)
    if unknown:
        raise ProfileError(f"{tag}.{unknown[0]}: unknown field")
    for key in ("step", "force"):
        if key not in p:
            raise ProfileError(f"{tag}.{key}: missing required field")
    step = p["step"]
    if isinstance(step, bool) or not isinstance(step, int):
        raise ProfileError(f"{tag}.step: must be an integer stone number, got {step!r}")
    force = p["force"]
    if not isinstance(force, list) or len(force) != 2:
        raise ProfileError(f"{tag}.force: must be [fx, fy] in N, got {force!r}")
    f = _float_array(force, f"{tag}.force")
    t0 = _scalar(p.get("t_start", 0.1), f"{tag}.t_start")
    t1 = _scalar(p.get("t_end", 0.2), f"{tag}.t_end")
    return Push(step, (float(f[0]), float(f[1])), t0, t1)


def _check_push(p: Push, j: int, n_stones: int) -> None:
    tag = f"push[{j}]"
    if isinstance(p.step, bool) or not isinstance(p.step, int | np.integer):
        raise ProfileError(f"{tag}.step: must be an integer stone number, got {p.step!r}")
    if not 1 <= p.step <= n_stones:
        raise ProfileError(
            f"{tag}.step: stone {p.step} does not exist (the profile has stones 1..{n_stones})"
        )
    if len(p.force) != 2 or not all(math.isfinite(float(v)) for v in p.force):
        raise ProfileError(f"{tag}.force: must be two finite numbers [fx, fy], N")
    if not (math.isfinite(p.t_start) and math.isfinite(p.t_end)):
        raise ProfileError(f"{tag}.t_start/t_end: must be finite")
    if p.t_start < 0:
        raise ProfileError(f"{tag}.t_start: must be >= 0 s, got {p.t_start}")
    if p.t_end <= p.t_start:
        raise ProfileError(f"{tag}.t_end: must be greater than t_start ({p.t_end} <= {p.t_start})")


def _float_array(values: Any, fieldname: str) -> np.ndarray:
    try:
        seq = list(values)
    except TypeError:
        raise ProfileError(f"{fieldname}: must be an array of numbers") from None
    out = np.empty(len(seq))
    for i, v in enumerate(seq):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise ProfileError(f"{fieldname}[{i}]: must be a number, got {v!r}")
        if not math.isfinite(float(v)):
            raise ProfileError(f"{fieldname}[{i}]: must be finite, got {v!r}")
        out[i] = float(v)
    return out


def _scalar(v: Any, fieldname: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ProfileError(f"{fieldname}: must be a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise ProfileError(f"{fieldname}: must be finite, got {v!r}")
    return float(v)


def _builtin_key(name: str) -> str | None:
    if name.upper() in ("I", "II", "III", "IV"):
        return name.upper()
    if name.lower() in ("push", "flat", "field"):
        return name.lower()
    return None


def _profile_path(name: str) -> Path | None:
    p = Path(name)
    try:
        exists = p.exists()
    except OSError:  # a name too long for a path: not a file
        exists = False
    if p.suffix == ".toml" or exists:
        return p  # load_profile reports a missing file by name
    if name in list_profile_files():
        return Path(str(resources.files("footstep_opt") / "profiles" / f"{name}.toml"))
    return None


# ---------------------------------------------------------------------------------------
# Random pushes (``--pushes random:K:FMIN:FMAX``)
# ---------------------------------------------------------------------------------------

RANDOM_PUSH_WINDOW = (0.1, 0.2)
"""Window of a generated push relative to its step's start, s (0.1 s, as the push test)."""


@dataclass(frozen=True)
class PushSpec:
    """``random:K:FMIN:FMAX``: K pushes per episode, magnitudes in [FMIN, FMAX] N."""

    count: int
    f_min: float
    f_max: float

    @property
    def text(self) -> str:
        return f"random:{self.count}:{self.f_min:g}:{self.f_max:g}"


def parse_pushes(text: str) -> PushSpec:
    """Parse ``random:K:FMIN:FMAX`` (raises ProfileError naming the problem)."""
    parts = str(text).strip().split(":")
    if len(parts) != 4 or parts[0] != "random":
        raise ProfileError(f"--pushes: expected random:K:FMIN:FMAX, got {text!r}")
    try:
        k = int(parts[1])
        lo, hi = float(parts[2]), float(parts[3])
    except ValueError:
        raise ProfileError(
            f"--pushes: K must be an integer and FMIN, FMAX numbers, got {text!r}"
        ) from None
    if not 1 <= k <= MAX_PUSHES:
        raise ProfileError(f"--pushes: K must be in 1..{MAX_PUSHES}, got {k}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi < lo:
        raise ProfileError(f"--pushes: need 0 <= FMIN <= FMAX (N), got {lo:g}, {hi:g}")
    return PushSpec(k, lo, hi)


def random_pushes(spec: PushSpec | str, n_stones: int, seed: int) -> list[Push]:
    """``spec.count`` pushes at distinct random stones, random directions and magnitudes.

    The stones are drawn from ``2 .. n_stones - 1`` (the robot is on the course before the
    first push and can still step after the last), each push acts on
    :data:`RANDOM_PUSH_WINDOW`, its direction is uniform on the circle and its magnitude
    uniform in ``[f_min, f_max]`` N. The draw depends only on ``(seed, spec, n_stones)``, so
    the ROM and MuJoCo episodes of a seed meet the same pushes.
    """
    ps = parse_pushes(spec) if isinstance(spec, str) else spec
    lo_step, hi_step = (2, n_stones - 1) if n_stones >= 3 else (1, n_stones)
    avail = np.arange(lo_step, hi_step + 1)
    if ps.count > len(avail):
        raise ProfileError(
            f"--pushes: {ps.count} pushes need {ps.count} distinct stones, the course has "
            f"{len(avail)} eligible (stones {lo_step}..{hi_step})"
        )
    rng = np.random.default_rng([int(seed), 0x9E3779B1])
    steps = np.sort(rng.choice(avail, size=ps.count, replace=False))
    ang = rng.uniform(0.0, 2.0 * math.pi, ps.count)
    mag = rng.uniform(ps.f_min, ps.f_max, ps.count)
    t0, t1 = RANDOM_PUSH_WINDOW
    return [
        Push(int(s), (float(m * math.cos(a)), float(m * math.sin(a))), t0, t1)
        for s, a, m in zip(steps, ang, mag, strict=True)
    ]


def with_random_pushes(course: Course, spec: PushSpec | str, seed: int) -> Course:
    """A copy of ``course`` with generated pushes added (:func:`random_pushes`)."""
    from dataclasses import replace as _replace

    new = random_pushes(spec, course.n_stones, seed)
    return _replace(course, pushes=[*course.pushes, *new])
