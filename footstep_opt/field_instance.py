"""Region-choice instances: the MPC (13)-(17) where step k may land on any of several boxes.

A :class:`FieldInstance` is a :class:`~footstep_opt.instance.ProblemInstance` in ``exact``
stone mode (``u_des`` the increments between the gait's footholds, the position cost on
the touchdowns' distance to the gait) together with, for every step ``k`` of the horizon,
the candidate boxes ``B_kj`` its touchdown may take. With a binary ``b_kj`` per candidate,
the problem is

    min (13)  s.t. (14), (16), (17),  sum_j b_kj = 1,
                   b_kj = 1  =>  p^k in B_kj,      p^k = sum_{i<=k} u^i

(``p^k`` the k-th touchdown relative to the current stance foot). A choice ``a`` of one
candidate per step gives back an ordinary instance (:meth:`FieldInstance.assign`) whose
step boxes are the chosen ones. Boxes are stored as exact mode's ``u_min``/``u_max``
(contact frame, m): the box of step k is ``anchor_k - u_des^k + [u_min, u_max]`` relative to
the stance foot, with ``anchor_k = sum_{i<=k} u_des^i`` the gait's k-th foothold.

Consecutive footholds must also be a step the legs can take (:func:`compatible`): forward
``[REACH_L]`` and lateral, toward the swing side, ``[MIN_LATERAL, MAX_LATERAL]`` (the
paper's limits (21)-(23) about the in-place width). A choice whose boxes admit no such step
is refused before any QP.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from footstep_opt.instance import ProblemInstance
from footstep_opt.terrain import MIN_LATERAL, REACH_L, REACH_W_OUT, STEP_WIDTH

MAX_LATERAL = STEP_WIDTH + REACH_W_OUT
"""Largest lateral distance between the feet, m (``w + W_l_max`` of (23))."""


@dataclass
class FieldInstance:
    """A region-choice instance (module docstring).

    Attributes
    ----------
    base : ProblemInstance
        The MPC instance of the gait (exact stone mode); its ``u_min``/``u_max`` are
        replaced by a choice's boxes.
    lo, hi : list of (M_k, 2) arrays
        Candidate boxes of step k as exact mode's ``u_min`` / ``u_max`` (module docstring),
        contact frame, m; M_k >= 1.
    ids : list of list of int
        The stone id of each candidate (:class:`~footstep_opt.stone_field.Stone` ids; -1
        for a box that is no stone of a field).
    anchor : (N, 2) array
        The gait's footholds relative to the stance foot (``cumsum(u_des)``), m.
    side : (N,) array
        Swing side of each step (+1: the left foot lands).
    """

    base: ProblemInstance
    lo: list[np.ndarray]
    hi: list[np.ndarray]
    ids: list[list[int]]
    anchor: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    side: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        N = self.base.horizon
        if len(self.lo) != N or len(self.hi) != N or len(self.ids) != N:
            raise ValueError(f"a field instance needs candidate boxes for each of its {N} steps")
        self.lo = [np.asarray(a, float).reshape(-1, 2) for a in self.lo]
        self.hi = [np.asarray(a, float).reshape(-1, 2) for a in self.hi]
        for k in range(N):
            if len(self.lo[k]) == 0 or len(self.lo[k]) != len(self.hi[k]):
                raise ValueError(f"step {k + 1}: needs at least one candidate box")
            if np.any(self.lo[k] > self.hi[k]):
                raise ValueError(f"step {k + 1}: a candidate box with lower > upper")
        if len(self.anchor) == 0:
            self.anchor = np.cumsum(self.base.u_des, axis=0)
        if len(self.side) == 0:
            self.side = np.zeros(N)
        self.shift = self.anchor - self.base.u_des  # box offsets -> stance frame

    @property
    def horizon(self) -> int:
        return self.base.horizon

    @property
    def counts(self) -> list[int]:
        """Candidates per step."""
        return [len(a) for a in self.lo]

    def box(self, k: int, mask: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box of the candidates ``mask`` of step ``k`` (offsets, m)."""
        idx = list(mask)
        return self.lo[k][idx].min(axis=0), self.hi[k][idx].max(axis=0)

    def relaxed(self, masks: Sequence[Sequence[int]]) -> ProblemInstance:
        """The instance whose step boxes are the bounding boxes of ``masks`` (a relaxation
        of the choice among them; a single candidate gives its own box)."""
        lo = np.empty((self.horizon, 2))
        hi = np.empty((self.horizon, 2))
        for k, m in enumerate(masks):
            lo[k], hi[k] = self.box(k, m)
        return replace(self.base, u_min=lo, u_max=hi)

    def assign(self, choice: Sequence[int]) -> ProblemInstance:
        """The ordinary instance of one candidate per step."""
        return self.relaxed([[int(j)] for j in choice])

    def world_boxes(self, k: int, mask: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box of ``mask`` relative to the stance foot (m)."""
        lo, hi = self.box(k, mask)
        return self.shift[k] + lo, self.shift[k] + hi

    def compatible(self, masks: Sequence[Sequence[int]]) -> bool:
        """Whether consecutive footholds (and the stance foot before step 1) can be a step
        the legs take, for some points of the boxes of ``masks`` (a necessary condition)."""
        prev_lo = prev_hi = np.zeros(2)
        for k, m in enumerate(masks):
            lo, hi = self.world_boxes(k, m)
            if not step_possible(prev_lo, prev_hi, lo, hi, float(self.side[k])):
                return False
            prev_lo, prev_hi = lo, hi
        return True

    def nearest(self, k: int, mask: Sequence[int], p: np.ndarray) -> int:
        """The candidate of ``mask`` of step ``k`` whose box is nearest to the touchdown
        ``p`` (relative to the stance foot, m)."""
        rel = np.asarray(p, float) - self.shift[k]
        best, dbest = int(mask[0]), np.inf
        for j in mask:
            d = np.maximum(np.maximum(self.lo[k][j] - rel, rel - self.hi[k][j]), 0.0)
            dj = float(d @ d)
            if dj < dbest:
                best, dbest = int(j), dj
        return best


def step_possible(
    a_lo: np.ndarray, a_hi: np.ndarray, b_lo: np.ndarray, b_hi: np.ndarray, side: float
) -> bool:
    """Whether a step from some point of box A to some point of box B (same frame, m) lies
    within the legs' limits: forward in :data:`REACH_L`, and ``side * dy`` in
    ``[MIN_LATERAL, MAX_LATERAL]`` (no lateral check for ``side = 0``)."""
    dx_lo, dx_hi = b_lo[0] - a_hi[0], b_hi[0] - a_lo[0]
    if dx_hi < REACH_L[0] or dx_lo > REACH_L[1]:
        return False
    if side == 0:
        return True
    dy_lo, dy_hi = b_lo[1] - a_hi[1], b_hi[1] - a_lo[1]
    if side < 0:
        dy_lo, dy_hi = -dy_hi, -dy_lo
    return not (dy_hi < MIN_LATERAL or dy_lo > MAX_LATERAL)
