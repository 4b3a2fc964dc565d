"""Task-space inverse-dynamics whole-body controller (a dense QP, DAQP), run at 1 kHz.

Decision variables ``x = [f (12 per foot in contact), qdd (nv)]``: world-frame point
forces at the four sole corners of each foot in contact (N), then the generalized
accelerations. A foot out of contact has no force variables: its forces are zero, so the
QP of single support is smaller than that of double support (one buffer set per contact
set, :class:`_ContactQP`). Torques are eliminated through the actuated rows of the
dynamics.

Constraints (rows of ``A``, then simple bounds on the forces)::

    M_b qdd - J_cb' f          = -h_b                 floating base (6 rows)
    M_a qdd - J_ca' f  in [-tau_max, tau_max] - h_a   joint torques (nv - 6 rows; = -h_a
                                                      for a zero-torque joint, e.g. the
                                                      stance ankle)
    J_foot qdd         = -Jdot_foot qd                per foot in contact (6 rows)
    |f_x|, |f_y| <= mu f_z                            linearized friction pyramid per corner
    sum_k f_z,k (r_k - d)     = 0                     CoP at offset d (x, y) from the sole
                                                      centre, for a foot with a CoP command
                                                      (2 rows per foot; free otherwise)
    f_min / 4 <= f_z <= f_max / 4                     simple bounds per corner

with ``h = qfrc_bias - qfrc_passive``. The cost is
``sum_i w_i |J_i qdd + Jdot_i qd - a_i|^2 + reg |qdd|^2 + reg_f |f|^2`` with task
accelerations ``a_i = a_ff + Kp e + Kd e_dot``. The tasks: pelvis orientation and height,
CoM x, y (double support), swing foot (position and orientation), centroidal angular
momentum x, y (:attr:`WBCGains.angmom_w`: off by default; the MuJoCo loop runs it at
:attr:`~footstep_opt.sim.settings.LoopSettings.angmom_weight`), joint posture (legs, and
actuated arms). The swing-foot position task is the foot's
world acceleration, or (``WBCGains.swing_frame = "pelvis"``) its acceleration relative to
the pelvis origin, whose Jacobian has no pelvis-translation columns. The task Jacobians
are stacked in one preallocated matrix, so the Hessian block is one product a tick.

The QP is solved exactly (to DAQP's primal tolerance). Each tick first solves it on the
previous tick's active set and keeps that point when it passes the whole QP's optimality
checks (:mod:`footstep_opt.sim.active_set`); otherwise DAQP's dual active-set method solves
it, and its active set is the next guess. ``python -m footstep_studies.wbc_qp_bench``
compares both with OSQP, ProxQP, PIQP and quadprog on QPs logged from the loop
(docs/loops.md#the-whole-body-qp).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import daqp
import mujoco
import numpy as np

from footstep_opt.sim.active_set import (
    ActiveSetWork,
    equalities_only,
    solve_on_active_set,
    state_from_multipliers,
)
from footstep_opt.sim.model import FOOT_HALF, SIDES, DigitModel
from footstep_opt.sim.settings import WBCGains
from footstep_opt.sim.wbc_kernels import (
    FREE,
    GAIN_NAMES,
    all_finite,
    fill_constraints,
    joint_torques,
    mark_equalities,
    orientation_error,  # noqa: F401 - part of this module's interface
    rows_violated,
    scatter_solution,
    tasks_and_cost,
)

DAQP_STATUS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}
"""DAQP's exit flags (``>= 1``: a solution)."""

DUAL_TOL = 1e-12
"""Dual tolerance of the active-set guess's optimality check (DAQP's default)."""

SWING_FRAMES = ("world", "pelvis")
"""Frames of the swing-foot position task (:attr:`WBCGains.swing_frame`)."""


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


