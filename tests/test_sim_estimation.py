"""Model facts, touchdown detection (hysteresis) and the estimator's momentum/DCM."""

import mujoco
import numpy as np
import pytest

from footstep_opt.alip import ALIPParams
from footstep_opt.sim.estimation import ContactSwitch, StateEstimator, TouchdownDetector
from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController


@pytest.fixture(scope="module")
def dm():
    return DigitModel()


def test_model_facts(dm):
    m = dm.model
    assert dm.mass == pytest.approx(48.0, abs=1.0)
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.nu == 12 and m.nv == 18
    for s in ("left", "right"):
        g = m.geom(f"{s}_foot")
        np.testing.assert_allclose(2 * g.size[:2], [0.235, 0.08], atol=1e-9)
    assert m.site("imu").id >= 0
    assert m.body("pelvis").mass[0] == pytest.approx(15.0, abs=0.5)
    arm = m.body("left_arm").mass[0]
    assert arm == pytest.approx(3.6, abs=0.1)
    # knee torque limit from the Digit numbers
    assert dm.torque_limit[dm.legs["left"].act[3]] == pytest.approx(231.0)


def test_standing_pose(dm):
    dm.reset_standing(com_height=0.9, stance_width=0.28)
    com = dm.data.subtree_com[dm.pelvis_body]
    assert com[2] == pytest.approx(0.9, abs=1e-3)
    np.testing.assert_allclose(dm.foot_pos("left"), [0.0, 0.14, 0.0], atol=1e-6)
    np.testing.assert_allclose(dm.foot_pos("right"), [0.0, -0.14, 0.0], atol=1e-6)
    knee = dm.data.qpos[dm.legs["left"].qpos[3]]
    assert 0.3 < knee < 1.2  # bent knees


def test_contact_switch_hysteresis():
    sw = ContactSwitch(on=100.0, off=20.0)
    seq = [0.0, 50.0, 101.0, 60.0, 25.0, 19.0, 50.0, 150.0]
    expect = [False, False, True, True, True, False, False, True]
    assert [sw.update(f) for f in seq] == expect
    with pytest.raises(ValueError):
        ContactSwitch(on=10.0, off=10.0)


def test_touchdown_detector_thresholds():
    mg = 48.0 * 9.81  # 470.9 N; on at 94.2 N, off at 23.5 N
    det = TouchdownDetector(mg)
    det.reset(in_contact=True)  # the lifting foot is still loaded
    assert not det.update(300.0, 0.1)  # loaded but tau < 0.5: not a touchdown
    assert not det.update(10.0, 0.2)  # lifted: flag off
    assert not det.update(90.0, 0.6)  # below 0.2 m g
    assert det.update(95.0, 0.6)  # above 0.2 m g after tau 0.5
    assert det.update(30.0, 0.6)  # hysteresis keeps it on above 0.05 m g


def test_momentum_about_contact_and_dcm(dm):
    """A rigidly translating robot: L_com = 0, L_p = m (c - p) x v, DCM (2) by hand."""
    dm.reset_standing()
    d = dm.data
    v = np.array([0.3, -0.2, 0.0])
    d.qvel[:] = 0.0
    d.qvel[0:3] = v
    mujoco.mj_forward(dm.model, d)
    params = ALIPParams(mass=dm.mass, height=0.9)
    est = StateEstimator(dm, params)
    e = est.estimate("right")
    np.testing.assert_allclose(e.L_com, 0.0, atol=1e-9)
    np.testing.assert_allclose(e.com_vel, v, atol=1e-9)
    r = e.com - dm.foot_pos("right")
    np.testing.assert_allclose(e.L_contact, dm.mass * np.cross(r, v), atol=1e-9)
    # xi_x = x + L_y / (m H lambda) with L_y = m z v_x; xi_y = y - L_x / (m H lambda)
    k = r[2] / (params.height * params.lam)
    np.testing.assert_allclose(e.xi, [r[0] + k * v[0], r[1] + k * v[1]], atol=1e-9)


def test_read_contacts_standing(dm):
    dm.reset_standing()
    est = StateEstimator(dm)
    d = dm.data
    wbc = WholeBodyController(dm, q_nominal=d.qpos.copy())
    cmd = WBCCommand(
        contact=np.array([True, True]),
        zero_ankle=np.array([False, False]),
        pelvis_height=float(d.qpos[2]),
        torso_R=np.eye(3),
        com_xy=d.subtree_com[dm.pelvis_body][:2].copy(),
    )
    for _ in range(300):
        mujoco.mj_step1(dm.model, d)
        d.ctrl[:] = wbc.compute(cmd)
        mujoco.mj_step2(dm.model, d)
    f = est.read_contacts()
    # the same as MuJoCo's own contact force (normal component), summed per foot
    f6, per_foot = np.zeros(6), np.zeros(2)
    for i in range(d.ncon):
        mujoco.mj_contactForce(dm.model, d, i, f6)
        g = set(d.contact.geom[i].tolist())
        per_foot += np.array([dm.legs[s].foot_geom in g for s in ("left", "right")]) * f6[0]
    np.testing.assert_allclose(f, per_foot, rtol=1e-12)
    assert f.sum() == pytest.approx(dm.mass * dm.g, rel=0.02)
    assert f[0] == pytest.approx(f[1], rel=0.05)  # CoM centred between the feet
    assert not est.other_contact
