"""The whole-body QP's data and its persistent OSQP instance (``PersistentOSQP``): the
contact rows against MuJoCo's own point Jacobians, and the direct calls to OSQP's extension
against the Python wrapper they bypass."""

import mujoco
import numpy as np

from footstep_opt.sim.model import SCENE_XML, SIDES, DigitModel, actuate_arms
from footstep_opt.sim.settings import WBCGains
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController


def _moving_robot(arms: bool) -> DigitModel:
    """Digit standing, then given joint velocities and a tilted pelvis (a generic state)."""
    if arms:
        spec = mujoco.MjSpec.from_file(str(SCENE_XML))
        actuate_arms(spec)
        dm = DigitModel(model=spec.compile())
    else:
        dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    rng = np.random.default_rng(3)
    dm.data.qvel[:] = 0.3 * rng.standard_normal(dm.model.nv)
    dm.data.qpos[3:7] = [np.cos(0.05), np.sin(0.05), 0.0, 0.0]  # 0.1 rad of roll
    mujoco.mj_forward(dm.model, dm.data)
    return dm


def _single_support(dm: DigitModel, t: float) -> WBCCommand:
    p = dm.foot_pos("right").copy()
    return WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.xpos[dm.pelvis_body, 2]) + 0.01 * t,
        torso_R=np.eye(3),
        swing_side="right",
        swing_pos=p + np.array([0.05 * t, 0.0, 0.05]),
        swing_vel=np.zeros(3),
        swing_acc=np.zeros(3),
        swing_R=np.eye(3),
    )


def test_contact_rows_are_the_point_jacobians_of_the_sole_corners() -> None:
    """The dynamics rows' force columns hold ``-J_k'`` for each sole corner ``k``: the
    transposed translational Jacobian of the world point where the corner is, as MuJoCo's
    ``mj_jac`` gives it for the foot body."""
    dm = _moving_robot(arms=True)
    m, d = dm.model, dm.data
    wbc = WholeBodyController(dm, q_nominal=d.qpos.copy())
    cmd = _single_support(dm, 0.0)
    cmd.contact[:] = True  # both feet: both blocks filled
    cmd.swing_side = None
    wbc.compute(cmd)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for s in SIDES:
        leg = dm.legs[s]
        R = d.site_xmat[leg.foot_site].reshape(3, 3)
        block = wbc.A[: m.nv, wbc.fcol[s]]
        for k, c in enumerate(wbc.corners):
            point = d.site_xpos[leg.foot_site] + R @ c
            mujoco.mj_jac(m, d, jacp, jacr, point, leg.foot_body)
            np.testing.assert_allclose(block[:, 3 * k : 3 * k + 3], -jacp.T, atol=1e-12)


def test_direct_osqp_calls_give_the_wrappers_solutions() -> None:
    """Two controllers on the same states, one calling OSQP's extension directly, one
    through the Python wrapper: over ticks of changing data (warm started from each
    other's history) the solutions are the same, bit for bit."""
    dm = _moving_robot(arms=True)
    d = dm.data
    gains = WBCGains(angmom_w=0.3)
    direct = WholeBodyController(dm, gains=gains, q_nominal=d.qpos.copy())
    wrapped = WholeBodyController(dm, gains=gains, q_nominal=d.qpos.copy())
    assert direct.qp.direct
    wrapped.qp._ext = None  # the wrapper's update/solve
    assert not wrapped.qp.direct
    q0, v0 = d.qpos.copy(), d.qvel.copy()
    for tick in range(6):
        d.qpos[:], d.qvel[:] = q0, v0 * (1.0 + 0.1 * tick)
        mujoco.mj_forward(dm.model, d)
        cmd = _single_support(dm, float(tick))
        tau_a = direct.compute(cmd).copy()
        tau_b = wrapped.compute(cmd).copy()
        assert direct.status == wrapped.status
        assert np.array_equal(direct.x, wrapped.x)
        assert np.array_equal(tau_a, tau_b)
    assert direct.fail_count == wrapped.fail_count == 0


def test_the_relaxed_re_solve_goes_through_the_direct_path_too() -> None:
    """When the first solve fails the bounds are relaxed and the QP is solved again from a
    cold start; with the direct calls that second solve gives a usable torque."""
    dm = _moving_robot(arms=False)
    wbc = WholeBodyController(dm, q_nominal=dm.data.qpos.copy())
    real = wbc.qp.solve
    calls = []

    def first_fails():
        calls.append(1)
        x, status = real()
        return (None, "primal infeasible") if len(calls) == 1 else (x, status)

    wbc.qp.solve = first_fails
    tau = wbc.compute(_single_support(dm, 0.0))
    assert len(calls) == 2 and wbc.relaxed_count == 1 and wbc.safe_count == 0
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= dm.torque_limit)
