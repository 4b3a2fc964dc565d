"""The one-step ALIP-QP baseline in the MuJoCo loop (zero ankle torque, tuned weights)."""

import numpy as np
import pytest

from footstep_opt.experiments.spec import EpisodeSpec, course_for, run_spec

pytestmark = pytest.mark.closed_loop


@pytest.fixture(scope="module", params=[("flat", None, None), ("I", 0.35, 0.05)], ids=str)
def qp_episode(request):
    profile, L, W = request.param
    spec = EpisodeSpec(sim="mujoco", profile=profile, L=L, W=W, planner="qp", steps=4)
    return course_for(spec), run_spec(spec)


def test_alip_qp_walks_mujoco_upright_onto_its_targets(qp_episode):
    """Flat ground and a constant stone course (tuning-set courses): four stones, no fall,
    every touchdown near its stone centre and every QP answered."""
    course, res = qp_episode
    s = res.summary
    assert s["completed"], s["failure"]
    assert s["steps_completed"] == course.n_stones == 4
    # Planner QPs and the whole-body controller's QPs all answered. (The WBC reported 15
    # failures on this course at commit 224e4fa, none at baad150. Those seen under the QP
    # planner on long W < 0 courses at baad150, 15-26 per episode, were all in the 1 s
    # stand after the exit, with a foot on or over the exit strip's far edge, where the
    # double-support contact model cannot hold (primal infeasible). Since the strip
    # carries the planners' exit boxes and the QP keeps its exit steps within the
    # kinematic limits, none; docs/results.md section 6.)
    assert s["solver_failures"] == 0
    assert s["wbc_failures"] == 0 and s["wbc_safe_ticks"] == 0
    assert s["qp_weights"] == "tuned"
    assert s["rmse_m"] < 0.05
    for r in res.stone_steps:
        assert np.hypot(r.touchdown_x - r.stone_x, r.touchdown_y - r.stone_y) < 0.08, r


@pytest.mark.slow
def test_alip_qp_stops_on_the_exit_strip_after_a_long_sideways_course():
    """A 32-stone constant course that walks sideways to the right (L = 0.3, W = -0.18; a
    tuning-type course, not Profile I): the one-step QP must stop the sideways gait on the
    exit steps. With the actuated arms the QP weights 1000:1000:0.01:30:30 drift off this
    course at stone 19; those chosen with sideways courses in the MuJoCo stage cross it
    (docs/backends.md). The exit strip carries the planners' exit boxes and the QP keeps its
    exit steps within the kinematic limits: otherwise the first exit step is planned 0.56 m
    long and the robot falls on the exit (self-collision, step 34)."""
    spec = EpisodeSpec(sim="mujoco", profile="I", L=0.3, W=-0.18, planner="qp")
    s = run_spec(spec).summary
    assert s["completed"], s["failure"]
    assert s["exit"] == {"steps": 2, "reached": 2, "stand_s": 1.0, "ok": True}
    assert s["wbc_failures"] == 0
