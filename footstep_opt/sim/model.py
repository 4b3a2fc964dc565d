"""Packaged MuJoCo Digit v3 model: loading, name lookups and an initial standing pose.

The MJCF files ``digit.xml`` (robot) and ``scene.xml`` (floor, light, camera) ship inside
this package; nothing outside the package is read at run time.

Conventions: world frame x forward, y left, z up (m); the floating base is the ``pelvis``
body with a free joint (``qpos[0:3]`` position, ``qpos[3:7]`` quaternion w, x, y, z;
``qvel[0:3]`` world linear velocity, ``qvel[3:6]`` *local* angular velocity). Leg joints
are ordered per leg as hip roll, hip yaw, hip pitch, knee, ankle pitch, ankle roll; the
actuators follow the same order (left leg first), one torque motor (gear 1, N m) each.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from footstep_opt.sim.contact_kernels import limit_force_on

SIM_DIR = Path(__file__).resolve().parent
SCENE_XML = SIM_DIR / "scene.xml"
ROBOT_XML = SIM_DIR / "digit.xml"

LEG_JOINTS = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
SIDES = ("left", "right")
ARM_JOINTS = ("shoulder_roll", "shoulder_pitch", "shoulder_yaw", "elbow")
ARM_GEOMS = ("upper_arm", "forearm")
"""The arm capsules of either arm mode, ``{side}_{geom}``."""
ARM_MODES = ("fixed", "actuated")
"""``fixed``: each arm one rigid body on the torso (``digit.xml``); ``actuated``: Digit's four
arm joints with their motors (:func:`actuate_arms`)."""

# Digit v3's arm links, serial chain with world-aligned axes at q = 0 (arm hanging, forearm
# forward: the fixed arm's pose), per link: joint, axis, range (deg), armature (kg m^2),
# torque limit (N m: gear x control range of the public description), body position in the
# parent (m, left arm; y mirrors), mass (kg), CoM (m), diagonal inertia (kg m^2). Masses,
# ranges, armatures and limits from the public Digit v3 description (3.59 kg per arm in
# all, as the fixed arm); positions and inertias ours, placed on the capsule geometry so
# that the arm's CoM is the fixed arm's (0.02, 0.03, -0.15) m from the shoulder.
_ARM_LINKS = (
    ("shoulder_roll", (1, 0, 0), 75.0, 0.1738, 113.0, (-0.001, 0.12, 0.4), 0.535,
     (0.0, 0.0, -0.03), (0.0007, 0.00075, 0.0003)),
    ("shoulder_pitch", (0, 1, 0), 145.0, 0.1738, 113.0, (0.0, 0.03, 0.0), 1.440,
     (0.005, 0.005, -0.10), (0.0068, 0.0058, 0.0021)),
    ("shoulder_yaw", (0, 0, 1), 100.0, 0.0679, 79.2, (0.0, 0.0, -0.12), 1.065,
     (0.01, 0.005, -0.09), (0.0070, 0.0070, 0.0007)),
    ("elbow", (0, 1, 0), 77.5, 0.1738, 113.0, (0.02, 0.01, -0.13), 0.551,
     (0.09, -0.005, -0.035), (0.0005, 0.0095, 0.0094)),
)  # fmt: skip


def actuate_arms(spec: mujoco.MjSpec) -> None:
    """Replace the fixed arm bodies of the packaged robot in ``spec`` by Digit's jointed
    arms (shoulder roll, pitch, yaw and elbow per arm, :data:`ARM_JOINTS`, joints
    ``{side}_{joint}``) with one torque motor each, appended after the leg motors (so that
    the legs' actuator indices stay the same). At q = 0 the arms take the fixed arms' pose;
    the capsules are the fixed arms' (upper arm on the shoulder-pitch link, forearm on the
    elbow link)."""
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        fixed = spec.body(f"{side}_arm")
        if fixed is None:
            raise ValueError(f"the robot has no fixed '{side}_arm' body to actuate")
        parent = fixed.parent
        spec.delete(fixed)
        body = parent
        for name, axis, rng, arm, tau, pos, mass, com, inertia in _ARM_LINKS:
            body = body.add_body(
                name=f"{side}_{name}_link",
                pos=[pos[0], sgn * pos[1], pos[2]],
                mass=mass,
                ipos=[com[0], sgn * com[1], com[2]],
                inertia=list(inertia),
                explicitinertial=True,
            )
            body.add_joint(
                name=f"{side}_{name}",
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=list(axis),
                range=[-rng, rng],  # degrees: the robot file's compiler setting
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                armature=arm,
                damping=0.5,
            )
            act = spec.add_actuator(name=f"{side}_{name}", target=f"{side}_{name}")
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.ctrlrange = [-tau, tau]
            act.forcerange = [-tau, tau]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            geom = dict(type=mujoco.mjtGeom.mjGEOM_CAPSULE, contype=2, conaffinity=0,
                        density=0, rgba=[0.55, 0.55, 0.6, 1], group=1)  # fmt: skip
            if name == "shoulder_pitch":
                body.add_geom(name=f"{side}_upper_arm", fromto=[0, 0, 0, 0.02, sgn * 0.01, -0.25],
                              size=[0.04, 0, 0], **geom)  # fmt: skip
            elif name == "elbow":
                body.add_geom(name=f"{side}_forearm", fromto=[0, 0, 0, 0.18, -sgn * 0.01, -0.05],
                              size=[0.025, 0, 0], **geom)  # fmt: skip
    # The arms against the torso and the thighs (the geoms within 0.3 m of an arm while
    # walking, python -m footstep_studies.arm_clearance): a forearm swung by the momentum
    # task stops on the torso instead of passing through it. The upper arm meets the torso
    # at its shoulder by construction and is left out. Arm contacts are not falls (``ARM_GEOMS``).
    for side in SIDES:
        spec.add_pair(geomname1=f"{side}_forearm", geomname2="torso")
        for other in SIDES:
            for part in ARM_GEOMS:
                spec.add_pair(geomname1=f"{side}_{part}", geomname2=f"{other}_thigh")


FOOT_HALF = np.array([0.1175, 0.04])
"""Half lengths of the foot sole, x and y in the foot frame (m)."""

WARNING_NAMES = tuple(
    mujoco.mjtWarning(i).name.removeprefix("mjWARN_") for i in range(mujoco.mjtWarning.mjNWARNING)
)
"""Short names of MuJoCo's warnings (``BADQACC``, ...), in ``mjData.warning`` order."""


