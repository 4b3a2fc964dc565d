"""The receding-horizon planner in the ROM loop, and its options."""

import numpy as np
import pytest

from footstep_opt import alip
from footstep_opt.planner import MIN_REMAINING, MPCPlanner, PlannerOptions, make_planner
from footstep_opt.rom import run_episode
from footstep_opt.solvers.base import Solution
from footstep_opt.terrain import make_course
from footstep_opt.types import PlannerInput


@pytest.mark.closed_loop
def test_mpc_crosses_constant_stones_precisely():
    course = make_course("I", 0, 0.55, 0.15)
    res = run_episode(course, make_planner("mpc", "ipopt"), 0)
    s = res.summary
    assert s["completed"] and s["steps_completed"] == 32
    assert s["rmse_m"] < 0.02 and s["violations"] == 0 and s["solver_failures"] == 0


@pytest.mark.closed_loop
def test_qp_baseline_walks_the_easy_constant_profile():
    """A fair ALIP-QP must walk Profile I at L = 0.2 (the paper's QP does)."""
    res = run_episode(make_course("I", 0, 0.2, -0.15), make_planner("qp"), 0)
    assert res.summary["completed"]


@pytest.mark.closed_loop
def test_same_seed_same_result_bit_for_bit():
    a = run_episode(make_course("II", 5).truncated(8), make_planner("mpc", "sqp-osqp"), 5)
    b = run_episode(make_course("II", 5).truncated(8), make_planner("mpc", "sqp-osqp"), 5)
    assert [r.csv_row() for r in a.stone_steps] == [r.csv_row() for r in b.stone_steps]


def test_nominal_state_gives_the_nominal_plan():
    course = make_course("push", 0)
    pl = MPCPlanner("ipopt")
    pl.reset(course)
    P = pl.params
    s = 16
    xi = np.array([alip.nominal_dcm_x(0.4, P.sigma_des), 0.28 / (P.sigma_des + 1)])
    plan = pl.plan(PlannerInput(s, 0.0, course.targets[s - 1].center, xi, 1))
    np.testing.assert_allclose(plan.touchdown_world, course.targets[s].center, atol=1e-6)
    assert plan.T == pytest.approx(0.5, abs=1e-6)


def test_first_step_cannot_end_before_the_next_call():
    course = make_course("flat", 0)
    pl = MPCPlanner("ipopt")
    pl.reset(course)
    xi = np.array([0.05, 0.045]) * np.exp(pl.params.lam * 0.44)
    inst = pl.build_instance(PlannerInput(8, 0.44, course.targets[7].center, xi, 1))
    T1_min = np.log(inst.sigma_min_k[0]) / inst.lam
    assert T1_min == pytest.approx(0.48)
    # ... unless the previous plan of this step already ends before it.
    pl._last_step = 8
    pl._last_plan = type("P", (), {"T": 0.45})()
    inst = pl.build_instance(PlannerInput(8, 0.44, course.targets[7].center, xi, 1))
    assert np.log(inst.sigma_min_k[0]) / inst.lam == pytest.approx(0.44 + MIN_REMAINING)


def test_solver_failure_keeps_the_last_plan_and_is_counted():
    course = make_course("flat", 0)
    pl = MPCPlanner("sqp-osqp")
    pl.reset(course)
    inp = PlannerInput(8, 0.0, course.targets[7].center, np.array([0.07, 0.045]), 1)
    good = pl.plan(inp)
    real_solve = pl.backend.solve
    pl.backend.solve = lambda *a, **k: Solution("x", "failed", None, None, None, None, None, 1.0)
    try:
        bad = pl.plan(PlannerInput(8, 0.04, inp.stance_world, inp.xi * 1.14, 1))
    finally:
        pl.backend.solve = real_solve
    assert not bad.ok and pl.failures == 1
    np.testing.assert_allclose(bad.touchdown_world, good.touchdown_world)
    assert bad.T == good.T


def test_a_limit_incumbent_is_used_as_the_plan():
    """A global solve stopped at its time limit returns its incumbent with status
    ``time_limit``: the planner uses that plan as before (an ``ok`` plan, not a failure)."""
    import dataclasses

    course = make_course("flat", 0)
    pl = MPCPlanner("sqp-osqp")
    pl.reset(course)
    inp = PlannerInput(8, 0.0, course.targets[7].center, np.array([0.07, 0.045]), 1)
    real_solve = pl.backend.solve
    got = []

    def at_limit(*a, **k):
        got.append(dataclasses.replace(real_solve(*a, **k), status="time_limit"))
        return got[-1]

    pl.backend.solve = at_limit
    try:
        plan = pl.plan(inp)
    finally:
        pl.backend.solve = real_solve
    sol = got[0]
    assert sol.ok and plan.ok and pl.failures == 0 and plan.status == "time_limit"
    np.testing.assert_allclose(plan.touchdown_world, inp.stance_world + sol.u[0])
    np.testing.assert_allclose(plan.u, sol.u)
    assert plan.T == float(sol.T[0])


