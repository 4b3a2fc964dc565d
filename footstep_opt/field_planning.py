"""Planning on stone fields: the candidate stones of each step, and who chooses among them.

At every planner call on a :class:`~footstep_opt.stone_field.FieldCourse` the planner
builds its ordinary instance on the course's gait (the targets toward the goal) and then
the region-choice instance (:class:`~footstep_opt.field_instance.FieldInstance`):

* **candidates** of a field or exit step k (:func:`candidates`): every region (stone, start
  or exit strip) within :data:`CANDIDATE_RADIUS` of the gait's k-th foothold, nearest first
  (box distance), at most :data:`MAX_CANDIDATES`; none so near: the nearest one alone.
  Each box is shrunk by the step model's placement margin (as stone boxes are) and the
  strips are cut to a window of :data:`STRIP_WINDOW` about the foothold. An approach step
  keeps its own box.
* **who chooses** (:func:`field_search`): a ``bnb`` backend chooses stones and timing in
  one certified tree (:mod:`footstep_opt.solvers.field_bnb`); ``miqp-fixed`` and
  ``miqp-t1`` (timing fixed at nominal, or free for the first step only) choose stones in
  the same tree on a convex MIQP; every other backend plans on the **greedy** stones: each
  step's candidate nearest to its gait foothold (the one-step ALIP-QP too).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from footstep_opt.field_instance import MAX_LATERAL, FieldInstance
from footstep_opt.instance import ProblemInstance
from footstep_opt.terrain import MIN_LATERAL, REACH_L
from footstep_opt.types import PlannerInput

MAX_CANDIDATES = 4
"""Largest number of candidate regions per step."""

CANDIDATE_RADIUS = 0.35
"""Largest box distance (m) from the gait foothold of a candidate region."""

STRIP_WINDOW = (0.3, 0.2)
"""Half sizes (m) of the window about a gait foothold to which a strip is cut."""


def candidates(
    course: Any, goal: np.ndarray, margin: np.ndarray
) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """``[(stone id, lower, upper), ...]`` (world, m) of the regions a foot aiming at the
    world point ``goal`` may take, nearest first (module docstring)."""
    goal = np.asarray(goal, float)
    out = []
    win = np.asarray(STRIP_WINDOW, float)
    strips = {course.start_strip.id, course.exit_strip.id}
    for r in course.regions:
        lo = r.lower + margin
        hi = r.upper - margin
        if r.id in strips:
            lo = np.maximum(lo, goal - win)
            hi = np.minimum(hi, goal + win)
        bad = lo > hi
        if np.any(bad):
            if r.id in strips:
                continue  # the strip does not reach the window
            # a stone smaller than the margin: its centre on that axis
            lo, hi = np.where(bad, r.center, lo), np.where(bad, r.center, hi)
        d = np.maximum(np.maximum(lo - goal, goal - hi), 0.0)
        out.append((float(np.hypot(*d)), r.id, lo, hi))
    out.sort(key=lambda t: (t[0], t[1]))
    near = [t for t in out if t[0] <= CANDIDATE_RADIUS][:MAX_CANDIDATES]
    if not near and out:
        near = out[:1]
    return [(i, lo, hi) for _, i, lo, hi in near]


def within_reach(
    cands: list[tuple[int, np.ndarray, np.ndarray]], stance: np.ndarray, side: int
) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The candidates of the first step cut to the footholds the legs reach from the stance
    foot (world, m): forward :data:`~footstep_opt.terrain.REACH_L`, lateral toward the swing
    side ``side`` in ``[MIN_LATERAL, MAX_LATERAL]``; a candidate out of reach is dropped.
    The first step is a box about the stance foot, so this is exact (later steps are
    checked pairwise on their boxes, :meth:`FieldInstance.compatible`)."""
    if side > 0:
        ylo, yhi = MIN_LATERAL, MAX_LATERAL
    else:
        ylo, yhi = -MAX_LATERAL, -MIN_LATERAL
    rlo = np.asarray(stance, float) + np.array([REACH_L[0], ylo])
    rhi = np.asarray(stance, float) + np.array([REACH_L[1], yhi])
    out = []
    for i, lo, hi in cands:
        lo2, hi2 = np.maximum(lo, rlo), np.minimum(hi, rhi)
        if np.all(lo2 <= hi2):
            out.append((i, lo2, hi2))
    return out