def disable_autoreset(model: mujoco.MjModel) -> None:
    """Turn off MuJoCo's automatic reset on a bad ``qpos``/``qvel``/``qacc``.

    With the reset on, a blow-up silently puts the robot back at ``qpos0`` and the loop sees
    a robot standing again; with it off the bad state stays and the warning is read by
    :class:`WarningReader`.
    """
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)


_LIMIT_JOINT = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
"""The joint-limit constraint type as an int (comparing an array with the enum is slow)."""


class WarningReader:
    """How often each MuJoCo warning has fired since the last reset, read every tick.

    ``data.warning`` builds a new list of wrappers on every access (~90 us a tick here);
    the element views stay live on ``data`` (through resets), so reading their ``number``
    costs ~2 us.
    """

    def __init__(self, data: mujoco.MjData) -> None:
        warnings = data.warning
        self._items = [warnings[i] for i in range(len(warnings))]

    def counts(self) -> np.ndarray:
        """The warning counts now (order of :data:`WARNING_NAMES`)."""
        return np.array([w.number for w in self._items], dtype=np.int64)

    def any_above(self, base: np.ndarray) -> bool:
        """True when some warning fired more often than ``base`` (from :meth:`counts`)."""
        for w, b in zip(self._items, base.tolist(), strict=True):  # a loop: no generator
            if w.number > b:
                return True
        return False