def test_options_are_validated():
    with pytest.raises(ValueError, match="z-target"):
        PlannerOptions(z_target="later")
    with pytest.raises(ValueError, match="preset"):
        PlannerOptions.preset("fast")
    paper = PlannerOptions.preset("paper")
    assert (paper.z_target, paper.z_bounds, paper.stones) == ("paper", "hard", "paper")
    with pytest.raises(ValueError, match="planner"):
        make_planner("lqr")


def test_qp_weight_presets_and_target_rules():
    from footstep_opt.planner import QP_ALPHA, load_tuned, qp_alpha

    assert qp_alpha("khadiv") == QP_ALPHA
    tuned = load_tuned()
    assert qp_alpha("tuned") == tuned["alpha"] and tuned["qp_target"] in ("stone", "gait")
    with pytest.raises(ValueError):
        qp_alpha("nope")
    with pytest.raises(ValueError):
        PlannerOptions(qp_target="nope")
    # Profile II seed 3, first stone: "stone" targets the nominal gait of that stone's step,
    # "gait" the course's mean step (Khadiv et al.'s desired average gait).
    course = make_course("II", 3)
    P = alip.ALIPParams()
    s = course.approach_steps
    tg, nxt = course.targets[s], course.targets[s + 1]
    inp = PlannerInput(s, 0.0, course.targets[s - 1].center, np.array([0.2, 0.1]), 1)
    for rule, L, W in (
        ("stone", tg.L, tg.W),
        ("gait", np.mean(course.L), np.mean(course.W)),
    ):
        pl = make_planner("qp", qp_weights="khadiv", qp_target=rule, approach="self")
        pl.reset(course)
        inst = pl.build_instance(inp)
        want = alip.nominal_dcm([L], [W], [nxt.side], P.sigma_des, P.step_width)
        np.testing.assert_allclose(inst.z_des, want, atol=1e-12)
        np.testing.assert_allclose(inst.alpha[0], QP_ALPHA)


def test_qp_on_flat_ground_uses_kinematic_bounds_not_the_box():
    course = make_course("flat", 0)
    P = alip.ALIPParams()
    s = course.approach_steps + 2
    tg = course.targets[s]
    pl = make_planner("qp", approach="self")
    pl.reset(course)
    inst = pl.build_instance(PlannerInput(s, 0.0, course.targets[s - 1].center, np.zeros(2), 1))
    wlo, whi = P.W_limits(tg.side)
    np.testing.assert_allclose(inst.u_min[0], [P.L_min, tg.side * P.step_width + wlo])
    np.testing.assert_allclose(inst.u_max[0], [P.L_max, tg.side * P.step_width + whi])
    # On stones the box stays.
    stones = make_course("I", 0, 0.4, 0.0)
    pl.reset(stones)
    inst = pl.build_instance(PlannerInput(s, 0.0, stones.targets[s - 1].center, np.zeros(2), 1))
    np.testing.assert_allclose(inst.u_max[0] - inst.u_min[0], 2 * stones.targets[s].half_size)


