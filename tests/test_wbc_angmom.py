"""The whole-body QP's centroidal angular-momentum task (``WBCGains.angmom_w``)."""

import mujoco
import numpy as np

from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.wbc import WBCCommand, WBCGains, WholeBodyController


def _swing_forward(weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Left stance at rest, the right foot asked 0.15 m forward and 0.1 m up (Kp 1000).

    Returns the rate of the robot's angular momentum about its CoM that the QP's
    accelerations give (``H qdd``: at rest ``H_dot qd = 0``), kg m^2/s^2, and the swing
    foot's acceleration, m/s^2 (world)."""
    dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    mujoco.mj_forward(dm.model, dm.data)
    wbc = WholeBodyController(dm, gains=WBCGains(angmom_w=weight), q_nominal=dm.data.qpos.copy())
    p = dm.foot_pos("right").copy()
    cmd = WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.xpos[dm.pelvis_body, 2]),
        torso_R=np.eye(3),
        swing_side="right",
        swing_pos=p + np.array([0.15, 0.0, 0.1]),
        swing_vel=np.zeros(3),
        swing_acc=np.zeros(3),
        swing_R=np.eye(3),
    )
    wbc.compute(cmd)
    assert wbc.fail_count == 0 and wbc.safe_count == 0
    H = np.zeros((3, dm.model.nv))
    mujoco.mj_angmomMat(dm.model, dm.data, H, dm.pelvis_body)
    qdd = wbc.x[: wbc.nv]
    foot = wbc.Jfoot["right"][:3] @ qdd + wbc.Jdqd["right"][:3]
    return H @ qdd, foot


def test_the_task_damps_the_pitch_momentum_of_a_forward_swing() -> None:
    k0, foot0 = _swing_forward(0.0)
    k1, foot1 = _swing_forward(10.0)
    # a forward swing pitches the robot's momentum (y); the task takes a part of it back
    assert abs(k0[1]) > 50.0
    assert abs(k1[1]) < 0.9 * abs(k0[1])
    # and the swing foot still moves as asked (within 5 % of the task's acceleration)
    np.testing.assert_allclose(foot1, foot0, rtol=0.05, atol=0.5)
