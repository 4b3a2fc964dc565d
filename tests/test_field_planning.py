"""Planning on stone fields: candidates, the first step's reach, joint and greedy choices,
and closed-loop crossings of the ROM."""

from __future__ import annotations

import numpy as np
import pytest

from footstep_opt import alip
from footstep_opt.field_instance import MAX_LATERAL
from footstep_opt.field_planning import (
    CANDIDATE_RADIUS,
    MAX_CANDIDATES,
    candidates,
    greedy_choice,
)
from footstep_opt.planner import make_planner
from footstep_opt.rom.simulator import ROMSimulator
from footstep_opt.stone_field import GAIT_LENGTH, field_course, random_field
from footstep_opt.terrain import MIN_LATERAL, REACH_L
from footstep_opt.types import PlannerInput


def _gait_field(rows: int = 8, lateral: float = 0.0):
    """Stones on the gait's footholds (lateral offset ``lateral`` outward), 0.2 x 0.1 m."""
    course = random_field(0)  # for the approach end only
    x0 = course.targets[course.approach_steps - 1].center[0]
    stones, side = [], 1
    for r in range(rows):
        y = side * (0.14 + lateral)
        stones.append(((x0 + GAIT_LENGTH * (r + 1), y), (0.1, 0.05)))
        side = -side
    goal = x0 + GAIT_LENGTH * (rows + 1) - 0.05
    return field_course("gait", stones, goal)


def _input(planner, course, step: int) -> PlannerInput:
    """A planner call at the start of ``step`` from the nominal gait's state."""
    stance = course.stance_before(step)
    P = planner.params
    side = course.swing_side(step)
    z = alip.nominal_dcm(np.array([0.3]), np.array([0.0]), np.array([side]), P.sigma_des, 0.28)[0]
    return PlannerInput(
        step=step, t=0.0, stance_world=stance, xi=z, swing_side=side, swing_world=None
    )


def test_candidates_are_the_nearest_regions_within_the_radius() -> None:
    f = random_field(4)
    goal = f.targets[f.approach_steps + 3].center
    cands = candidates(f, goal, np.zeros(2))
    assert 1 <= len(cands) <= MAX_CANDIDATES
    d = [float(np.hypot(*np.maximum(np.maximum(lo - goal, goal - hi), 0))) for _, lo, hi in cands]
    assert d == sorted(d) and max(d) <= CANDIDATE_RADIUS
    ids = {i for i, *_ in cands}
    for r in f.regions:  # nothing nearer was left out
        if r.id not in ids and r not in (f.start_strip, f.exit_strip):
            dr = float(np.hypot(*np.maximum(np.maximum(r.lower - goal, goal - r.upper), 0)))
            assert dr >= d[-1] - 1e-12 or len(cands) == MAX_CANDIDATES


@pytest.mark.parametrize("seed", [1, 2])
def test_the_first_step_stays_within_the_legs_reach(seed: int) -> None:
    f = random_field(seed)
    pl = make_planner("mpc", "bnb", approach="self")
    pl.reset(f)
    for step in range(f.approach_steps, f.approach_steps + 6):
        inp = _input(pl, f, step)
        finst = pl.field_instance(inp, pl.build_instance(inp))
        lo, hi = finst.world_boxes(0, range(finst.counts[0]))
        side = f.swing_side(step)
        assert REACH_L[0] - 1e-12 <= lo[0] and hi[0] <= REACH_L[1] + 1e-12
        ys = side * np.array([lo[1], hi[1]])
        assert ys.min() >= MIN_LATERAL - 1e-12 and ys.max() <= MAX_LATERAL + 1e-12


def test_the_joint_plan_lands_on_a_chosen_candidate_and_greedy_is_within_reach() -> None:
    f = random_field(7)
    pl = make_planner("mpc", "bnb", approach="self")
    pl.reset(f)
    step = f.approach_steps + 2
    inp = _input(pl, f, step)
    plan = pl.plan(inp)
    assert plan.ok and plan.status in ("optimal", "time_limit")  # 40 ms budget in a loop
    finst = pl.field_instance(inp, pl.build_instance(inp))
    stones = plan.extra["stones"]
    assert all(s in ids for s, ids in zip(stones, finst.ids, strict=True))
    region = {r.id: r for r in f.regions}[stones[0]]
    assert region.contains(plan.touchdown_world, tol=1e-6)
    g = greedy_choice(finst)
    assert finst.compatible([[j] for j in g]) or not any(
        finst.compatible([[j]]) for j in range(finst.counts[0])
    )


@pytest.mark.closed_loop
@pytest.mark.parametrize("backend", ["bnb", "ipopt", "miqp-fixed"])
def test_a_field_of_stones_on_the_gait_is_crossed(backend: str) -> None:
    f = _gait_field()
    res = ROMSimulator().run(f, make_planner("mpc", backend, approach="self"), seed=0)
    s = res.summary
    assert s["completed"], s["failure"]
    field_steps = [r for r in res.steps if r.is_stone]
    assert len(field_steps) == f.n_stones
    # the error is measured to the stone each step landed on: the stones are on the gait
    assert s["rmse_m"] < 0.02
    last = res.steps[-2:]
    assert all(r.touchdown_x >= f.goal_x for r in last)


@pytest.mark.closed_loop
def test_a_gap_no_step_can_cross_fails_the_field() -> None:
    # rows 3-5 removed: a 1.2 m gap, beyond any step the DCM bounds allow
    f = _gait_field()
    stones = [(tuple(s.center), tuple(s.half)) for s in f.stones_field]
    g = field_course("gap", stones[:2] + stones[5:], f.goal_x)
    res = ROMSimulator().run(g, make_planner("mpc", "ipopt", approach="self"), seed=0)
    assert not res.summary["completed"]
    assert 2 <= res.summary["failure"]["step"] <= 6  # at the gap or the step after it