def test_qp_exit_steps_keep_the_kinematic_limits_inside_their_wide_box():
    """The exit steps (continuous ground, the planners' 1.0 x 0.4 m boxes): the QP's step
    stays within the kinematic limits (21)-(23) and the box; the stones keep their boxes.
    Without the limits the tuned QP stopped a W = -0.12 to -0.18 m gait on its first exit step
    with a 0.73 m step or a foot 0.08 m beside the stance foot (docs/results.md sec. 6)."""
    course = make_course("I", 0, 0.3, -0.12)
    P = alip.ALIPParams()
    pl = make_planner("qp", approach="self")
    pl.reset(course)
    n0 = course.approach_steps + course.n_stones
    for j in range(course.exit_steps):
        s = n0 + j
        tg = course.targets[s]
        stance = course.targets[s - 1].center
        inst = pl.build_instance(PlannerInput(s, 0.0, stance, np.zeros(2), tg.side))
        wlo, whi = P.W_limits(tg.side)
        y0 = tg.side * P.step_width
        box_lo = tg.center - stance - np.asarray(pl.options.approach_half_size)
        box_hi = tg.center - stance + np.asarray(pl.options.approach_half_size)
        np.testing.assert_allclose(
            inst.u_min[0], np.maximum(box_lo, [P.L_min, y0 + wlo]), atol=1e-12
        )
        np.testing.assert_allclose(
            inst.u_max[0], np.minimum(box_hi, [P.L_max, y0 + whi]), atol=1e-12
        )
        inner = inst.u_min[0, 1] if tg.side > 0 else -inst.u_max[0, 1]
        assert inner >= P.step_width + P.W_l_min - 1e-12  # the feet >= 0.10 m apart
        assert inst.u_max[0, 0] <= P.L_max + 1e-12
    # the last stone keeps its box
    s = n0 - 1
    inst = pl.build_instance(PlannerInput(s, 0.0, course.targets[s - 1].center, np.zeros(2), 1))
    np.testing.assert_allclose(inst.u_max[0] - inst.u_min[0], 2 * course.targets[s].half_size)


@pytest.mark.closed_loop
def test_qp_solver_answers_every_call_on_random_stones():
    """Clarabel: no solver failure on Profile II seed 0, where OSQP failed 9 of ~60 calls
    (the only seed of 0-49 with OSQP failures, khadiv weights; docs/backends.md)."""
    calls = fails = 0
    for seed in (0, 1):
        pl = make_planner("qp", qp_weights="khadiv", qp_target="stone")
        res = run_episode(make_course("II", seed), pl, seed)
        calls += pl.planner.calls
        fails += res.summary["solver_failures"]
    assert calls > 50 and fails == 0


# ---- the swing-reach bound (PlannerOptions.swing_reach_acc) ----------------------------


def test_swing_reach_is_the_bang_bang_rest_set() -> None:
    from footstep_opt.planner import swing_reach

    p, v, r, a = np.array([0.1, -0.2]), np.array([1.0, -0.5]), 0.1, 40.0
    c, h = swing_reach(p, v, r, a)
    # the extremes: full acceleration towards one side, then full braking to rest at r
    for sgn in (1.0, -1.0):
        t1 = (r - sgn * v / a) / 2.0  # switching time of each axis
        peak = v + sgn * a * t1
        x = p + (v + peak) / 2.0 * t1 + peak / 2.0 * (r - t1)
        np.testing.assert_allclose(x, c + sgn * h, atol=1e-12)
    # a foot that cannot stop in time can reach only the point it stops at
    c2, h2 = swing_reach(np.zeros(2), np.array([5.0, 0.0]), 0.1, 40.0)
    assert h2[0] == 0.0 and c2[0] == pytest.approx(0.25)


def test_clip_box_to_reach_intersects_or_takes_the_nearest_edge() -> None:
    from footstep_opt.planner import clip_box_to_reach

    lo, hi = np.array([0.0, -0.05]), np.array([0.1, 0.05])
    a, b = clip_box_to_reach(lo, hi, np.array([0.09, 0.0]), np.array([0.02, 0.01]))
    np.testing.assert_allclose(a, [0.07, -0.01])
    np.testing.assert_allclose(b, [0.1, 0.01])
    a, b = clip_box_to_reach(lo, hi, np.array([0.2, -0.2]), np.array([0.05, 0.1]))
    np.testing.assert_allclose(a, [0.1, -0.05])  # beyond the box: its far edge in x,
    np.testing.assert_allclose(b, [0.1, -0.05])  # its near edge in y


