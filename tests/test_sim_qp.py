"""The one-step ALIP-QP baseline in the MuJoCo loop (zero ankle torque, tuned weights)."""

import numpy as np
import pytest

from footstep_opt.experiments.spec import EpisodeSpec, course_for, run_spec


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
    # Planner QPs all answered. (The whole-body controller's own QP is not asserted here:
    # on the constant course it reports some failures with its fallback, 15 in a run at
    # commit 224e4fa, a walker matter, not the planner's.)
    assert s["solver_failures"] == 0
    assert s["qp_weights"] == "tuned"
    assert s["rmse_m"] < 0.05
    for r in res.stone_steps:
        assert np.hypot(r.touchdown_x - r.stone_x, r.touchdown_y - r.stone_y) < 0.08, r
