"""State estimation for the MuJoCo Digit: CoM, angular momentum about the contact, DCM,
foot contact forces and touchdown detection.

Everything is read from MuJoCo's data ("perfect" estimation, no noise). Frames: world
(x forward, y left, z up, m); the stance frame is world-aligned with its origin at the
stance-foot sole centre, as in :mod:`footstep_opt.alip`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from footstep_opt.alip import ALIPParams
from footstep_opt.sim.contact_kernels import classify_contacts, contact_dcm
from footstep_opt.sim.model import SIDES, DigitModel


@dataclass
class Estimate:
    """Robot state at one control tick.

    Attributes
    ----------
    com, com_vel : (3,) arrays
        CoM position (m) and velocity (m/s), world frame.
    L_com : (3,) array
        Angular momentum about the CoM, world axes, kg m^2/s.
    stance_pos : (3,) array
        Stance-foot sole centre (contact point p), world, m.
    L_contact : (3,) array
        Angular momentum about p: ``L_com + m (c - p) x c_dot``, kg m^2/s.
    xi : (2,) array
        DCM (2) in the stance frame, m.
    foot_force : (2,) array
        Normal contact force on the left and right foot (from the last physics step), N.
    """

    com: np.ndarray
    com_vel: np.ndarray
    L_com: np.ndarray
    stance_pos: np.ndarray
    L_contact: np.ndarray
    xi: np.ndarray
    foot_force: np.ndarray


class ContactSwitch:
    """Foot contact flag from the normal force with hysteresis.

    Parameters
    ----------
    on : float
        The flag turns on when the force exceeds ``on`` (N).
    off : float
        The flag turns off when the force drops below ``off`` (N), ``off < on``.
    """

    def __init__(self, on: float, off: float) -> None:
        if not off < on:
            raise ValueError("need off < on")
        self.on, self.off = float(on), float(off)
        self.state = False

    def update(self, force: float) -> bool:
        """Feed one normal force sample (N); returns the contact flag."""
        if self.state:
            if force < self.off:
                self.state = False
        elif force > self.on:
            self.state = True
        return self.state


class TouchdownDetector:
    """Swing-foot touchdown: contact flag on (hysteresis) while the phase ``tau > tau_min``.

    Parameters
    ----------
    weight : float
        Robot weight ``m g``, N.
    on_frac, off_frac : float
        Hysteresis thresholds as fractions of the weight (default 0.2 and 0.05).
    tau_min : float
        Touchdown is not accepted before this phase (default 0.5): the lifting foot still
        carries load at the start of the step.
    """

    def __init__(
        self, weight: float, on_frac: float = 0.2, off_frac: float = 0.05, tau_min: float = 0.5
    ) -> None:
        self.switch = ContactSwitch(on_frac * weight, off_frac * weight)
        self.tau_min = float(tau_min)

    def reset(self, in_contact: bool = False) -> None:
        """Start of a step; ``in_contact`` is the flag of the new swing foot at lift-off."""
        self.switch.state = bool(in_contact)

    def update(self, swing_force: float, tau: float) -> bool:
        """Feed the swing-foot normal force (N) and phase; True when touchdown is detected."""
        flag = self.switch.update(swing_force)
        return bool(flag and tau > self.tau_min)


class StateEstimator:
    """CoM, angular momentum, DCM and foot forces from the MuJoCo data.

    Parameters
    ----------
    dm : DigitModel
    params : ALIPParams, optional
        ALIP parameters for the DCM (2); default: the robot's mass and height 0.9 m.
    dcm_height : (float, float), optional
        Per-axis heights ``(H_x, H_y)`` (m) of the DCM's angular-momentum term: the estimate
        is ``xi_x = x + L_y / (m sqrt(g H_x))``, ``xi_y = y - L_x / (m sqrt(g H_y))``
        (``L`` about the stance sole centre). These are the coordinates in which the robot's
        measured step-to-step map is the planner's ALIP map (10) (identified by
        ``footstep-opt calibrate``, ``footstep_opt/sim/model.toml``). None: ``params.height``
        on both axes, the DCM (2) of the planner's own ALIP.

    Notes
    -----
    Call :meth:`read_contacts` after each physics step (``mj_step`` or ``mj_step2``) and
    :meth:`estimate` when the kinematics are current (after ``mj_step1``/``mj_forward``).
    """

    def __init__(
        self,
        dm: DigitModel,
        params: ALIPParams | None = None,
        dcm_height: tuple[float, float] | None = None,
    ) -> None:
        self.dm = dm
        self.params = params if params is not None else ALIPParams(mass=dm.mass)
        p = self.params
        H = (p.height, p.height) if dcm_height is None else dcm_height
        # xi = c + k (L_y, -L_x): k_a = 1 / (m sqrt(g H_a)) (= 1 / (m H lambda) for H_a = H)
        self._k = 1.0 / (p.mass * np.sqrt(p.g * np.asarray(H, dtype=float)))
        self.root = dm.pelvis_body
        self._foot_geoms = tuple(int(dm.legs[s].foot_geom) for s in SIDES)
        self._contact_out = np.zeros(4)
        self._env = np.ascontiguousarray(dm.env_geom, dtype=np.bool_)
        self._arm = np.ascontiguousarray(dm.arm_geom, dtype=np.bool_)
        self._pyramidal = dm.model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        self.foot_force = np.zeros(2)
        self.other_contact = False
        """True when a non-foot geom touched the floor in the last step."""
        self.self_contact = False
        """True when two leg geoms (one leg on the other) touched in the last step."""

    def read_contacts(self) -> np.ndarray:
        """Normal forces on the left and right foot (N) from the last constraint solve.

        Also sets :attr:`other_contact` when any other robot geom touches the environment
        (floor, stones, approach strip: the geoms of the world body) and
        :attr:`self_contact` when two robot geoms touch (the leg-leg pairs of the model; an
        arm against the torso or a thigh is not one).
        """
        d = self.dm.data
        n = d.ncon
        out = self._contact_out
        if n:
            c = d.contact
            classify_contacts(
                c.geom[:n], c.efc_address[:n], c.dim[:n], d.efc_force, self._pyramidal,
                self._env, self._arm, self._foot_geoms[0], self._foot_geoms[1], out,
            )  # fmt: skip
        else:
            out[:] = 0.0
        self.foot_force[:] = out[:2]
        self.other_contact = bool(out[2])
        self.self_contact = bool(out[3])
        return self.foot_force

    def estimate(self, stance: str) -> Estimate:
        """Full estimate with ``stance`` (``'left'``/``'right'``) as the contact point."""
        m, d = self.dm.model, self.dm.data
        mujoco.mj_subtreeVel(m, d)
        c = d.subtree_com[self.root].copy()
        cd = d.subtree_linvel[self.root].copy()
        L = d.subtree_angmom[self.root].copy()
        p = d.site_xpos[self.dm.legs[stance].foot_site].copy()
        Lp, xi = np.empty(3), np.empty(2)
        contact_dcm(c, cd, L, p, self.dm.mass, self._k, Lp, xi)
        return Estimate(c, cd, L, p, Lp, xi, self.foot_force.copy())
