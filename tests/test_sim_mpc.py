"""The real MPC planner in the MuJoCo loop (effective ALIP height, plan lock)."""

from dataclasses import replace

import numpy as np
import pytest

from footstep_opt.planner import make_planner
from footstep_opt.sim.calibration import load_model
from footstep_opt.sim.loop import MujocoOptions, mujoco_alip_params, run_mujoco_episode
from footstep_opt.sim.settings import LOOP, WalkerConfig
from footstep_opt.terrain import make_course


@pytest.fixture(scope="module")
def mpc_episode():
    course = make_course("flat").truncated(4)
    model = load_model()
    params = mujoco_alip_params(model)
    planner = make_planner("mpc", backend="sqp-osqp", params=params, step_model=model)
    opts = MujocoOptions(alip=params, dcm_height=model.dcm_height)
    return course, run_mujoco_episode(course, planner, options=opts)


@pytest.mark.closed_loop
def test_mpc_walks_flat_upright_and_tracks_its_plan(mpc_episode):
    course, res = mpc_episode
    s = res.summary
    assert s["completed"], s["failure"]
    assert s["steps_completed"] == course.n_stones == 4
    assert len(res.steps) == course.n_steps
    assert s["tracking_rmse_m"] < 0.03
    assert s["duration_err_max_s"] < 0.02
    # the stones are reached: the planner's model matches the robot
    assert s["rmse_m"] < 0.03
    assert s["wbc_failures"] == 0
    # the calibrated model predicts each step's initial DCM (model residual, per axis)
    assert max(s["model_residual_rms_m"]) < 0.02


@pytest.mark.closed_loop
def test_touchdowns_follow_the_last_plan_on_every_step(mpc_episode):
    _, res = mpc_episode
    for r in res.steps:
        err = np.hypot(r.touchdown_x - r.planned_x, r.touchdown_y - r.planned_y)
        assert err < 0.02, r
        assert abs(r.actual_T - r.planned_T) < 0.02, r


def test_effective_height_and_options():
    p = mujoco_alip_params()
    assert p.height == load_model().alip_height
    assert MujocoOptions().walker.com_height == LOOP.com_height
    assert WalkerConfig().plan_lock > 0
    o = MujocoOptions(alip=p, walker=replace(MujocoOptions().walker, plan_lock=0.0))
    assert o.walker.plan_lock == 0.0
