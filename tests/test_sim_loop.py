"""MuJoCo episode loop: summary contract on a flat course, pushes, stepping-stone scene."""

import json
import math

import mujoco
import numpy as np
import pytest

from footstep_opt.episode import STEPS_COLUMNS, SUMMARY_FIELDS
from footstep_opt.sim.loop import MujocoOptions, build_scene, run_mujoco_episode
from footstep_opt.sim.model import FOOT_HALF
from footstep_opt.terrain import Push, build_course, make_course
from footstep_opt.types import StepPlan
from tests.helpers import COURSE_T_RANGE, CapturePointPlanner


@pytest.fixture(scope="module")
def flat_episode():
    course = make_course("flat").truncated(2)
    return course, run_mujoco_episode(course, CapturePointPlanner(T_range=COURSE_T_RANGE))


@pytest.mark.closed_loop
def test_flat_episode_completes_with_valid_summary(flat_episode, tmp_path):
    course, res = flat_episode
    s = res.summary
    assert list(s)[: len(SUMMARY_FIELDS)] == list(SUMMARY_FIELDS)
    assert s["sim"] == "mujoco"
    assert s["planner"] == "capture-point" and s["horizon"] == 1
    assert s["completed"], s["failure"]
    assert s["failure"] is None
    assert s["steps_total"] == 2 and s["steps_completed"] == 2
    assert len(res.steps) == course.n_steps  # approach steps included
    assert [r.course_step for r in res.steps] == list(range(course.n_steps))
    assert [r.side for r in res.steps] == [course.swing_side(i) for i in range(course.n_steps)]
    assert s["violations"] == 0  # flat: boxes are not checked
    assert s["solver_failures"] == 0
    assert s["sim_s"] > 2.0 and s["wall_s"] > 0
    assert s["realtime_factor"] == pytest.approx(s["sim_s"] / s["wall_s"])
    tm = s["timing_us_per_tick"]
    names = ("sim", "contacts", "estimation", "command", "qp_build", "qp_solve", "planner",
             "checks", "monitor")  # fmt: skip
    parts = [tm[k] for k in names]
    assert all(v > 0 for v in parts), tm  # every part ran and was timed
    assert tm["qp_build"] + tm["qp_solve"] > tm["planner"]  # the 1 kHz WBC dominates
    # the parts and the rest add up to the wall time per tick
    assert sum(parts) <= tm["total"] * (1 + 1e-6) + 0.05
    assert sum(parts) + tm["other"] == pytest.approx(tm["total"], abs=0.1)
    assert tm["total"] == pytest.approx(1e6 * s["wall_s"] / s["ticks"], rel=0.05)
    # touchdowns follow the last plan: duration within 0.02 s, position within 0.04 m
    for r in res.steps:
        assert abs(r.actual_T - r.planned_T) < 0.02
        assert math.hypot(r.touchdown_x - r.planned_x, r.touchdown_y - r.planned_y) < 0.04
        assert 0.35 - 1e-9 <= r.planned_T <= 0.65 + 1e-9
    assert s["duration_err_max_s"] < 0.02
    # files
    sp, cp = res.write(tmp_path)
    d = json.loads(sp.read_text())
    assert d["sim"] == "mujoco" and d["completed"] is True
    lines = cp.read_text().strip().splitlines()
    assert lines[0].split(",") == list(STEPS_COLUMNS)
    assert len(lines) == 1 + 2


class _Failing(CapturePointPlanner):
    """Raises or returns ok=False on some calls: counted, never fatal."""

    def plan(self, inp):
        if inp.t == pytest.approx(0.08):
            raise RuntimeError("boom")
        p = super().plan(inp)
        if inp.t == pytest.approx(0.16):
            p.ok = False
        return p


@pytest.mark.closed_loop
def test_solver_failures_are_counted_not_fatal():
    course = make_course("flat").truncated(1)
    course = build_course("flat", course.L, course.W, approach_steps=2, flat=True)
    res = run_mujoco_episode(course, _Failing(T_range=COURSE_T_RANGE))
    s = res.summary
    assert s["completed"], s["failure"]
    assert s["solver_failures"] == 2 * course.n_steps
    assert len(res.errors) == course.n_steps and "boom" in res.errors[0]