def test_swing_reach_bounds_step_one_late_in_the_step() -> None:
    """Late in a step with the swing foot far from the stone, step 1's box shrinks to the
    reach; without the swing state (the ROM's input) or with the default option it stays."""
    course = make_course("push")
    pl = make_planner("mpc", "ipopt", 4, approach="self", swing_reach_acc=20.0)
    base = make_planner("mpc", "ipopt", 4, approach="self")
    k = course.approach_steps  # the first stone
    tg = course.targets[k]
    stance = tg.center - np.array([0.4, 0.0])
    xi = np.array([0.05, 0.0])
    for p in (pl, base):
        p.reset(course)
        T = p.plan(PlannerInput(k, 0.0, stance, xi, tg.side)).T
    late_t = T - 0.1  # 0.1 s before touchdown: at most 20 * 0.1^2 / 4 = 5 cm from rest
    foot = tg.center - np.array([0.2, 0.0])  # 0.2 m short of the stone, at rest
    late = PlannerInput(k, late_t, stance, xi, tg.side, foot, np.zeros(2))
    inst, ref = pl.build_instance(late), base.build_instance(late)
    # x: the reach (foot +/- 0.05 m) lies short of the box: step 1 is pinned to its near edge
    assert inst.u_max[0, 0] == pytest.approx(ref.u_min[0, 0])
    assert inst.u_min[0, 0] == pytest.approx(ref.u_min[0, 0])
    # y: the reach covers the box's middle 0.1 m, so the box (0.1 m wide) is unchanged
    np.testing.assert_allclose(inst.u_min[0, 1], ref.u_min[0, 1])
    # later steps are untouched, and without the swing state nothing changes
    np.testing.assert_allclose(inst.u_min[1:], ref.u_min[1:])
    np.testing.assert_allclose(inst.u_max[1:], ref.u_max[1:])
    no_state = pl.build_instance(PlannerInput(k, late_t, stance, xi, tg.side))
    np.testing.assert_allclose(no_state.u_min, ref.u_min)
    np.testing.assert_allclose(no_state.u_max, ref.u_max)
    # and the plan from the pinned box lands where the foot can get to
    plan = pl.plan(late)
    assert plan.touchdown_world[0] == pytest.approx(stance[0] + ref.u_min[0, 0], abs=1e-6)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_swing_reach_acc_must_be_positive(bad: float) -> None:
    with pytest.raises(ValueError, match="swing-reach-acc"):
        PlannerOptions(swing_reach_acc=bad)


# ---- the z-bound tube (PlannerOptions.z_tube) ------------------------------------------


class _ResidualModel:
    """A step model with the ALIP's map and a stated residual (LoopModel's interface)."""

    residual_rms = (0.01, 0.02)
    placement_margin = (0.0, 0.0)

    def offset(self, phase: float, side: int) -> np.ndarray:
        return np.zeros(2)

    def u_gain(self, phase: float) -> np.ndarray:
        return np.zeros(2)


def test_z_tube_tightens_every_bound_by_the_model_residual() -> None:
    course = make_course("push")
    k = course.approach_steps
    tg = course.targets[k]
    inp = PlannerInput(k, 0.1, tg.center - np.array([0.4, 0.0]), np.array([0.05, 0.0]), tg.side)
    ref = make_planner("mpc", "ipopt", 4, approach="self", step_model=_ResidualModel())
    tube = make_planner("mpc", "ipopt", 4, approach="self", step_model=_ResidualModel(), z_tube=2)
    for p in (ref, tube):
        p.reset(course)
    a, b = ref.build_instance(inp), tube.build_instance(inp)
    np.testing.assert_allclose(b.z_min - a.z_min, np.tile([0.02, 0.04], (4, 1)))
    np.testing.assert_allclose(a.z_max - b.z_max, np.tile([0.02, 0.04], (4, 1)))
    np.testing.assert_array_equal(b.u_min, a.u_min)  # the stones are the same
    # a tube wider than the bounds keeps half of them (a quarter off each side)
    wide = make_planner("mpc", "ipopt", 4, approach="self", step_model=_ResidualModel(), z_tube=1e3)
    wide.reset(course)
    c = wide.build_instance(inp)
    np.testing.assert_allclose(c.z_max - c.z_min, 0.5 * (a.z_max - a.z_min))
    # the plan of the tightened bounds keeps its next initial DCM inside them
    plan = tube.plan(inp)
    assert b.z_min[0, 1] - 1e-6 <= plan.z[0, 1] <= b.z_max[0, 1] + 1e-6


def test_z_tube_needs_a_model_residual() -> None:
    """The ROM's planner has no step model: the tube leaves its bounds as they are."""
    course = make_course("push")
    k = course.approach_steps
    tg = course.targets[k]
    inp = PlannerInput(k, 0.1, tg.center - np.array([0.4, 0.0]), np.array([0.05, 0.0]), tg.side)
    a = make_planner("mpc", "ipopt", 4, approach="self")
    b = make_planner("mpc", "ipopt", 4, approach="self", z_tube=2.0)
    for p in (a, b):
        p.reset(course)
    np.testing.assert_array_equal(a.build_instance(inp).z_min, b.build_instance(inp).z_min)


@pytest.mark.parametrize("bad", [-0.5, float("nan"), float("inf")])
def test_z_tube_must_be_finite_and_non_negative(bad: float) -> None:
    with pytest.raises(ValueError, match="z-tube"):
        PlannerOptions(z_tube=bad)