def field_instance(planner: Any, inp: PlannerInput, inst: ProblemInstance) -> FieldInstance:
    """The region-choice instance of a planner call (module docstring)."""
    N = inst.horizon
    course = planner._field
    anchor = np.cumsum(inst.u_des, axis=0)
    stance = np.asarray(inp.stance_world, float)
    margin = np.asarray(getattr(planner.step_model, "placement_margin", (0.0, 0.0)), float)
    lo: list[np.ndarray] = []
    hi: list[np.ndarray] = []
    ids: list[list[int]] = []
    side = np.zeros(N)
    for k in range(N):
        i = inp.step + k
        tgt = planner._target(i)
        side[k] = tgt.side
        field_step = course is not None and i >= course.approach_steps and i < course.n_steps
        if not field_step:
            lo.append(inst.u_min[k : k + 1].copy())
            hi.append(inst.u_max[k : k + 1].copy())
            ids.append([-1])
            continue
        goal = stance + anchor[k]
        cands = candidates(course, goal, margin)
        if k == 0:
            cands = within_reach(cands, stance, tgt.side) or cands
        # exact mode's box offsets: u_des^k + (box - gait foothold)
        lo.append(np.array([c[1] - goal for c in cands]) + inst.u_des[k])
        hi.append(np.array([c[2] - goal for c in cands]) + inst.u_des[k])
        ids.append([c[0] for c in cands])
    # the legs' reach on every step (the `field` stone mode applies it)
    ylo = np.where(side > 0, MIN_LATERAL, -MAX_LATERAL)
    yhi = np.where(side > 0, MAX_LATERAL, -MIN_LATERAL)
    step_min = np.column_stack([np.full(N, REACH_L[0]), ylo])
    step_max = np.column_stack([np.full(N, REACH_L[1]), yhi])
    inst = replace(inst, u_step_min=step_min, u_step_max=step_max)
    return FieldInstance(inst, lo, hi, ids, anchor=anchor, side=side)


def field_search(backend: Any):
    """The region-choice search of ``backend`` (a ``bnb``-family backend), or None: the
    backend then plans on the greedy stones."""
    from footstep_opt.solvers.bnb import BranchAndBound
    from footstep_opt.solvers.field_bnb import FieldSearch

    if not isinstance(backend, BranchAndBound):
        return None
    search = getattr(backend, "_field_search", None)
    if search is None:
        search = FieldSearch(backend, getattr(backend, "field_timing", "free"))
        backend._field_search = search
    return search


def greedy_choice(finst: FieldInstance) -> list[int]:
    """The greedy baseline: step by step, the candidate nearest to the gait foothold
    (:func:`candidates` orders them so) that the legs can reach from the footholds the
    steps before can take (the nearest one when none can).

    The footholds a step can take are propagated exactly for boxes: step k's set is its
    chosen box intersected with step k-1's set plus the step bounds ``u_step_min`` /
    ``u_step_max`` (per axis), so the chosen boxes always admit a plan of positions."""
    base = finst.base
    reach_lo, reach_hi = base.u_step_min, base.u_step_max
    lo_prev = hi_prev = np.zeros(2)  # the stance foot, relative to itself
    choice: list[int] = []
    for k, n in enumerate(finst.counts):
        pick, box = 0, None
        for j in range(n):
            blo, bhi = finst.world_boxes(k, [j])
            lo = np.maximum(blo, lo_prev + reach_lo[k])
            hi = np.minimum(bhi, hi_prev + reach_hi[k])
            if np.all(lo <= hi):
                pick, box = j, (lo, hi)
                break
        if box is None:  # none reachable: the nearest, and the positions start over
            box = finst.world_boxes(k, [0])
        choice.append(pick)
        lo_prev, hi_prev = box
    return choice