def _vel_at(res, t):
    tt, p = res.trace["t"], res.trace["pelvis"]
    i = int(np.searchsorted(tt, t))
    return (p[i + 1] - p[i - 1]) / (tt[i + 1] - tt[i - 1])


@pytest.mark.closed_loop
@pytest.mark.parametrize("force", [(150.0, 0.0), (0.0, -75.0)])
def test_push_changes_pelvis_velocity(force):
    L, W = np.full(2, 0.2), np.zeros(2)
    base = build_course("p", L, W, approach_steps=1, flat=True)
    pushed = build_course("p", L, W, approach_steps=1, flat=True, pushes=[Push(1, force, 0.1, 0.2)])
    r0 = run_mujoco_episode(base, CapturePointPlanner(T_range=COURSE_T_RANGE))
    r1 = run_mujoco_episode(pushed, CapturePointPlanner(T_range=COURSE_T_RANGE))
    # identical until the push: stone 1 is course step 1
    t0 = r1.steps[1].t_start
    assert t0 == pytest.approx(r0.steps[1].t_start)
    dv = _vel_at(r1, t0 + 0.21) - _vel_at(r0, t0 + 0.21)
    f = np.array(force)
    expected = f * 0.1 / 48.0  # impulse / mass, m/s
    along = dv[:2] @ f / np.linalg.norm(f)
    assert along > 0.5 * np.linalg.norm(expected)
    across = abs(dv[0] * f[1] - dv[1] * f[0]) / np.linalg.norm(f)
    assert across < 0.5 * along
    # before the push the runs agree
    dv_before = _vel_at(r1, t0 + 0.07) - _vel_at(r0, t0 + 0.07)
    assert np.linalg.norm(dv_before[:2]) < 1e-6


