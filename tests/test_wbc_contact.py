"""The whole-body QP's normal-force bounds: a stance foot kept loaded (``WBCCommand.f_min``)."""

import mujoco
import numpy as np
import pytest

from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController


@pytest.fixture
def single_support():
    """Left stance, zero ankle torque, and a pelvis-height task that asks for more than
    free fall (0.15 m below the pelvis: Kp 400 gives -60 m/s^2): the QP's best answer
    unloads the stance foot."""
    dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    mujoco.mj_forward(dm.model, dm.data)
    wbc = WholeBodyController(dm, q_nominal=dm.data.qpos.copy())
    cmd = WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.qpos[2]) - 0.15,
        torso_R=np.eye(3),
    )
    return dm, wbc, cmd


def test_the_height_task_alone_unloads_the_stance_foot(single_support) -> None:
    dm, wbc, cmd = single_support
    wbc.compute(cmd)
    assert wbc.fail_count == 0
    assert wbc.contact_forces()[0, :, 2].sum() < 0.05 * dm.mass * dm.g


@pytest.mark.parametrize("load", [0.2, 0.4])
def test_f_min_keeps_the_stance_foot_loaded(single_support, load: float) -> None:
    dm, wbc, cmd = single_support
    cmd.f_min = np.array([load * dm.mass * dm.g, 0.0])
    wbc.compute(cmd)
    assert wbc.fail_count == 0 and wbc.safe_count == 0
    fz = wbc.contact_forces()[0, :, 2]
    tol = 1e-3 * dm.mass * dm.g  # OSQP's primal tolerance, scaled
    assert fz.sum() >= load * dm.mass * dm.g - tol
    assert np.all(fz >= load * dm.mass * dm.g / wbc.N_CORNER - tol)  # shared by the corners
    # the swing foot carries nothing, whatever its f_min
    assert np.allclose(wbc.contact_forces()[1], 0.0)


def test_f_min_above_f_max_is_capped(single_support) -> None:
    dm, wbc, cmd = single_support
    cmd.f_max = np.array([0.3 * dm.mass * dm.g, 2000.0])
    cmd.f_min = np.array([0.5 * dm.mass * dm.g, 0.0])
    wbc.compute(cmd)
    assert wbc.fail_count == 0
    total = wbc.contact_forces()[0, :, 2].sum()
    np.testing.assert_allclose(total, 0.3 * dm.mass * dm.g, rtol=1e-2)