def side_name(side: int) -> str:
    """``+1 -> 'left'``, ``-1 -> 'right'``."""
    if side not in (1, -1):
        raise ValueError(f"side must be +1 (left) or -1 (right), got {side!r}")
    return "left" if side > 0 else "right"


@dataclass(frozen=True)
class LegIndex:
    """Indices of one leg in ``qpos``, ``qvel`` and ``ctrl``.

    Attributes
    ----------
    qpos, qvel : (6,) int arrays
        Address of each leg joint (order of :data:`LEG_JOINTS`).
    act : (6,) int array
        Actuator index of each leg joint.
    foot_site, foot_body, foot_geom : int
        MuJoCo ids of the sole-centre site, the foot body and the foot box.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    foot_site: int
    foot_body: int
    foot_geom: int


class DigitModel:
    """Thin wrapper around the packaged Digit scene with all name lookups done once.

    Parameters
    ----------
    xml_path : path, optional
        Scene file; default the packaged ``scene.xml``.

    Attributes
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
    mass : float
        Total mass, kg.
    legs : dict[str, LegIndex]
        ``'left'`` / ``'right'`` index sets.
    arm_qpos, arm_dofs : int arrays
        Addresses of the arm joints (:data:`ARM_JOINTS`, left arm first) when the arms are
        actuated (:func:`actuate_arms`); empty with the packaged fixed arms.
    act_dof : (nu,) int array
        ``qvel`` address of the joint driven by each actuator.
    torque_limit : (nu,) array
        Actuator torque limits, N m.
    """

    def __init__(
        self,
        xml_path: str | Path | None = None,
        model: mujoco.MjModel | None = None,
        ground_z: float = 0.0,
    ) -> None:
        if model is not None:
            self.model = model
        else:
            path = Path(xml_path) if xml_path is not None else SCENE_XML
            self.model = mujoco.MjModel.from_xml_path(str(path))
        disable_autoreset(self.model)
        self.ground_z = float(ground_z)
        """Height of the walking surface (stone tops / approach strip), world z, m."""
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self.dt = float(m.opt.timestep)
        self.mass = float(mujoco.mj_getTotalmass(m))
        self.g = float(-m.opt.gravity[2])
        self.pelvis_body = m.body("pelvis").id
        self.imu_site = m.site("imu").id
        self.floor_geom = m.geom("floor").id
        self.env_geom = np.asarray(m.geom_bodyid == 0)
        """True for the geoms of the world body (floor, stones, strip)."""
        self.arm_geom = np.zeros(m.ngeom, dtype=bool)
        """True for the arm capsules (:data:`ARM_GEOMS`): their contacts with the torso and
        thighs (actuated arms) are not a self-collision fall."""
        for s in SIDES:
            for part in ARM_GEOMS:
                gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_{part}")
                if gid >= 0:
                    self.arm_geom[gid] = True
        self.legs: dict[str, LegIndex] = {}
        for s in SIDES:
            jids = [m.joint(f"{s}_{j}").id for j in LEG_JOINTS]
            aids = [m.actuator(f"{s}_{j}").id for j in LEG_JOINTS]
            self.legs[s] = LegIndex(
                qpos=np.array([m.jnt_qposadr[j] for j in jids]),
                qvel=np.array([m.jnt_dofadr[j] for j in jids]),
                act=np.array(aids),
                foot_site=m.site(f"{s}_foot").id,
                foot_body=m.body(f"{s}_foot").id,
                foot_geom=m.geom(f"{s}_foot").id,
            )
        self.ankle_joints = {
            s: np.array([m.joint(f"{s}_ankle_pitch").id, m.joint(f"{s}_ankle_roll").id])
            for s in SIDES
        }
        """Joint ids of the ankle pitch and roll of each leg."""
        self._ankle_ids = {s: (int(a), int(b)) for s, (a, b) in self.ankle_joints.items()}
        arm_ids = [
            m.joint(f"{s}_{j}").id
            for s in SIDES
            for j in ARM_JOINTS
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{s}_{j}") >= 0
        ]
        self.arm_qpos = np.array([m.jnt_qposadr[j] for j in arm_ids], dtype=int)
        self.arm_dofs = np.array([m.jnt_dofadr[j] for j in arm_ids], dtype=int)
        """``qpos`` / ``qvel`` addresses of the arm joints (empty with fixed arms)."""
        self.act_dof = np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        self.torque_limit = np.abs(m.actuator_ctrlrange[:, 1]).copy()
        # CoM height minus pelvis height at the default standing pose (m), set by stand_pose
        self.com_below_pelvis = 0.0

    # ------------------------------------------------------------------------------
    def ankle_limit_active(self, side: str) -> bool:
        """True when a joint-limit constraint of the ``side`` ankle (pitch or roll) carries a
        nonzero force in the last constraint solve (after ``mj_step``/``mj_forward``).

        With zero commanded ankle torque (the ALIP stance ankle) this limit moment is the
        only way the stance ankle can push on the ground.
        """
        d = self.data
        n = d.nefc
        if n == 0:
            return False
        pitch, roll = self._ankle_ids[side]
        return limit_force_on(
            d.efc_type[:n], d.efc_id[:n], d.efc_force[:n], _LIMIT_JOINT, pitch, roll
        )

    def foot_pos(self, side: str) -> np.ndarray:
        """World position of the sole centre of ``side`` (m), from the current kinematics."""
        return self.data.site_xpos[self.legs[side].foot_site]

    def reset_standing(
        self,
        com_height: float = 0.9,
        stance_width: float = 0.28,
        foot_x: float = 0.0,
        knee_guess: float = 0.6,
    ) -> None:
        """Put the robot in a double-support standing pose, at rest, feet on the ground.

        The pelvis is level at ``(0, 0, h)`` with ``h`` chosen so that the CoM is
        ``com_height`` above the ground (``ground_z``); the feet are flat at
        ``(foot_x, +/- w/2, ground_z)`` (world, m). Solved by damped Gauss-Newton IK on the
        leg joints.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        gz = self.ground_z
        com_height = com_height + gz
        h, px = 0.99 + gz, foot_x
        for _ in range(4):  # move the pelvis until the CoM is at (foot_x, ., com_height)
            d.qpos[:] = 0.0
            d.qpos[0:3] = (px, 0.0, h)
            d.qpos[3] = 1.0
            for s in SIDES:
                lq = self.legs[s].qpos
                d.qpos[lq[2]] = -0.5 * knee_guess
                d.qpos[lq[3]] = knee_guess
                d.qpos[lq[4]] = -0.5 * knee_guess
            for s, sgn in (("left", 1.0), ("right", -1.0)):
                self._leg_ik(s, np.array([foot_x, sgn * 0.5 * stance_width, gz]))
            mujoco.mj_forward(m, d)
            com = d.subtree_com[self.pelvis_body]
            h += com_height - com[2]
            px += foot_x - com[0]
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self.com_below_pelvis = float(d.qpos[2] - d.subtree_com[self.pelvis_body][2])

    def _leg_ik(self, side: str, target: np.ndarray, iters: int = 50) -> None:
        """Place the ``side`` foot site at ``target`` (world, m), foot flat and yaw 0."""
        m, d = self.model, self.data
        leg = self.legs[side]
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        for _ in range(iters):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err_p = target - d.site_xpos[leg.foot_site]
            R = d.site_xmat[leg.foot_site].reshape(3, 3)
            # small-angle orientation error towards identity
            err_r = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
            err = np.concatenate([err_p, -err_r])
            if np.linalg.norm(err) < 1e-10:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, leg.foot_site)
            J = np.vstack([jacp[:, leg.qvel], jacr[:, leg.qvel]])
            dq = np.linalg.solve(J.T @ J + 1e-6 * np.eye(6), J.T @ err)
            d.qpos[leg.qpos] += dq