def test_stone_scene_geometry():
    course = make_course("II", seed=3)
    opts = MujocoOptions()
    model, gz = build_scene(course, opts)
    assert gz == pytest.approx(opts.stone_height)
    names = [model.geom(i).name for i in range(model.ngeom)]
    stones = [n for n in names if n.startswith("stone_")]
    assert len(stones) == course.n_stones == 32
    assert "approach_strip" in names
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, dtype=np.int32)
    for k in (1, 17, 32):
        tgt = course.targets[course.course_step(k)]
        g = model.geom(f"stone_{k}")
        np.testing.assert_allclose(g.size[:2], tgt.half_size + FOOT_HALF, atol=1e-12)
        # a foot centred at a corner of the bound box is fully supported: its far corner
        # is on the stone top
        corner = tgt.center + tgt.half_size + FOOT_HALF - 1e-3
        dist = mujoco.mj_ray(
            model, data, np.array([*corner, 1.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1,
            geomid,
        )  # fmt: skip
        assert 1.0 - dist == pytest.approx(gz, abs=1e-9)
    flat_model, flat_gz = build_scene(make_course("flat"), opts)
    assert flat_gz == 0.0
    assert not any(flat_model.geom(i).name.startswith("stone_") for i in range(flat_model.ngeom))


class _Offset:
    """Lands the first step ``offset`` (m) beside its target, T = 0.5 s."""

    name = "offset"

    def __init__(self, offset):
        self.offset = np.asarray(offset, dtype=float)

    def reset(self, course):
        self.course = course

    def plan(self, inp):
        td = self.course.targets[inp.step].center + self.offset
        return StepPlan(td, 0.5, td[None, :], np.array([0.5]), np.zeros((1, 2)))


@pytest.mark.closed_loop
def test_foot_off_the_stone_falls():
    """The same step that lands on flat ground misses the stone and falls into the gap."""
    # stone 1 is 0.15 m to the left of the in-place width; the planner lands the nominal
    # step (0.4 m forward, 0.28 m lateral): its foot is 0.1 m outside the stone top, and
    # beyond the approach strip (which ends at the standing feet)
    L, W = np.full(2, 0.4), np.array([0.15, 0.0])
    off = (0.0, -0.15)
    stones = build_course("t", L, W, approach_steps=0)
    flat = build_course("t", L, W, approach_steps=0, flat=True)
    r_flat = run_mujoco_episode(flat.truncated(1), _Offset(off))
    assert len(r_flat.steps) == 1  # on flat ground the step lands
    r = run_mujoco_episode(stones.truncated(1), _Offset(off))
    s = r.summary
    assert not s["completed"]
    assert s["failure"]["step"] == 1
    # the foot finds nothing at the stone height: the robot falls, or the searching foot
    # ends on the side of a stone / the strip edge (a touchdown outside the stone)
    assert s["failure"]["reason"].startswith(("fell", "step too long", "outside stone"))
    assert all(rec.failed for rec in r.steps)


@pytest.mark.closed_loop
def test_outside_stone_touchdown_fails():
    """A touchdown on the stone top but 4 cm short of the bound box is 'outside stone'."""
    course = build_course("t", np.full(2, 0.2), np.zeros(2), approach_steps=0)
    r = run_mujoco_episode(course, _Offset((-0.14, 0.0)))
    s = r.summary
    assert s["failure"] == {"step": 1, "reason": "outside stone"}
    assert s["violations"] == 1 and s["steps_completed"] == 0
    assert len(r.steps) == 1 and r.steps[0].failed
    assert r.steps[0].touchdown_x == pytest.approx(0.06, abs=0.01)


def test_planner_gets_the_measured_dcm_unchanged():
    """No correction of the measured DCM on its way to the planner (the model is the
    planner's, docs/loops.md)."""
    from footstep_opt.sim.loop import _PlannerAdapter
    from footstep_opt.types import PlannerInput

    seen = []

    class Rec:
        def reset(self, course):
            pass

        def plan(self, inp):
            seen.append(np.asarray(inp.xi, dtype=float).copy())
            return StepPlan(
                touchdown_world=np.array([0.3, 0.1]),
                T=0.4,
                u=np.zeros((1, 2)),
                durations=np.array([0.4]),
                z=np.zeros((1, 2)),
            )

    ad = _PlannerAdapter(Rec(), make_course("flat", 0), 0.5)
    xi = np.array([0.05, -0.04])
    for t in (0.0, 0.1, 0.3):
        ad.plan(PlannerInput(step=0, t=t, stance_world=np.zeros(2), xi=xi, swing_side=1))
    assert all(np.array_equal(v, xi) for v in seen)


@pytest.mark.closed_loop
def test_mujoco_episode_is_repeatable_bit_for_bit(flat_episode):
    """Same course, planner and options: the same touchdowns and durations to the last bit."""
    course, first = flat_episode
    again = run_mujoco_episode(course, CapturePointPlanner(T_range=COURSE_T_RANGE))
    assert len(again.steps) == len(first.steps) > 0
    for a, b in zip(first.steps, again.steps, strict=True):
        assert (a.touchdown_x, a.touchdown_y, a.actual_T, a.z0_x) == (
            b.touchdown_x,
            b.touchdown_y,
            b.actual_T,
            b.z0_x,
        )
    np.testing.assert_array_equal(first.trace["com"], again.trace["com"])


@pytest.mark.closed_loop
def test_no_kernel_compiles_inside_an_episode():
    """``load_kernels`` (run before an episode's clock) covers every argument type the loop
    passes its compiled kernels: a walk with the ankle strategy, in single and double
    support, adds no compiled signature."""
    from footstep_opt.sim import contact_kernels, swing, wbc_kernels
    from footstep_opt.sim.settings import WalkerConfig
    from footstep_opt.sim.walker import load_kernels

    load_kernels()
    kernels = [
        f
        for mod in (wbc_kernels, contact_kernels, swing)
        for f in vars(mod).values()
        if hasattr(f, "signatures") and hasattr(f, "py_func")
    ]
    before = {f.__name__: len(f.signatures) for f in kernels}
    course = make_course("flat", L=0.3).truncated(3)
    opts = MujocoOptions(walker=WalkerConfig(ankle_strategy=True))
    res = run_mujoco_episode(course, CapturePointPlanner(T_range=COURSE_T_RANGE), options=opts)
    assert res.summary["completed"], res.summary["failure"]
    after = {f.__name__: len(f.signatures) for f in kernels}
    assert after == before
    called = ("fill_constraints", "tasks_and_cost", "joint_torques", "scatter_solution",
              "rows_violated", "all_finite", "classify_contacts", "contact_dcm",
              "limit_force_on", "swing_reference")  # fmt: skip
    assert all(before[name] >= 1 for name in called), before  # compiled by load_kernels
