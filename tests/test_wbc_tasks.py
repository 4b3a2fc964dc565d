"""The whole-body QP's optional tasks: the swing-foot task's frame (``WBCGains.swing_frame``)
and the centroidal angular-momentum task (``WBCGains.angmom_w``)."""

import mujoco
import numpy as np
import pytest

from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.wbc import WBCCommand, WBCGains, WholeBodyController


def _swing(gains: WBCGains, offset: tuple[float, float, float], ticks: int = 1):
    """Left stance at rest, zero ankle torque, the pelvis held at its height, and the right
    foot asked to move by ``offset`` (m, world; Kp 1000). ``ticks`` QP solves at the same
    state (the pelvis-frame task's feedforward is the previous solution's pelvis
    acceleration). Returns the model, the controller and the swing foot's acceleration
    (m/s^2, world) in the last solution."""
    dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    mujoco.mj_forward(dm.model, dm.data)
    wbc = WholeBodyController(dm, gains=gains, q_nominal=dm.data.qpos.copy())
    p = dm.foot_pos("right").copy()
    cmd = WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.xpos[dm.pelvis_body, 2]),
        torso_R=np.eye(3),
        swing_side="right",
        swing_pos=p + np.asarray(offset),
        swing_vel=np.zeros(3),
        swing_acc=np.zeros(3),
        swing_R=np.eye(3),
    )
    for _ in range(ticks):
        wbc.compute(cmd)
    assert wbc.fail_count == 0 and wbc.safe_count == 0
    qdd = wbc.x[: wbc.nv]
    return dm, wbc, wbc.Jfoot["right"][:3] @ qdd + wbc.Jdqd["right"][:3]


LIFT = (0.0, 0.0, 0.15)  # 150 m/s^2 upwards
FORWARD = (0.15, 0.0, 0.1)


def test_pelvis_frame_task_ignores_the_pelvis_translation() -> None:
    _, wbc, _ = _swing(WBCGains(swing_frame="pelvis"), LIFT, ticks=3)
    # the relative task's Jacobian has no column for the pelvis's own translation
    np.testing.assert_allclose(wbc.Jrel[:3, :3], 0.0, atol=1e-9)
    # and its rotation rows are the foot's
    np.testing.assert_allclose(wbc.Jrel[3:], wbc.Jfoot["right"][3:])


def test_world_frame_task_lifts_the_pelvis_more() -> None:
    """The world-frame task credits a pelvis lift towards the swing foot's rise; relative
    to the pelvis it does not, so the pelvis's vertical acceleration is smaller, and the
    swing foot still rises at most of the demand in both."""
    acc = {}
    for frame in ("world", "pelvis"):
        _, wbc, foot = _swing(WBCGains(swing_frame=frame), LIFT, ticks=3)
        assert foot[2] > 0.8 * 150.0
        acc[frame] = wbc.x[2]
    assert acc["pelvis"] < acc["world"] - 0.5


def test_unknown_swing_frame_is_refused() -> None:
    dm = DigitModel()
    with pytest.raises(ValueError, match="swing_frame must be one of world, pelvis"):
        WholeBodyController(dm, gains=WBCGains(swing_frame="foot"))


def test_the_momentum_task_damps_the_pitch_momentum_of_a_forward_swing() -> None:
    """The rate of the robot's angular momentum about its CoM that the QP's accelerations
    give (``H qdd``: at rest ``H_dot qd = 0``, kg m^2/s^2): a forward swing pitches it (y);
    the task takes a part of it back, the swing foot still moving as asked."""
    rate, foot = {}, {}
    for w in (0.0, 10.0):
        dm, wbc, foot[w] = _swing(WBCGains(angmom_w=w), FORWARD)
        H = np.zeros((3, dm.model.nv))
        mujoco.mj_angmomMat(dm.model, dm.data, H, dm.pelvis_body)
        rate[w] = H @ wbc.x[: wbc.nv]
    assert abs(rate[0.0][1]) > 50.0
    assert abs(rate[10.0][1]) < 0.9 * abs(rate[0.0][1])
    np.testing.assert_allclose(foot[10.0], foot[0.0], rtol=0.05, atol=0.5)
