"""Task-space inverse-dynamics whole-body controller (QP, OSQP), run at 1 kHz.

Decision variables ``x = [qdd (nv), f_L (12), f_R (12)]``: generalized accelerations and
world-frame point forces at the four sole corners of each foot (N). Torques are eliminated
through the actuated rows of the dynamics.

Constraints (rows of ``A``)::

    M_b qdd - J_cb' f          = -h_b                 floating base (6 rows)
    M_a qdd - J_ca' f  in [-tau_max, tau_max] - h_a   joint torques (12 rows; = -h_a for a
                                                      zero-torque joint, e.g. stance ankle)
    J_foot qdd         = -Jdot_foot qd                per foot in contact (6 rows per foot)
    |f_x|, |f_y| <= mu f_z,  f_min <= f_z <= f_max   linearized friction pyramid per corner
    sum_k f_z,k (r_k - d)     = 0                     CoP at offset d (x, y) from the sole
                                                      centre, for a foot with a CoP command
                                                      (2 rows per foot; free otherwise)

with ``h = qfrc_bias - qfrc_passive``. The cost is
``sum_i w_i |J_i qdd + Jdot_i qd - a_i|^2 + reg |qdd|^2 + reg_f |f|^2`` with task
accelerations ``a_i = a_ff + Kp e + Kd e_dot``. The tasks: pelvis orientation and height,
CoM x, y (double support), swing foot (position and orientation), centroidal angular
momentum x, y (:attr:`WBCGains.angmom_w`: off by default; the MuJoCo loop runs it at
:attr:`~footstep_opt.sim.settings.LoopSettings.angmom_weight`), joint posture (legs, and
actuated arms). The swing-foot position task is the foot's
world acceleration, or (``WBCGains.swing_frame = "pelvis"``) its acceleration relative to
the pelvis origin, whose Jacobian has no pelvis-translation columns. The sparsity pattern
is fixed (dense blocks); one persistent OSQP instance is updated and warm-started every tick.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import scipy.sparse as sp

from footstep_opt.sim.model import FOOT_HALF, SIDES, DigitModel
from footstep_opt.sim.settings import WBCGains
from footstep_opt.solvers.engines.persistent_osqp import PersistentOSQP

_OK = ("solved", "solved inaccurate", "maximum iterations reached")

SWING_FRAMES = ("world", "pelvis")
"""Frames of the swing-foot position task (:attr:`WBCGains.swing_frame`)."""


def orientation_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, world axes) that takes ``R`` to ``R_des``.

    Both are 3x3 body-to-world rotation matrices.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (R_des @ R.T).tolist()
    cos = 0.5 * (r00 + r11 + r22 - 1.0)
    cos = min(max(cos, -1.0), 1.0)
    v = np.array([0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)])
    ang = np.arccos(cos)
    if ang < 1e-6:
        return v
    return v * (ang / np.sin(ang))


@dataclass
class WBCCommand:
    """Desired task references for one tick (world frame).

    Attributes
    ----------
    contact : (2,) bool
        Which feet (left, right) are in contact (their acceleration is constrained to 0).
    zero_ankle : (2,) bool
        Feet whose ankle pitch and roll torques are constrained to zero (stance foot while
        walking: the ALIP assumption). Ignored for feet not in contact.
    pelvis_height : float
        Desired pelvis height (m); ``pelvis_height_vel`` (m/s), ``pelvis_height_acc`` (m/s^2).
    torso_R : (3, 3)
        Desired pelvis orientation (body-to-world).
    com_xy : (2,) or None
        Desired CoM x, y (m) in double support (None: no CoM task); ``com_xy_vel`` (m/s).
    swing_side : str or None
        ``'left'``/``'right'``: that foot follows ``swing_pos``/``vel``/``acc`` (m, m/s,
        m/s^2) and ``swing_R`` (orientation).
    f_max : (2,) array
        Upper bound on the total normal force of each foot (N); used to unload a foot.
    f_min : (2,) array
        Lower bound on the total normal force of each foot in contact (N), shared equally
        by its sole corners; used to keep a stance foot loaded.
    cop_active : (2,) bool
        Feet in contact whose centre of pressure is constrained to ``cop`` (world x, y
        offset from the sole centre, m). Such a foot's ankle torques are free (within
        limits) even if ``zero_ankle`` is set: this is the ankle strategy of the walker.
    cop : (2, 2) array
        CoP offsets (foot, xy), world axes, m.
    """

    contact: np.ndarray
    zero_ankle: np.ndarray
    pelvis_height: float
    torso_R: np.ndarray
    pelvis_height_vel: float = 0.0
    pelvis_height_acc: float = 0.0
    com_xy: np.ndarray | None = None
    com_xy_vel: np.ndarray | None = None
    swing_side: str | None = None
    swing_pos: np.ndarray | None = None
    swing_vel: np.ndarray | None = None
    swing_acc: np.ndarray | None = None
    swing_R: np.ndarray | None = None
    f_max: np.ndarray = field(default_factory=lambda: np.array([2000.0, 2000.0]))
    f_min: np.ndarray = field(default_factory=lambda: np.zeros(2))
    cop_active: np.ndarray = field(default_factory=lambda: np.array([False, False]))
    cop: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))


class WholeBodyController:
    """Inverse-dynamics QP whole-body controller for :class:`DigitModel`.

    Parameters
    ----------
    dm : DigitModel
    mu : float
        Friction coefficient used in the pyramid (lower than the simulated 0.8).
    gains : WBCGains, optional
    sole_scale : float
        The corner points are at ``sole_scale`` times the sole half sizes (CoP margin).
    q_nominal : (nq,) array, optional
        Posture for the weak joint-space regularization task (leg joints only).
    eps : float
        OSQP absolute/relative tolerance.
    safe_damping : float
        Joint damping of the safe command, N m s/rad (see :meth:`safe_command`).

    Attributes
    ----------
    timing : dict[str, float]
        Accumulated wall time (s) of ``'build'`` (MuJoCo quantities and matrices) and
        ``'solve'`` (OSQP) over all calls; ``calls`` counts the calls.
    """

    N_CORNER = 4

    def __init__(
        self,
        dm: DigitModel,
        mu: float = 0.6,
        gains: WBCGains | None = None,
        sole_scale: float = 0.9,
        q_nominal: np.ndarray | None = None,
        eps: float = 1e-4,
        safe_damping: float = 10.0,
    ) -> None:
        self.dm = dm
        m = dm.model
        self.gains = gains if gains is not None else WBCGains()
        self.mu = float(mu)
        nv = self.nv = m.nv
        self.nf = 2 * 3 * self.N_CORNER
        self.n = nv + self.nf
        hx, hy = FOOT_HALF * sole_scale
        self.corners = np.array([[hx, hy, 0.0], [hx, -hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0]])
        self.q_nominal = None if q_nominal is None else np.asarray(q_nominal, float).copy()
        if self.gains.swing_frame not in SWING_FRAMES:
            raise ValueError(
                f"swing_frame must be one of {', '.join(SWING_FRAMES)}, "
                f"got {self.gains.swing_frame!r}"
            )
        self._swing_rel = self.gains.swing_frame == "pelvis"

        self._init_rows()
        A0, P0 = self._init_patterns()
        self._init_scratch()
        self.qp = PersistentOSQP(
            P0,
            self.q,
            A0,
            np.full(self.m_rows, -np.inf),
            np.full(self.m_rows, np.inf),
            verbose=False,
            eps_abs=eps,
            eps_rel=eps,
            max_iter=400,
            polishing=False,
            warm_starting=True,
            adaptive_rho=True,
            check_termination=10,
        )
        self.x = np.zeros(self.n)
        self.tau = np.zeros(dm.nu)
        self.status = "unsolved"
        self.fail_count = 0
        self.safe_count = 0
        """Ticks on which :meth:`safe_command` was returned (both QP solves failed)."""
        self.safe_damping = float(safe_damping)
        self.relaxed_count = 0
        """Ticks whose QP needed the torque limits relaxed (second solve)."""
        self.timing = {"build": 0.0, "solve": 0.0, "calls": 0}

    def _init_rows(self) -> None:
        """Index bookkeeping, the workspace and the constant rows of ``A`` (friction
        pyramid, CoP rows)."""
        dm = self.dm
        nv = self.nv
        # ---- index bookkeeping (done once) ----
        if not np.array_equal(np.sort(dm.act_dof), np.arange(6, nv)):
            raise ValueError("expected one actuator per non-floating dof")
        self.dof_to_act = np.empty(nv, dtype=int)
        self.dof_to_act[dm.act_dof] = np.arange(dm.nu)
        self.tau_max_dof = np.zeros(nv)
        self.tau_max_dof[dm.act_dof] = dm.torque_limit
        self.ankle_dofs = {s: np.array([dm.legs[s].qvel[4], dm.legs[s].qvel[5]]) for s in SIDES}
        self.leg_dofs = np.concatenate([dm.legs[s].qvel for s in SIDES])
        self.leg_qpos = np.concatenate([dm.legs[s].qpos for s in SIDES])
        self.arm_dofs, self.arm_qpos = dm.arm_dofs, dm.arm_qpos
        self.fcol = {"left": slice(nv, nv + 12), "right": slice(nv + 12, nv + 24)}
        self.crow = {"left": slice(nv, nv + 6), "right": slice(nv + 6, nv + 12)}
        self.r_fr0 = nv + 12
        self.r_cop0 = self.r_fr0 + 2 * self.N_CORNER * 5
        self.m_rows = self.r_cop0 + 4

        # ---- workspace ----
        self.M = np.zeros((nv, nv))
        self.jacp = np.zeros((3, nv))
        self.jacr = np.zeros((3, nv))
        self.jdp = np.zeros((3, nv))
        self.jdr = np.zeros((3, nv))
        self.jcom = np.zeros((3, nv))
        self.Jfoot = {s: np.zeros((6, nv)) for s in SIDES}
        self.Jdqd = {s: np.zeros(6) for s in SIDES}
        self.Jrel = np.zeros((6, nv))
        self.Hk = np.zeros((3, nv))
        self.Hk_prev: np.ndarray | None = None
        self.dt = float(dm.model.opt.timestep)
        self.A = np.zeros((self.m_rows, self.n))
        self.l = np.zeros(self.m_rows)
        self.u = np.zeros(self.m_rows)

        # constant friction rows
        mu_ = self.mu
        r = self.r_fr0
        for k in range(2 * self.N_CORNER):
            c = nv + 3 * k
            self.A[r + 0, c + 0], self.A[r + 0, c + 2] = 1.0, -mu_  # fx - mu fz <= 0
            self.A[r + 1, c + 0], self.A[r + 1, c + 2] = 1.0, mu_  # fx + mu fz >= 0
            self.A[r + 2, c + 1], self.A[r + 2, c + 2] = 1.0, -mu_
            self.A[r + 3, c + 1], self.A[r + 3, c + 2] = 1.0, mu_
            self.A[r + 4, c + 2] = 1.0  # 0 <= fz <= fz_max
            self.l[r + 0], self.u[r + 0] = -np.inf, 0.0
            self.l[r + 1], self.u[r + 1] = 0.0, np.inf
            self.l[r + 2], self.u[r + 2] = -np.inf, 0.0
            self.l[r + 3], self.u[r + 3] = 0.0, np.inf
            r += 5
        self.fz_rows = {
            s: self.r_fr0 + 5 * (i * self.N_CORNER + np.arange(self.N_CORNER)) + 4
            for i, s in enumerate(SIDES)
        }
        # CoP rows (x, y) per foot and the f_z columns they weigh
        self.cop_rows = {s: self.r_cop0 + 2 * i + np.arange(2) for i, s in enumerate(SIDES)}
        self.fz_cols = {
            s: nv + 12 * i + 3 * np.arange(self.N_CORNER) + 2 for i, s in enumerate(SIDES)
        }

    def _init_patterns(self) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """The fixed sparsity patterns of ``A`` and ``P`` (placeholder values) and the
        index maps that fill their values from the dense blocks every tick."""
        nv = self.nv
        # ---- sparsity pattern of A: dense dynamic blocks + friction entries ----
        mask = np.zeros((self.m_rows, self.n), dtype=bool)
        mask[:nv, :] = True
        mask[nv : nv + 12, :nv] = True
        mask[self.r_fr0 : self.r_cop0, :] = self.A[self.r_fr0 : self.r_cop0, :] != 0.0
        for s in SIDES:
            mask[np.ix_(self.cop_rows[s], self.fz_cols[s])] = True
        rows, cols = np.nonzero(mask.T)  # column-major (CSC) order: iterate columns
        self.A_rows, self.A_cols = cols, rows  # (transposed back)
        self.A_flat = self.A_rows * self.n + self.A_cols
        A0 = sp.csc_matrix(
            (np.ones(len(self.A_rows)), (self.A_rows, self.A_cols)), shape=(self.m_rows, self.n)
        )
        A0.sort_indices()
        self._check_order(A0, self.A_rows, self.A_cols)

        # ---- pattern of P (upper triangle): dense qdd block + diagonal on forces ----
        Pm = np.zeros((self.n, self.n), dtype=bool)
        Pm[np.triu_indices(nv)] = True
        Pm[np.arange(nv, self.n), np.arange(nv, self.n)] = True
        pr, pc = np.nonzero(Pm.T)
        self.P_rows, self.P_cols = pc, pr
        # the Hessian's values, in that order: the qdd upper triangle (of the contiguous
        # qdd block Pqq, where the tasks accumulate), then the constant force diagonal
        self._n_pqq = nv * (nv + 1) // 2
        self._Pqq_flat = self.P_rows[: self._n_pqq] * nv + self.P_cols[: self._n_pqq]
        self._Px = np.full(len(self.P_rows), 2.0 * self.gains.reg_f)
        self.Pqq = np.zeros((nv, nv))
        self._Pqq_diag = self.Pqq.ravel()[:: nv + 1]  # a view: the regularization's entries
        self._reg_qdd2 = 2.0 * self.gains.reg_qdd
        P0 = sp.csc_matrix(
            (np.ones(len(self.P_rows)), (self.P_rows, self.P_cols)), shape=(self.n, self.n)
        )
        P0.sort_indices()
        self._check_order(P0, self.P_rows, self.P_cols)
        self.q = np.zeros(self.n)

        return A0, P0

    def _init_scratch(self) -> None:
        """Per-tick scratch arrays and the constants derived from the gains."""
        dm = self.dm
        nv = self.nv
        # ---- per-tick scratch and constants (the gains are read here, once) ----
        g = self.gains
        self.h = np.zeros(nv)
        self._neg_tau_max = -self.tau_max_dof
        self._neg_torque_limit = -dm.torque_limit
        self._skew = np.zeros((3, 3 * self.N_CORNER))
        # [r_k]x = [[0, -z, y], [z, 0, -x], [-y, x, 0]] for corner k in columns 3k..3k+2:
        # entry (row, col) = sign * r[k, axis]; _skew holds -[r_k]x
        skew = [(0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0)]
        skew += [(1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0)]
        ks = np.arange(self.N_CORNER)
        self._skew_dst = np.concatenate(
            [row * 3 * self.N_CORNER + 3 * ks + col for row, col, _, _ in skew]
        )
        self._skew_src = np.concatenate([3 * ks + axis for _, _, axis, _ in skew])
        self._skew_sign = np.concatenate([np.full(self.N_CORNER, -sg) for *_, sg in skew])
        self._skew_val = np.zeros(len(self._skew_src))
        self._cmap = np.empty((nv, 3 * self.N_CORNER))
        self._A_contact = {
            s: self.A[:nv, self.fcol[s]].reshape(nv, self.N_CORNER, 3) for s in SIDES
        }
        """Views of the dynamics rows' force columns of ``A``, (nv, corner, xyz)."""
        if not all(np.shares_memory(v, self.A) for v in self._A_contact.values()):
            raise RuntimeError("internal: the contact-map views must be views of A")
        self._a1 = np.zeros(1)
        self._a6 = np.zeros(6)
        self._zero2 = np.zeros(2)
        self._w2 = {
            "torso": 2.0 * np.asarray(g.torso_w, dtype=float),
            "height": 2.0 * np.array([g.height_w]),
            "com": 2.0 * np.full(2, g.com_w),
            "swing": 2.0 * np.asarray(g.swing_w, dtype=float),
            "angmom": 2.0 * np.full(2, g.angmom_w),
        }
        """Twice the task weights (see :meth:`_add_task`)."""
        parts = [
            (idx, qidx, kp, kd, w)
            for idx, qidx, kp, kd, w in (
                (self.leg_dofs, self.leg_qpos, g.posture_kp, g.posture_kd, g.posture_w),
                (self.arm_dofs, self.arm_qpos, g.arm_kp, g.arm_kd, g.arm_w),
            )
            if self.q_nominal is not None and idx.size and w > 0
        ]
        self._posture: dict[str, np.ndarray] | None = None
        """Joint posture tasks (weak on the legs, stiffer on actuated arms), stacked."""
        if parts:
            dofs = np.concatenate([p[0] for p in parts])
            diag2 = np.zeros(nv)
            diag2[dofs] = np.concatenate([np.full(p[0].size, 2.0 * p[4]) for p in parts])
            self._posture = {
                "dofs": dofs,
                "qpos": np.concatenate([p[1] for p in parts]),
                "q_nom": np.concatenate([self.q_nominal[p[1]] for p in parts]),
                "kp": np.concatenate([np.full(p[0].size, float(p[2])) for p in parts]),
                "kd": np.concatenate([np.full(p[0].size, float(p[3])) for p in parts]),
                "w2": diag2[dofs],
                "diag2": diag2,
            }

    @staticmethod
    def _check_order(Mat: sp.csc_matrix, rows: np.ndarray, cols: np.ndarray) -> None:
        col_of = np.repeat(np.arange(Mat.shape[1]), np.diff(Mat.indptr))
        if not (np.array_equal(Mat.indices, rows) and np.array_equal(col_of, cols)):
            raise RuntimeError("internal: CSC ordering mismatch")

    # ---------------------------------------------------------------------------------
    def _foot_terms(self, s: str) -> None:
        """6D Jacobian of the sole-centre site and Jdot qd (world axes)."""
        m, d = self.dm.model, self.dm.data
        leg = self.dm.legs[s]
        J = self.Jfoot[s]
        mujoco.mj_jacSite(m, d, J[:3], J[3:], leg.foot_site)
        mujoco.mj_jacDot(m, d, self.jdp, self.jdr, d.site_xpos[leg.foot_site], leg.foot_body)
        qd = d.qvel
        jd = self.Jdqd[s]
        np.matmul(self.jdp, qd, out=jd[:3])
        np.matmul(self.jdr, qd, out=jd[3:])

    def _corner_offsets(self, s: str) -> np.ndarray:
        """Sole-corner offsets from the sole centre of ``s``, world axes, (4, 3), m."""
        R = self.dm.data.site_xmat[self.dm.legs[s].foot_site].reshape(3, 3)
        return self.corners @ R.T

    def _contact_map(self, s: str) -> None:
        """Write ``-J_c'`` (nv x 12) into the dynamics rows of ``A``: minus the generalized
        force of the 4 world-frame corner forces of foot ``s``."""
        r = self._corner_offsets(s)
        J = self.Jfoot[s]
        # J_ck' f = Jp' f + Jr' (r_k x f) = (Jp' + Jr' [r_k]x) f, the four [r_k]x side by side
        S = self._skew
        np.multiply(r.ravel()[self._skew_src], self._skew_sign, out=self._skew_val)
        S.ravel()[self._skew_dst] = self._skew_val
        # the skews are stored negated: Jr' (-[r]x) - Jp' = -(Jp' + Jr' [r]x) exactly
        cm = self._cmap
        np.matmul(J[3:].T, S, out=cm)
        np.subtract(
            cm.reshape(self.nv, self.N_CORNER, 3),
            J[:3].T[:, None, :],
            out=self._A_contact[s],
        )

    def compute(self, cmd: WBCCommand) -> np.ndarray:
        """Torques (N m, actuator order) for the current MuJoCo state and ``cmd``.

        Requires current kinematics (call after ``mj_step1`` or ``mj_forward``).
        """
        t0 = time.perf_counter()
        dm = self.dm
        m, d = dm.model, dm.data
        qd = d.qvel
        mujoco.mj_fullM(m, d, self.M)
        h = self.h
        np.subtract(d.qfrc_bias, d.qfrc_passive, out=h)
        # a sum is finite exactly when every term is (short of overflow at ~1e308)
        if not (math.isfinite(qd.sum()) and math.isfinite(h.sum())):
            self.fail_count += 1
            return self.safe_command(cmd)
        self._constraints(cmd, h)
        self._cost(cmd)
        t1 = time.perf_counter()
        x, status, ok = self._solve(h)
        t2 = time.perf_counter()
        self.timing["build"] += t1 - t0
        self.timing["solve"] += t2 - t1
        self.timing["calls"] += 1
        self.status = status
        if not ok:
            self.fail_count += 1
            return self.safe_command(cmd)
        return self._torques(cmd, x, h)

    def _constraints(self, cmd: WBCCommand, h: np.ndarray) -> None:
        """The dynamics, torque, contact, friction-bound and CoP rows of ``cmd`` into ``A``,
        ``l``, ``u`` (``h``: bias minus passive forces, N or N m)."""
        nv = self.nv
        A, lo, up = self.A, self.l, self.u
        A[:nv, :nv] = self.M
        for i, s in enumerate(SIDES):
            self._foot_terms(s)
            if cmd.contact[i]:
                self._contact_map(s)
            else:
                A[:nv, self.fcol[s]] = 0.0
        # free-floating rows: l = u = -h; torque rows: -tau_max - h <= . <= tau_max - h
        np.subtract(self._neg_tau_max, h, out=lo[:nv])
        np.subtract(self.tau_max_dof, h, out=up[:nv])
        np.negative(h[:6], out=up[:6])
        lo[self.r_cop0 :] = -np.inf  # CoP rows free unless a foot below commands a CoP
        up[self.r_cop0 :] = np.inf
        for i, s in enumerate(SIDES):
            rows_c = self.crow[s]
            A[rows_c, :nv] = self.Jfoot[s]
            fz = self.fz_rows[s]
            if cmd.contact[i]:
                np.negative(self.Jdqd[s], out=lo[rows_c])
                up[rows_c] = lo[rows_c]
                up[fz] = cmd.f_max[i] / self.N_CORNER
                lo[fz] = min(cmd.f_min[i], cmd.f_max[i]) / self.N_CORNER
                if cmd.cop_active[i]:
                    # sum_k f_z,k (r_k - d) = 0 with r_k the corner offsets (world x, y)
                    r = self._corner_offsets(s)
                    rc = self.cop_rows[s]
                    fc = self.fz_cols[s]
                    A[rc[0], fc] = r[:, 0] - cmd.cop[i, 0]
                    A[rc[1], fc] = r[:, 1] - cmd.cop[i, 1]
                    lo[rc] = 0.0
                    up[rc] = 0.0
                elif cmd.zero_ankle[i]:
                    ad = self.ankle_dofs[s]
                    lo[ad] = up[ad] = -h[ad]
            else:
                lo[rows_c] = -np.inf
                up[rows_c] = np.inf
                lo[fz] = 0.0
                up[fz] = 0.0

    def _cost(self, cmd: WBCCommand) -> None:
        """The tasks of ``cmd`` into the qdd block ``Pqq`` of the Hessian and ``q`` (the
        force block is constant): torso orientation, pelvis height, CoM (double support),
        swing foot, angular momentum (if weighted), joint posture, regularization."""
        dm, g = self.dm, self.gains
        m, d = dm.model, dm.data
        qd = d.qvel
        self.Pqq[:] = 0.0
        self.q[:] = 0.0
        pelvis = dm.pelvis_body
        w2 = self._w2

        # torso orientation (pelvis angular acceleration, world axes)
        mujoco.mj_jacBody(m, d, self.jacp, self.jacr, pelvis)
        R = d.xmat[pelvis].reshape(3, 3)
        w_world = self.jacr @ qd
        e = orientation_error(R, cmd.torso_R)
        a = g.torso_kp * e - g.torso_kd * w_world
        self._add_task(self.jacr, a, w2["torso"])
        # pelvis height (free-joint origin: Jdot qd = 0)
        zerr = cmd.pelvis_height - d.xpos[pelvis, 2]
        zd = self.jacp[2] @ qd
        a_z = (
            cmd.pelvis_height_acc + g.height_kp * zerr + g.height_kd * (cmd.pelvis_height_vel - zd)
        )
        self._a1[0] = a_z
        self._add_task(self.jacp[2:3], self._a1, w2["height"])
        # CoM x, y (double support)
        if cmd.com_xy is not None:
            mujoco.mj_jacSubtreeCom(m, d, self.jcom, pelvis)
            c = d.subtree_com[pelvis]
            Jc = self.jcom[:2]
            cv = Jc @ qd
            vdes = self._zero2 if cmd.com_xy_vel is None else cmd.com_xy_vel
            a_c = g.com_kp * (cmd.com_xy - c[:2]) + g.com_kd * (vdes - cv)
            self._add_task(Jc, a_c, w2["com"])
        # swing foot
        if cmd.swing_side is not None:
            s = cmd.swing_side
            J = self.Jfoot[s]
            site = dm.legs[s].foot_site
            p = d.site_xpos[site]
            v6 = J @ qd
            a6 = self._a6
            a6[:3] = (
                cmd.swing_acc
                + g.swing_kp * (cmd.swing_pos - p)
                + g.swing_kd * (cmd.swing_vel - v6[:3])
            )
            Rf = d.site_xmat[site].reshape(3, 3)
            a6[3:] = g.swing_rot_kp * orientation_error(Rf, cmd.swing_R) - g.swing_rot_kd * v6[3:]
            a6 -= self.Jdqd[s]
            if self._swing_rel:
                # r = p_foot - p_pelvis: J_r = J_foot - [I 0] (the free joint's linear
                # velocity is the pelvis origin's, world axes; its Jdot qd is 0)
                Jr = self.Jrel
                Jr[:] = J
                Jr[:3, :3] -= np.eye(3)
                a6[:3] -= self.x[:3]
                J = Jr
            self._add_task(J, a6, w2["swing"])
        # centroidal angular momentum (x, y): k_dot = H qdd + H_dot qd, H_dot by difference
        if g.angmom_w > 0.0:
            mujoco.mj_angmomMat(m, d, self.Hk, pelvis)
            k = self.Hk @ qd
            if self.Hk_prev is not None:
                hdq = (self.Hk - self.Hk_prev) @ qd / self.dt
            else:
                hdq = np.zeros(3)
                self.Hk_prev = np.empty_like(self.Hk)
            self.Hk_prev[:] = self.Hk
            a_k = -g.angmom_kd * k[:2] - hdq[:2]
            self._add_task(self.Hk[:2], a_k, w2["angmom"])
        # joint posture tasks: weak on the legs, stiffer on actuated arms (none if fixed)
        pp = self._posture
        if pp is not None:
            # legs and arms at once: their dofs are disjoint, the entries' formulas are theirs
            a_p = pp["kp"] * (pp["q_nom"] - d.qpos[pp["qpos"]]) - pp["kd"] * qd[pp["dofs"]]
            self._Pqq_diag += pp["diag2"]
            self.q[pp["dofs"]] -= pp["w2"] * a_p
        self._Pqq_diag += self._reg_qdd2

    def _solve(self, h: np.ndarray) -> tuple[np.ndarray | None, str, bool]:
        """Solve the QP (again with relaxed torque limits when the first solve fails): the
        primal solution, OSQP's status and whether the solution is usable."""
        nv = self.nv
        A, lo, up = self.A, self.l, self.u
        Px = self._Px
        Px[: self._n_pqq] = self.Pqq.ravel()[self._Pqq_flat]
        self.qp.update(Px, A.ravel()[self.A_flat], self.q, lo, up)
        x, status = self.qp.solve()
        ok = x is not None and status in _OK and math.isfinite(x.sum())
        if not ok:
            # Usually the torque limits cannot be met together with the contact and
            # zero-ankle equalities: re-solve with the limits relaxed (the torques are
            # clipped below) from a cold start, instead of replaying a stale torque.
            self.relaxed_count += 1
            big = 10.0 * self.tau_max_dof[6:]
            lo[6:nv] = np.minimum(lo[6:nv], -big - h[6:])
            up[6:nv] = np.maximum(up[6:nv], big - h[6:])
            self.qp.update_bounds(lo, up)
            self.qp.warm_start(np.zeros(self.n), np.zeros(self.m_rows))
            x, status = self.qp.solve()
            ok = x is not None and status in _OK and math.isfinite(x.sum())
        return x, status, ok

    def _torques(self, cmd: WBCCommand, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Joint torques (N m, actuator order) of the solution ``x``, within the limits;
        zero on the free stance ankle."""
        dm = self.dm
        nv = self.nv
        A = self.A
        self.x[:] = x
        # A[:nv, nv:] holds -J_c', so S' tau = M qdd + h - J_c' f = M qdd + h + A[:nv, nv:] f
        tau_full = self.M @ x[:nv] + h + A[:nv, nv:] @ x[nv:]
        tau = tau_full[dm.act_dof]
        np.minimum(tau, dm.torque_limit, out=tau)
        np.maximum(tau, self._neg_torque_limit, out=tau)
        for i, s in enumerate(SIDES):
            if cmd.contact[i] and cmd.zero_ankle[i] and not cmd.cop_active[i]:
                tau[dm.legs[s].act[4:6]] = 0.0
        self.tau = tau
        return tau

    def safe_command(self, cmd: WBCCommand) -> np.ndarray:
        """The defined command when no QP solution is usable (counted in ``safe_count``).

        Zero torque on the ankle (pitch, roll) of every foot in contact whose ankle is
        meant to be free (``zero_ankle``: the stance foot while walking, whatever its CoP
        command), and joint damping ``-safe_damping * qdot`` (N m) on every other joint,
        within the torque limits. Replaying the previous tick's torque instead could put
        the last swing foot's ankle torque on the new stance ankle after a touchdown.
        """
        dm = self.dm
        self.safe_count += 1
        qd = np.nan_to_num(self.dm.data.qvel[dm.act_dof], nan=0.0, posinf=0.0, neginf=0.0)
        tau = -self.safe_damping * qd
        np.clip(tau, -dm.torque_limit, dm.torque_limit, out=tau)
        for i, s in enumerate(SIDES):
            if cmd.contact[i] and cmd.zero_ankle[i]:
                tau[dm.legs[s].act[4:6]] = 0.0
        self.tau = tau
        return tau

    def _add_task(self, J: np.ndarray, a: np.ndarray, w2: np.ndarray) -> None:
        """Add ``|J qdd - a|^2_W`` to the qdd block of the cost (``0.5 x'Px + q'x``);
        ``w2`` is twice the task weights ``W`` (diagonal)."""
        # (J' 2W) J = 2 (J' W) J exactly: scaling by 2 is exact in floating point
        JW2 = J.T * w2
        self.Pqq += JW2 @ J
        self.q[: self.nv] -= JW2 @ a

    def contact_forces(self) -> np.ndarray:
        """Last solution's corner forces, shape (2, 4, 3) (foot, corner, xyz), world, N."""
        return self.x[self.nv :].reshape(2, self.N_CORNER, 3)
