"""The whole-body QP's swing-foot task frame (``WBCGains.swing_frame``)."""

import mujoco
import numpy as np
import pytest

from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.wbc import WBCCommand, WBCGains, WholeBodyController


def _lift_swing(frame: str) -> WholeBodyController:
    """Left stance, zero ankle torque, the pelvis held at its height, and the right foot
    asked to rise 0.15 m (Kp 1000: 150 m/s^2); three ticks at the same state, so that the
    pelvis-frame task's feedforward holds the previous solution's pelvis acceleration."""
    dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    mujoco.mj_forward(dm.model, dm.data)
    wbc = WholeBodyController(dm, gains=WBCGains(swing_frame=frame), q_nominal=dm.data.qpos.copy())
    p = dm.foot_pos("right").copy()
    cmd = WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.xpos[dm.pelvis_body, 2]),
        torso_R=np.eye(3),
        swing_side="right",
        swing_pos=p + np.array([0.0, 0.0, 0.15]),
        swing_vel=np.zeros(3),
        swing_acc=np.zeros(3),
        swing_R=np.eye(3),
    )
    for _ in range(3):
        wbc.compute(cmd)
    assert wbc.fail_count == 0 and wbc.safe_count == 0
    return wbc


def test_pelvis_frame_task_ignores_the_pelvis_translation() -> None:
    wbc = _lift_swing("pelvis")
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
        wbc = _lift_swing(frame)
        foot = wbc.Jfoot["right"][:3] @ wbc.x[: wbc.nv] + wbc.Jdqd["right"][:3]
        assert foot[2] > 0.8 * 150.0
        acc[frame] = wbc.x[2]
    assert acc["pelvis"] < acc["world"] - 0.5


def test_unknown_swing_frame_is_refused() -> None:
    dm = DigitModel()
    with pytest.raises(ValueError, match="swing_frame must be one of world, pelvis"):
        WholeBodyController(dm, gains=WBCGains(swing_frame="foot"))
