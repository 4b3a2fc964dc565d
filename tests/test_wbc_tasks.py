"""The whole-body QP's optional tasks: the swing-foot task's frame (``WBCGains.swing_frame``),
the centroidal angular-momentum task (``WBCGains.angmom_w``) and Digit's actuated arms
(``actuate_arms``, the arm posture task)."""

import mujoco
import numpy as np
import pytest

from footstep_opt.sim.model import SCENE_XML, DigitModel, actuate_arms
from footstep_opt.sim.settings import WBCGains
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController


def _armed_model() -> DigitModel:
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    actuate_arms(spec)
    return DigitModel(model=spec.compile())


def _swing(gains: WBCGains, offset: tuple[float, float, float], ticks: int = 1, arms: bool = False):
    """Left stance at rest, zero ankle torque, the pelvis held at its height, and the right
    foot asked to move by ``offset`` (m, world; Kp 1000). ``ticks`` QP solves at the same
    state (the pelvis-frame task's feedforward is the previous solution's pelvis
    acceleration). Returns the model, the controller and the swing foot's acceleration
    (m/s^2, world) in the last solution. ``arms``: Digit's actuated arms."""
    dm = _armed_model() if arms else DigitModel()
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


def test_actuated_arms_are_digits_and_keep_the_fixed_arms_mass() -> None:
    fixed, armed = DigitModel(), _armed_model()
    m = armed.model
    assert armed.nv == fixed.nv + 8 and armed.nu == fixed.nu + 8
    assert fixed.arm_dofs.size == 0 and armed.arm_dofs.size == 8
    # the legs' motors keep their indices; the arm motors follow them
    for s in ("left", "right"):
        np.testing.assert_array_equal(armed.legs[s].act, fixed.legs[s].act)
    limits = {"shoulder_roll": 113.0, "shoulder_pitch": 113.0, "shoulder_yaw": 79.2, "elbow": 113.0}
    ranges = {"shoulder_roll": 75.0, "shoulder_pitch": 145.0, "shoulder_yaw": 100.0, "elbow": 77.5}
    for s in ("left", "right"):
        for j, tau in limits.items():
            a = m.actuator(f"{s}_{j}")
            assert a.id >= fixed.nu and a.ctrlrange[1] == pytest.approx(tau)
            assert np.rad2deg(m.joint(f"{s}_{j}").range[1]) == pytest.approx(ranges[j])
    # same total mass, CoM within a millimetre of the fixed arms' at q = 0
    assert armed.mass == pytest.approx(fixed.mass, abs=0.01)
    for dm in (fixed, armed):
        mujoco.mj_forward(dm.model, dm.data)
    np.testing.assert_allclose(armed.data.subtree_com[1], fixed.data.subtree_com[1], atol=1e-3)


def test_the_momentum_task_swings_the_actuated_arms() -> None:
    """On a forward swing the momentum task moves the actuated arms (their largest
    acceleration grows by more than half) and takes back more of the pitch momentum rate
    than the fixed-arm robot can; a stiffer arm posture holds them (``arm_w``)."""
    rate, arm_acc = {}, {}
    for arms, w, arm_w in (
        (False, 10.0, 1.0),
        (True, 0.0, 1.0),
        (True, 10.0, 1.0),
        (True, 0.0, 10.0),
    ):
        dm, wbc, _ = _swing(WBCGains(angmom_w=w, arm_w=arm_w), FORWARD, arms=arms)
        H = np.zeros((3, dm.model.nv))
        mujoco.mj_angmomMat(dm.model, dm.data, H, dm.pelvis_body)
        rate[arms, w, arm_w] = abs((H @ wbc.x[: wbc.nv])[1])
        arm_acc[arms, w, arm_w] = np.abs(wbc.x[dm.arm_dofs]).max() if arms else 0.0
    assert arm_acc[True, 10.0, 1.0] > 1.5 * arm_acc[True, 0.0, 1.0]
    assert rate[True, 10.0, 1.0] < rate[False, 10.0, 1.0] < rate[True, 0.0, 1.0]
    assert arm_acc[True, 0.0, 10.0] < 5.0  # rad/s^2


def test_unknown_arms_mode_is_refused() -> None:
    from footstep_opt.sim.loop import MujocoOptions, build_scene
    from footstep_opt.terrain import make_course

    with pytest.raises(ValueError, match="arms must be one of"):
        build_scene(make_course("flat"), MujocoOptions(arms="loose"))


def test_a_forearm_swung_into_the_torso_stops_on_it_and_is_not_a_fall() -> None:
    """Actuated arms collide with the torso (and thighs): a left forearm yawed across the
    body (-90 deg) makes contacts with the torso, which the estimator does not count as a
    self-collision; a leg on the other leg still is one. Fixed arms have no arm pairs."""
    from footstep_opt.sim.estimation import StateEstimator

    assert DigitModel().model.npair == 9  # the leg-leg pairs only
    dm = _armed_model()
    m, d = dm.model, dm.data
    d.qpos[m.joint("left_shoulder_yaw").qposadr[0]] = np.deg2rad(-90.0)
    mujoco.mj_forward(m, d)
    pairs = {frozenset((m.geom(g1).name, m.geom(g2).name)) for g1, g2 in d.contact.geom[: d.ncon]}
    assert frozenset(("left_forearm", "torso")) in pairs
    est = StateEstimator(dm)
    est.read_contacts()
    assert not est.self_contact
    # the right thigh swung across onto the left one: a fall
    d.qpos[m.joint("right_hip_roll").qposadr[0]] = np.deg2rad(25.0)
    mujoco.mj_forward(m, d)
    est.read_contacts()
    assert est.self_contact