class _ContactQP:
    """The dense QP of one contact set: its layout and buffers (DAQP's form).

    ``feet``: the sides in contact, in :data:`SIDES` order; each has 12 force variables
    (4 corners x world xyz) at the front of ``x``, then the ``nv`` accelerations. The rows
    of ``A`` come in two parts. The core: the dynamics rows of the floating base and the
    four ankle joints, then per foot its contact rows (6) and CoP rows (2). Then the rows
    that are rarely active: the dynamics rows of the other joints (their torque limits)
    and per foot its friction rows (16). ``dof_row`` maps a dof to its dynamics row.
    ``bu``/``bl`` hold the simple bounds of the force variables first, then the rows'
    bounds (DAQP's convention); ``sense`` marks the equalities.
    """

    def __init__(
        self,
        feet: tuple[str, ...],
        nv: int,
        n_corner: int,
        mu: float,
        reg_f: float,
        ankle_dofs: np.ndarray,
    ) -> None:
        self.feet = feet
        self.feet_idx = np.array([SIDES.index(s) for s in feet], dtype=np.intp)
        nf = self.nf = 3 * n_corner * len(feet)
        n = self.n = nf + nv
        self.fcol = {s: slice(12 * i, 12 * i + 12) for i, s in enumerate(feet)}
        nfeet = len(feet)
        core = [*range(6), *ankle_dofs.ravel().tolist()]
        others = [v for v in range(6, nv) if v not in core]
        n_core = len(core)
        r_c0 = n_core
        r_cop0 = r_c0 + 6 * nfeet
        self.m_core = r_cop0 + 2 * nfeet
        """Rows of the core QP (solved first)."""
        self.dof_row = np.empty(nv, dtype=np.intp)
        self.dof_row[core] = np.arange(n_core)
        self.dof_row[others] = self.m_core + np.arange(len(others))
        r_fr0 = self.m_core + nv - n_core
        m = self.m = r_fr0 + 4 * n_corner * nfeet
        self.crow = {s: slice(r_c0 + 6 * i, r_c0 + 6 * i + 6) for i, s in enumerate(feet)}
        self.act_rows = nf + self.dof_row[6:]
        """Entries of ``bl``/``bu`` of the joints' torque rows."""
        self.H = np.zeros((n, n))
        self.H.ravel()[: nf * (n + 1) : n + 1] = 2.0 * reg_f
        self.f = np.zeros(n)
        self.A = np.zeros((m, n))
        self.bu = np.full(nf + m, FREE)
        self.bl = np.full(nf + m, -FREE)
        self.sense = np.zeros(nf + m, dtype=np.intc)
        self.work = ActiveSetWork(n, nf, m)
        """The active-set guess (the last solution's active set) and its buffers."""
        A, bu, bl = self.A, self.bu, self.bl
        r = r_fr0
        for k in range(n_corner * nfeet):  # |f_x|, |f_y| <= mu f_z, constant rows
            c = 3 * k
            for axis in (0, 1):
                A[r, c + axis], A[r, c + 2] = 1.0, -mu  # f - mu fz <= 0
                bu[nf + r] = 0.0
                A[r + 1, c + axis], A[r + 1, c + 2] = 1.0, mu  # f + mu fz >= 0
                bl[nf + r + 1] = 0.0
                r += 2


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
    primal_tol : float
        DAQP's primal feasibility tolerance (the constraints' units: N, N m, m/s^2).
    safe_damping : float
        Joint damping of the safe command, N m s/rad (see :meth:`safe_command`).
    warm_active_set : bool
        Solve on the last tick's active set first (see :meth:`_solve`); False: DAQP every
        tick.

    Attributes
    ----------
    timing : dict[str, float]
        Accumulated wall time (s) of ``'build'`` (MuJoCo quantities and matrices) and
        ``'solve'`` (the QP) over all calls; ``calls`` counts the calls.
    x : (nv + 24,) array
        The last solution in the fixed layout ``[qdd (nv), f_L (12), f_R (12)]`` (zero
        forces for a foot out of contact).
    qp_log : list or None
        When a list, every tick's QP is appended to it as a dict (``H``, ``f``, ``A``,
        ``bu``, ``bl``, ``sense``, ``nf``, ``x``: DAQP's form, copies), for
        ``footstep_studies.wbc_qp_bench``.
    """

    N_CORNER = 4

    def __init__(
        self,
        dm: DigitModel,
        mu: float = 0.6,
        gains: WBCGains | None = None,
        sole_scale: float = 0.9,
        q_nominal: np.ndarray | None = None,
        primal_tol: float = 1e-6,
        safe_damping: float = 10.0,
        warm_active_set: bool = True,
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
        self.primal_tol = float(primal_tol)
        self.warm_active_set = bool(warm_active_set)

        self._init_rows()
        self._init_scratch()
        self.qps = {
            key: _ContactQP(
                tuple(s for s, c in zip(SIDES, key, strict=True) if c),
                nv,
                self.N_CORNER,
                self.mu,
                self.gains.reg_f,
                self._ankle_dofs,
            )  # fmt: skip
            for key in ((True, True), (True, False), (False, True), (False, False))
        }
        """The dense QP of each contact set (left, right in contact)."""
        self.x = np.zeros(self.n)
        self.tau = np.zeros(dm.nu)
        self.status = "unsolved"
        self.fail_count = 0
        self.safe_count = 0
        """Ticks on which :meth:`safe_command` was returned (both QP solves failed)."""
        self.safe_damping = float(safe_damping)
        self.relaxed_count = 0
        """Ticks whose QP needed the torque limits relaxed (third solve)."""
        self.full_solves = 0
        """Ticks whose core QP's solution broke a torque-limit or friction row, so that the
        whole QP was solved (see :meth:`_solve`)."""
        self.guess_solves = 0
        """Ticks solved on the last tick's active set, without DAQP (see :meth:`_solve`)."""
        self.timing = {"build": 0.0, "solve": 0.0, "calls": 0}
        self.qp_log: list[dict] | None = None

    def _init_rows(self) -> None:
        """Index bookkeeping and the workspace."""
        dm = self.dm
        nv = self.nv
        if not np.array_equal(np.sort(dm.act_dof), np.arange(6, nv)):
            raise ValueError("expected one actuator per non-floating dof")
        self.tau_max_dof = np.zeros(nv)
        self.tau_max_dof[dm.act_dof] = dm.torque_limit
        self.ankle_dofs = {s: np.array([dm.legs[s].qvel[4], dm.legs[s].qvel[5]]) for s in SIDES}
        self.leg_dofs = np.concatenate([dm.legs[s].qvel for s in SIDES])
        self.leg_qpos = np.concatenate([dm.legs[s].qpos for s in SIDES])
        self.arm_dofs, self.arm_qpos = dm.arm_dofs, dm.arm_qpos
        self.fcol = {"left": slice(nv, nv + 12), "right": slice(nv + 12, nv + 24)}
        """Force columns of each foot in :attr:`x`."""

        self.M = np.zeros((nv, nv))
        self.jacp = np.zeros((3, nv))
        self.jcom = np.zeros((3, nv))
        self._Jfoot = np.zeros((2, 6, nv))
        self._Jdqd = np.zeros((2, 6))
        self._Jdot = np.zeros((2, 6, nv))
        self.Jfoot = {s: self._Jfoot[i] for i, s in enumerate(SIDES)}
        """Sole-centre site Jacobians (translation, rotation rows; world axes)."""
        self.Jdqd = {s: self._Jdqd[i] for i, s in enumerate(SIDES)}
        self._foot_sites = np.array([dm.legs[s].foot_site for s in SIDES])
        d = dm.data
        self._foot_args = [
            (self._Jfoot[i][:3], self._Jfoot[i][3:], dm.legs[s].foot_site, self._Jdot[i][:3],
             self._Jdot[i][3:], d.site_xpos[dm.legs[s].foot_site], dm.legs[s].foot_body)
            for i, s in enumerate(SIDES)
        ]  # fmt: skip
        """``mj_jacSite``/``mj_jacDot`` arguments per foot: views made once."""
        self._Rfoot_buf = np.zeros((2, 9))
        self._ankle_dofs = np.array([self.ankle_dofs[s] for s in SIDES], dtype=np.intp)
        self._act_dof = np.asarray(dm.act_dof, dtype=np.intp)
        self._torque_limit = np.asarray(dm.torque_limit, dtype=float)
        self._zero_act = np.zeros(dm.nu, dtype=bool)
        self._ankle_act = {s: dm.legs[s].act[4:6] for s in SIDES}
        self._empty = np.zeros(0)
        self.Jrel = np.zeros((6, nv))
        self.Hk = np.zeros((3, nv))
        self.dt = float(dm.model.opt.timestep)

    def _init_scratch(self) -> None:
        """The stacked task rows, per-tick scratch and the constants derived from the
        gains."""
        dm = self.dm
        nv = self.nv
        g = self.gains
        self.h = np.zeros(nv)
        # the stacked tasks: rows of J_task, their accelerations and twice their weights
        # (0 for a task that is off this tick)
        self.task_rows = {
            "torso": slice(0, 3), "height": slice(3, 4), "com": slice(4, 6),
            "swing": slice(6, 12), "angmom": slice(12, 14),
        }  # fmt: skip
        self.J_task = np.zeros((14, nv))
        self.a_task = np.zeros(14)
        self.w2_task = np.zeros(14)
        self._w2 = {
            "torso": 2.0 * np.asarray(g.torso_w, dtype=float),
            "height": 2.0 * np.array([g.height_w]),
            "com": 2.0 * np.full(2, g.com_w),
            "swing": 2.0 * np.asarray(g.swing_w, dtype=float),
            "angmom": 2.0 * np.full(2, g.angmom_w),
        }
        """Twice the task weights (the cost is ``0.5 x'Hx + f'x``)."""
        tr = self.task_rows
        self.w2_task[tr["torso"]] = self._w2["torso"]
        self.w2_task[tr["height"]] = self._w2["height"]
        self.w2_task[tr["angmom"]] = self._w2["angmom"]
        self._posture = self._posture_task()
        """Joint posture tasks (weak on the legs, stiffer on actuated arms), stacked."""
        # the constant diagonal of the acceleration block: posture weights, regularization
        self._diag2 = np.full(nv, 2.0 * g.reg_qdd)
        if self._posture is not None:
            self._diag2 += self._posture["diag2"]
        pp = self._posture
        self._post_dofs = pp["dofs"] if pp else np.zeros(0, dtype=np.intp)
        self._post_w2 = pp["w2"] if pp else np.zeros(0)
        self._a_post = np.zeros(len(self._post_dofs))
        none_i, none_f = np.zeros(0, dtype=np.intp), np.zeros(0)
        self._post_gains = (
            (pp["kp"], pp["kd"], pp["q_nom"], pp["qpos"])
            if pp
            else (none_f, none_f, none_f, none_i)
        )
        """The posture tasks' gains, nominal angles and qpos addresses (empty: none)."""
        d = dm.data
        # MjData's fixed-size arrays, viewed once (each attribute access builds a new view)
        self._qvel, self._qpos = d.qvel, d.qpos
        self._qfrc_bias, self._qfrc_passive = d.qfrc_bias, d.qfrc_passive
        self._site_xpos, self._site_xmat = d.site_xpos, d.site_xmat
        self._xmat_pelvis = d.xmat[dm.pelvis_body]
        self._xpos_pelvis = d.xpos[dm.pelvis_body]
        self._com_pelvis = d.subtree_com[dm.pelvis_body]
        self._w2_on = np.concatenate([self._w2[k] for k in self.task_rows])
        """Twice each task row's weight, when its task is on."""
        self._gains = np.array([float(getattr(g, k)) for k in GAIN_NAMES])
        self._cv = np.zeros(16)
        self._flags = np.zeros(4, dtype=np.intp)
        self._flags[2] = self._swing_rel
        self._jacr = self.J_task[self.task_rows["torso"]]
        self._eye3 = np.eye(3)
        self._Rfoot = np.zeros((2, 9))
        self.Hk_prev = np.zeros((3, nv))
        self._have_hk = False

    def _posture_task(self) -> dict[str, np.ndarray] | None:
        """The joint posture tasks' indices, gains and twice their weights (None: none)."""
        g = self.gains
        parts = [
            (idx, qidx, kp, kd, w)
            for idx, qidx, kp, kd, w in (
                (self.leg_dofs, self.leg_qpos, g.posture_kp, g.posture_kd, g.posture_w),
                (self.arm_dofs, self.arm_qpos, g.arm_kp, g.arm_kd, g.arm_w),
            )
            if self.q_nominal is not None and idx.size and w > 0
        ]
        if not parts:
            return None
        dofs = np.concatenate([p[0] for p in parts])
        diag2 = np.zeros(self.nv)
        diag2[dofs] = np.concatenate([np.full(p[0].size, 2.0 * p[4]) for p in parts])
        return {
            "dofs": dofs.astype(np.intp),
            "qpos": np.concatenate([p[1] for p in parts]).astype(np.intp),
            "q_nom": np.concatenate([self.q_nominal[p[1]] for p in parts]),
            "kp": np.concatenate([np.full(p[0].size, float(p[2])) for p in parts]),
            "kd": np.concatenate([np.full(p[0].size, float(p[3])) for p in parts]),
            "w2": diag2[dofs],
            "diag2": diag2,
        }

    # ---------------------------------------------------------------------------------
    def _foot_terms(self) -> None:
        """6D Jacobians of both sole-centre sites and their time derivatives (world axes);
        ``fill_constraints`` forms ``Jdot qd``."""
        m, d = self.dm.model, self.dm.data
        jac_site, jac_dot = mujoco.mj_jacSite, mujoco.mj_jacDot
        for Jp, Jr, site, Jdp, Jdr, point, body in self._foot_args:
            jac_site(m, d, Jp, Jr, site)
            jac_dot(m, d, Jdp, Jdr, point, body)

    def compute(self, cmd: WBCCommand) -> np.ndarray:
        """Torques (N m, actuator order) for the current MuJoCo state and ``cmd``.

        Requires current kinematics (call after ``mj_step1`` or ``mj_forward``).
        """
        t0 = time.perf_counter()
        dm = self.dm
        m, d = dm.model, dm.data
        qd = self._qvel
        h = self.h
        np.subtract(self._qfrc_bias, self._qfrc_passive, out=h)
        # a sum is finite exactly when every term is (short of overflow at ~1e308)
        if not all_finite(qd, h):
            self.fail_count += 1
            return self.safe_command(cmd)
        qp = self.qps[(bool(cmd.contact[0]), bool(cmd.contact[1]))]
        mujoco.mj_fullM(m, d, self.M)
        self._foot_terms()
        self._Rfoot = np.take(self._site_xmat, self._foot_sites, axis=0, out=self._Rfoot_buf)
        fill_constraints(
            qp.A, qp.bl, qp.bu, qp.sense, qp.nf, qp.feet_idx, qp.dof_row, qp.m_core,
            self.M, h, self.tau_max_dof,
            self._Jfoot, self._Jdot, qd, self._Jdqd, self._Rfoot, self.corners,
            cmd.f_min, cmd.f_max, cmd.cop_active, cmd.cop, cmd.zero_ankle, self._ankle_dofs,
        )  # fmt: skip
        self._cost(cmd, qp)
        t1 = time.perf_counter()
        x, status, ok = self._solve(h, qp)
        t2 = time.perf_counter()
        self.timing["build"] += t1 - t0
        self.timing["solve"] += t2 - t1
        self.timing["calls"] += 1
        self.status = status
        if not ok:
            self.fail_count += 1
            return self.safe_command(cmd)
        return self._torques(cmd, x, h, qp)

    def _cost(self, cmd: WBCCommand, qp: _ContactQP) -> None:
        """The tasks of ``cmd`` into the acceleration block of the Hessian and ``f`` (the
        force block is constant): torso orientation, pelvis height, CoM (double support),
        swing foot, angular momentum (if weighted), joint posture, regularization
        (:func:`~footstep_opt.sim.wbc_kernels.task_accelerations`)."""
        dm, g = self.dm, self.gains
        m, d = dm.model, dm.data
        pelvis = dm.pelvis_body
        mujoco.mj_jacBody(m, d, self.jacp, self._jacr, pelvis)
        cv, flags = self._cv, self._flags
        cv[0] = cmd.pelvis_height
        cv[1] = cmd.pelvis_height_vel
        cv[2] = cmd.pelvis_height_acc
        flags[0] = cmd.com_xy is not None
        if flags[0]:
            mujoco.mj_jacSubtreeCom(m, d, self.jcom, pelvis)
            cv[3:5] = cmd.com_xy
            cv[5:7] = 0.0 if cmd.com_xy_vel is None else cmd.com_xy_vel
        side = cmd.swing_side
        swing_R = self._eye3
        if side is None:
            flags[1] = -1
        else:
            flags[1] = SIDES.index(side)
            cv[7:10] = cmd.swing_pos
            cv[10:13] = cmd.swing_vel
            cv[13:16] = cmd.swing_acc
            swing_R = cmd.swing_R
        if g.angmom_w > 0.0:
            mujoco.mj_angmomMat(m, d, self.Hk, pelvis)
            flags[3] = 2 if self._have_hk else 1
            self._have_hk = True
        tasks_and_cost(
            qp.H, qp.f, qp.nf, self.J_task, self.a_task, self.w2_task, self._w2_on,
            self._gains, flags, cv, self._qvel, self._qpos, self._xmat_pelvis,
            self._xpos_pelvis, self.jacp, self.jcom, self._com_pelvis, self._Jfoot,
            self._Jdqd, self._site_xpos, self._foot_sites, self._Rfoot, cmd.torso_R, swing_R,
            self.x, self.Hk, self.Hk_prev, self.dt, self._diag2, self._post_dofs,
            self._post_w2, self._a_post, *self._post_gains,
        )  # fmt: skip
        if self._swing_rel and side is not None:
            self.Jrel[:] = self.J_task[self.task_rows["swing"]]

    def _solve(self, h: np.ndarray, qp: _ContactQP) -> tuple[np.ndarray | None, str, bool]:
        """Solve the QP: the primal solution (the QP's layout), DAQP's status and whether it
        is usable.

        With :attr:`warm_active_set`, the QP is first solved on the active set of the last
        solution of this contact set (:func:`~footstep_opt.sim.active_set.solve_on_active_set`);
        a point that passes the whole QP's optimality checks is its optimum and is returned.
        Otherwise DAQP solves it as follows, and the active set of its solution is the next
        guess. The core QP (without the other joints' torque-limit rows and the friction rows) is
        solved first. When its solution meets those rows too (within ``primal_tol``), it
        is the whole QP's solution: the whole QP has a smaller feasible set that contains
        it. Otherwise the whole QP is solved; when that fails as well, again with relaxed
        torque limits.
        """
        w = qp.work
        if self.warm_active_set and solve_on_active_set(
            qp.H, qp.f, qp.A, qp.bl, qp.bu, qp.sense, qp.nf, qp.m, w.state, self.primal_tol,
            DUAL_TOL, w.x, w.lam, w.Lq, w.Y, w.S, w.rhs, w.w, w.v, w.idx,
        ):  # fmt: skip
            self.guess_solves += 1
            self._log(qp, w.x, 1, "guess")
            return w.x, DAQP_STATUS[1], True
        x, flag, lam = self._daqp(qp, qp.m_core)
        if flag >= 1 and all_finite(x, self._empty):
            if not rows_violated(qp.A, x, qp.bl, qp.bu, qp.nf, qp.m_core, qp.m, self.primal_tol):
                state_from_multipliers(lam, qp.sense, qp.nf + qp.m_core, w.state)
                self._log(qp, x, flag, "core")
                return x, DAQP_STATUS[flag], True
        self.full_solves += 1
        x, flag, lam = self._daqp(qp, qp.m)
        ok = flag >= 1 and all_finite(x, self._empty)
        if ok:
            state_from_multipliers(lam, qp.sense, qp.nf + qp.m, w.state)
        if not ok:
            # Usually the torque limits cannot be met together with the contact and
            # zero-ankle equalities: re-solve with the limits relaxed (the torques are
            # clipped below), instead of replaying a stale torque.
            self.relaxed_count += 1
            big = 10.0 * self.tau_max_dof[6:]
            r = qp.act_rows
            qp.bl[r] = np.minimum(qp.bl[r], -big - h[6:])
            qp.bu[r] = np.maximum(qp.bu[r], big - h[6:])
            mark_equalities(qp.bl, qp.bu, qp.sense)
            x, flag, _ = self._daqp(qp, qp.m)
            ok = flag >= 1 and all_finite(x, self._empty)
            equalities_only(qp.sense, w.state)  # the relaxed QP's active set is no guess
        self._log(qp, x, flag, "whole")
        return x, DAQP_STATUS.get(flag, f"exit flag {flag}"), ok

    def _daqp(self, qp: _ContactQP, rows: int) -> tuple[np.ndarray, int, np.ndarray]:
        """One DAQP solve of ``qp`` with its first ``rows`` rows: the primal solution,
        DAQP's exit flag and the multipliers (DAQP's sign convention)."""
        k = qp.nf + rows
        x, _, flag, info = daqp.solve(
            qp.H, qp.f, qp.A[:rows], qp.bu[:k], qp.bl[:k], qp.sense[:k],
            primal_tol=self.primal_tol,
        )  # fmt: skip
        return x, int(flag), info["lam"]

    def _log(self, qp: _ContactQP, x: np.ndarray, flag: int, stage: str) -> None:
        """Append this tick's whole QP and its solution to :attr:`qp_log` (if a list)."""
        if self.qp_log is not None:
            self.qp_log.append(
                {"H": qp.H.copy(), "f": qp.f.copy(), "A": qp.A.copy(), "bu": qp.bu.copy(),
                 "bl": qp.bl.copy(), "sense": qp.sense.copy(), "nf": qp.nf,
                 "m_core": qp.m_core, "x": x.copy(), "flag": int(flag), "stage": stage}
            )  # fmt: skip

    def _torques(self, cmd: WBCCommand, x: np.ndarray, h: np.ndarray, qp: _ContactQP) -> np.ndarray:
        """Joint torques (N m, actuator order) of the solution ``x``, within the limits;
        zero on the free stance ankle."""
        dm = self.dm
        scatter_solution(x, qp.nf, qp.feet_idx, self.nv, self.x)
        zero = self._zero_act
        zero[:] = False
        for i, s in enumerate(SIDES):
            if cmd.contact[i] and cmd.zero_ankle[i] and not cmd.cop_active[i]:
                zero[self._ankle_act[s]] = True
        tau = np.empty(dm.nu)
        joint_torques(qp.A, qp.dof_row, x, h, self._act_dof, self._torque_limit, zero, tau)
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

    def contact_forces(self) -> np.ndarray:
        """Last solution's corner forces, shape (2, 4, 3) (foot, corner, xyz), world, N."""
        return self.x[self.nv :].reshape(2, self.N_CORNER, 3)
