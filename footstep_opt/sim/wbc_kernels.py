"""Compiled (numba) kernels of the whole-body QP's per-tick assembly.

The 1 kHz controller (:mod:`footstep_opt.sim.wbc`) spends most of a tick in small array
operations once the QP itself is dense and exact; each kernel here replaces tens of numpy
calls by one. They take the MuJoCo quantities (mass matrix, Jacobians, site rotations) and
write into the QP buffers of one contact set in place. Compiled on first use and cached
beside this file (``cache=True``); every kernel is also plain Python, so
``NUMBA_DISABLE_JIT=1`` runs the same arithmetic uncompiled (slowly, for debugging).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FREE = 1e30
"""DAQP's infinity: a bound at or beyond it does not constrain."""
EQUALITY = 5
"""DAQP's constraint sense of an equality (active and immutable)."""


@njit(cache=True)
def orientation_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Rotation vector (rad, world axes) that takes ``R`` to ``R_des``.

    Both are 3x3 body-to-world rotation matrices.
    """
    E = R_des @ R.T
    cos = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    cos = min(max(cos, -1.0), 1.0)
    v = np.empty(3)
    v[0] = 0.5 * (E[2, 1] - E[1, 2])
    v[1] = 0.5 * (E[0, 2] - E[2, 0])
    v[2] = 0.5 * (E[1, 0] - E[0, 1])
    ang = math.acos(cos)
    if ang < 1e-6:
        return v
    return v * (ang / math.sin(ang))


@njit(cache=True)
def fill_constraints(
    A, bl, bu, sense, nf, feet, dof_row, m_core, M, h, tau_max, Jfoot, Jdot, qd, Jdqd,
    Rfoot, corners,
    f_min, f_max, cop_active, cop, zero_ankle, ankle_dofs,
):  # fmt: skip  # pragma: no cover
    """The rows and bounds of one contact set's QP (DAQP's form), in place.

    Parameters
    ----------
    A : (m, nf + nv)
        Rows: the dynamics row of dof ``v`` is ``dof_row[v]``; rows ``n_core`` on, where
        ``n_core = m_core - 8 * len(feet)`` (the floating base and the ankles), hold per
        foot in ``feet`` its contact (6) and then CoP (2) rows; the friction rows
        (constant) are left alone. Columns: the feet's corner forces (12 each), then the
        accelerations.
    bl, bu, sense : (nf + m,)
        Simple bounds of the forces first, then the rows' (DAQP's convention); ``sense``
        marks the equalities.
    nf : int
        Number of force variables (12 per foot in contact).
    dof_row : (nv,) int
        The dynamics row of each dof.
    m_core : int
        Rows of the core QP (``_ContactQP``).
    feet : (k,) int
        The sides in contact (0 left, 1 right), in column order.
    M : (nv, nv)
        Mass matrix (kg, kg m, kg m^2).
    h : (nv,)
        Bias minus passive generalized forces (N, N m).
    tau_max : (nv,)
        Torque limit per dof (0 on the floating base), N m.
    Jfoot : (2, 6, nv)
        Sole-centre site Jacobians (translation, rotation; world axes).
    Jdot : (2, 6, nv)
        Their time derivatives.
    qd : (nv,)
        Generalized velocities.
    Jdqd : (2, 6)
        Written: ``Jdot qd`` of each foot (m/s^2, rad/s^2).
    Rfoot : (2, 9)
        Sole-site rotations (body-to-world, row-major).
    corners : (4, 3)
        Sole-corner offsets in the sole frame, m.
    f_min, f_max : (2,)
        Bounds on each foot's total normal force, N (shared equally by its corners).
    cop_active : (2,) bool
        Feet whose CoP is constrained to ``cop`` (world x, y offset from the sole centre).
    cop : (2, 2)
        CoP offsets, m.
    zero_ankle : (2,) bool
        Feet whose ankle torques are zero (unless ``cop_active``).
    ankle_dofs : (2, 2) int
        The ankle pitch and roll dofs of each foot.
    """
    nv = M.shape[0]
    nfeet = feet.shape[0]
    n_corner = corners.shape[0]
    for s in range(2):
        for r in range(6):
            acc = 0.0
            for v in range(nv):
                acc += Jdot[s, r, v] * qd[v]
            Jdqd[s, r] = acc
    r_c0 = m_core - 8 * nfeet
    r_cop0 = r_c0 + 6 * nfeet
    for i in range(nv):
        ri = dof_row[i]
        for j in range(nv):
            A[ri, nf + j] = M[i, j]
        bl[nf + ri] = -tau_max[i] - h[i]
        bu[nf + ri] = tau_max[i] - h[i]
    for jf in range(nfeet):
        s = feet[jf]
        c0 = 12 * jf
        R = Rfoot[s]
        J = Jfoot[s]
        for k in range(n_corner):
            # r_k = R corner_k, world axes; J_ck' f = Jp' f + Jr' (r_k x f): the dynamics
            # rows hold -J_c'
            rx = R[0] * corners[k, 0] + R[1] * corners[k, 1] + R[2] * corners[k, 2]
            ry = R[3] * corners[k, 0] + R[4] * corners[k, 1] + R[5] * corners[k, 2]
            rz = R[6] * corners[k, 0] + R[7] * corners[k, 1] + R[8] * corners[k, 2]
            c = c0 + 3 * k
            for v in range(nv):
                # r x e_x = (0, rz, -ry), r x e_y = (-rz, 0, rx), r x e_z = (ry, -rx, 0)
                rv = dof_row[v]
                A[rv, c] = -(J[0, v] + rz * J[4, v] - ry * J[5, v])
                A[rv, c + 1] = -(J[1, v] - rz * J[3, v] + rx * J[5, v])
                A[rv, c + 2] = -(J[2, v] + ry * J[3, v] - rx * J[4, v])
            fz = c + 2
            bu[fz] = f_max[s] / n_corner
            bl[fz] = min(f_min[s], f_max[s]) / n_corner
            rc = r_cop0 + 2 * jf
            if cop_active[s]:
                A[rc, fz] = rx - cop[s, 0]
                A[rc + 1, fz] = ry - cop[s, 1]
        r0 = r_c0 + 6 * jf
        for r in range(6):
            for v in range(nv):
                A[r0 + r, nf + v] = J[r, v]
            bl[nf + r0 + r] = -Jdqd[s, r]
            bu[nf + r0 + r] = -Jdqd[s, r]
        rc = r_cop0 + 2 * jf
        if cop_active[s]:
            for r in range(2):
                bl[nf + rc + r] = 0.0
                bu[nf + rc + r] = 0.0
        else:
            for r in range(2):
                bl[nf + rc + r] = -FREE
                bu[nf + rc + r] = FREE
            if zero_ankle[s]:
                for a in range(2):
                    dof = ankle_dofs[s, a]
                    bl[nf + dof_row[dof]] = -h[dof]
                    bu[nf + dof_row[dof]] = -h[dof]
    mark_equalities(bl, bu, sense)


@njit(cache=True)
def mark_equalities(bl, bu, sense):  # pragma: no cover
    """``sense`` is :data:`EQUALITY` where the bounds meet, 0 elsewhere."""
    for i in range(bl.shape[0]):
        sense[i] = EQUALITY if bl[i] == bu[i] else 0


@njit(cache=True)
def fill_cost(H, f, nf, J, a, w2, diag2, post_dofs, post_w2, a_post):  # pragma: no cover
    """The tasks' acceleration block of the Hessian and of ``f``, in place.

    ``H[nf:, nf:] = J' diag(w2) J + diag(diag2)`` and
    ``f[nf:] = -J' diag(w2) a``, less ``post_w2 * a_post`` on the posture dofs
    ``post_dofs``. ``J`` (tasks x nv) stacks the task Jacobians, ``a`` their desired
    accelerations, ``w2`` twice their weights (0: the row is off; it is skipped).
    """
    nv = J.shape[1]
    K = J.shape[0]
    for i in range(nv):
        for j in range(i, nv):
            s = 0.0
            for r in range(K):
                if w2[r] != 0.0:
                    s += J[r, i] * w2[r] * J[r, j]
            H[nf + i, nf + j] = s
            H[nf + j, nf + i] = s
        H[nf + i, nf + i] += diag2[i]
        g = 0.0
        for r in range(K):
            if w2[r] != 0.0:
                g += J[r, i] * w2[r] * a[r]
        f[nf + i] = -g
    for p in range(post_dofs.shape[0]):
        f[nf + post_dofs[p]] -= post_w2[p] * a_post[p]


@njit(cache=True)
def joint_torques(A, dof_row, x, h, act_dof, torque_limit, zero_act, tau):  # pragma: no cover
    """Actuator torques of the QP solution ``x``, within the limits, in place (N m).

    The dynamics rows ``A[dof_row]`` hold ``[-J_c', M]``, so ``S' tau = A[dof_row] x + h``;
    ``zero_act`` marks actuators held at zero torque (a free stance ankle).
    """
    n = x.shape[0]
    for i in range(act_dof.shape[0]):
        v = act_dof[i]
        r = dof_row[v]
        t = h[v]
        for j in range(n):
            t += A[r, j] * x[j]
        lim = torque_limit[i]
        t = min(max(t, -lim), lim)
        tau[i] = 0.0 if zero_act[i] else t


# the gains array of :func:`task_accelerations` (``WholeBodyController._gains``), in order
GAIN_NAMES = (
    "torso_kp", "torso_kd", "height_kp", "height_kd", "com_kp", "com_kd", "swing_kp",
    "swing_kd", "swing_rot_kp", "swing_rot_kd", "angmom_kd",
)  # fmt: skip


@njit(cache=True)
def _swing_rows(
    J, a, w2, w2_on, g, flags, cv, qd, Jfoot, Jdqd, site_xpos, foot_sites, Rfoot, swing_R,
    x_prev,
):  # fmt: skip  # pragma: no cover
    """The swing-foot rows 6-11 of :func:`task_accelerations` (its arguments)."""
    nv = qd.shape[0]
    s = flags[1]
    if s >= 0:
        Rs = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                Rs[i, j] = Rfoot[s, 3 * i + j]
        er = orientation_error(Rs, swing_R)
        for r in range(6):
            vel = 0.0
            for v in range(nv):
                J[6 + r, v] = Jfoot[s, r, v]
                vel += Jfoot[s, r, v] * qd[v]
            if r < 3:
                p = site_xpos[foot_sites[s], r]
                acc = cv[13 + r] + g[6] * (cv[7 + r] - p) + g[7] * (cv[10 + r] - vel)
            else:
                acc = g[8] * er[r - 3] - g[9] * vel
            a[6 + r] = acc - Jdqd[s, r]
            w2[6 + r] = w2_on[6 + r]
        if flags[2]:
            # r = p_foot - p_pelvis: J_r = J_foot - [I 0] (the free joint's linear
            # velocity is the pelvis origin's, world axes; its Jdot qd is 0)
            for r in range(3):
                J[6 + r, r] -= 1.0
                a[6 + r] -= x_prev[r]
    else:
        for r in range(6):
            w2[6 + r] = 0.0


@njit(cache=True)
def task_accelerations(
    J, a, w2, w2_on, gains, flags, cv, qd, Rp, p_pelvis, jacp, jcom, com, Jfoot, Jdqd,
    site_xpos, foot_sites, Rfoot, torso_R, swing_R, x_prev, Hk, Hk_prev, dt,
):  # fmt: skip  # pragma: no cover
    """The stacked task rows of one tick: ``J`` (14 x nv), ``a`` and ``w2``, in place.

    Rows: torso orientation 0-2 (``J[0:3]`` already holds the pelvis's rotational
    Jacobian), pelvis height 3, CoM x, y 4-5, swing foot 6-11 (position, orientation),
    angular momentum x, y 12-13. ``w2_on``: twice each row's weight when its task is on;
    ``w2`` gets it, or 0 for a task that is off this tick.

    Parameters
    ----------
    gains : (11,)
        :data:`GAIN_NAMES` (1/s^2, 1/s).
    flags : (4,) int
        CoM task on (0/1); swing side (-1 none, 0 left, 1 right); swing task relative to
        the pelvis (0/1); angular-momentum task on, with ``Hk_prev`` valid (0 off, 1 on
        without a previous matrix, 2 on).
    cv : (16,)
        Pelvis height, its rate, its acceleration (m, m/s, m/s^2); CoM x, y and its
        velocity (m, m/s); swing-foot position, velocity, acceleration (m, m/s, m/s^2),
        world frame.
    qd : (nv,)
        Generalized velocities.
    Rp, Rfoot : (9,), (2, 9)
        Pelvis and sole-site rotations (body-to-world, row-major).
    p_pelvis : (3,)
        Pelvis body origin, world, m.
    jacp, jcom : (3, nv)
        Translational Jacobians of the pelvis origin and of the CoM.
    com : (3,)
        CoM position, m.
    Jfoot, Jdqd : (2, 6, nv), (2, 6)
        Sole-site Jacobians and their ``Jdot qd``.
    site_xpos, foot_sites : (nsite, 3), (2,) int
        Site positions (m, world) and the two sole sites.
    torso_R, swing_R : (3, 3)
        Desired pelvis and swing-sole orientations.
    x_prev : (3,)
        The previous tick's planned pelvis linear acceleration (m/s^2).
    Hk, Hk_prev : (3, nv)
        Centroidal angular-momentum matrices of this tick and the last (``Hk_prev`` is
        overwritten with ``Hk``).
    dt : float
        The tick, s.
    """
    nv = qd.shape[0]
    g = gains
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = Rp[3 * i + j]
    e = orientation_error(R, torso_R)
    for r in range(3):
        w = 0.0
        for v in range(nv):
            w += J[r, v] * qd[v]
        a[r] = g[0] * e[r] - g[1] * w
        w2[r] = w2_on[r]
    zd = 0.0
    for v in range(nv):
        J[3, v] = jacp[2, v]
        zd += jacp[2, v] * qd[v]
    a[3] = cv[2] + g[2] * (cv[0] - p_pelvis[2]) + g[3] * (cv[1] - zd)
    w2[3] = w2_on[3]
    for r in range(2):
        if flags[0]:
            cvel = 0.0
            for v in range(nv):
                J[4 + r, v] = jcom[r, v]
                cvel += jcom[r, v] * qd[v]
            a[4 + r] = g[4] * (cv[3 + r] - com[r]) + g[5] * (cv[5 + r] - cvel)
            w2[4 + r] = w2_on[4 + r]
        else:
            w2[4 + r] = 0.0
    _swing_rows(J, a, w2, w2_on, g, flags, cv, qd, Jfoot, Jdqd, site_xpos, foot_sites,
                Rfoot, swing_R, x_prev)  # fmt: skip
    if flags[3] > 0:
        # k_dot = H qdd + H_dot qd, H_dot by difference over the last tick
        for r in range(2):
            k = 0.0
            hdq = 0.0
            for v in range(nv):
                J[12 + r, v] = Hk[r, v]
                k += Hk[r, v] * qd[v]
                if flags[3] == 2:
                    hdq += (Hk[r, v] - Hk_prev[r, v]) * qd[v]
            a[12 + r] = -g[10] * k - hdq / dt
            w2[12 + r] = w2_on[12 + r]
        for r in range(3):
            for v in range(nv):
                Hk_prev[r, v] = Hk[r, v]
    else:
        for r in range(2):
            w2[12 + r] = 0.0


@njit(cache=True)
def posture_accelerations(a_post, kp, kd, q_nom, qpos, qidx, qd, dofs):  # pragma: no cover
    """Joint posture task accelerations ``kp (q_nom - q) - kd qd`` (rad/s^2), in place."""
    for i in range(a_post.shape[0]):
        a_post[i] = kp[i] * (q_nom[i] - qpos[qidx[i]]) - kd[i] * qd[dofs[i]]


@njit(cache=True)
def all_finite(a, b):  # pragma: no cover
    """True when every entry of ``a`` and of ``b`` is finite (1-D arrays)."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    for i in range(b.shape[0]):
        if not math.isfinite(b[i]):
            return False
    return True


@njit(cache=True)
def scatter_solution(x, nf, feet, nv, out):  # pragma: no cover
    """The QP solution ``x = [f (12 per foot in ``feet``), qdd]`` into the fixed layout
    ``out = [qdd (nv), f_L (12), f_R (12)]`` (zero forces for a foot out of contact)."""
    for v in range(nv):
        out[v] = x[nf + v]
    for i in range(24):
        out[nv + i] = 0.0
    for j in range(feet.shape[0]):
        for i in range(12):
            out[nv + 12 * feet[j] + i] = x[12 * j + i]


@njit(cache=True)
def rows_violated(A, x, bl, bu, nf, r0, r1, tol):  # pragma: no cover
    """True when ``x`` breaks a row ``r0 <= r < r1`` of ``A`` by more than ``tol``
    (``bl``/``bu``: DAQP's bounds, the ``nf`` simple bounds first)."""
    n = x.shape[0]
    for r in range(r0, r1):
        ax = 0.0
        for j in range(n):
            ax += A[r, j] * x[j]
        if ax > bu[nf + r] + tol or ax < bl[nf + r] - tol:
            return True
    return False


@njit(cache=True)
def tasks_and_cost(
    H, f, nf, J, a, w2, w2_on, gains, flags, cv, qd, qpos, Rp, p_pelvis, jacp, jcom, com,
    Jfoot, Jdqd, site_xpos, foot_sites, Rfoot, torso_R, swing_R, x_prev, Hk, Hk_prev, dt,
    diag2, post_dofs, post_w2, a_post, post_kp, post_kd, post_qnom, post_qidx,
):  # fmt: skip  # pragma: no cover
    """:func:`task_accelerations`, :func:`posture_accelerations` (none when
    ``post_dofs`` is empty) and :func:`fill_cost` in one call (the arguments are theirs)."""
    task_accelerations(
        J, a, w2, w2_on, gains, flags, cv, qd, Rp, p_pelvis, jacp, jcom, com, Jfoot, Jdqd,
        site_xpos, foot_sites, Rfoot, torso_R, swing_R, x_prev, Hk, Hk_prev, dt,
    )  # fmt: skip
    if post_dofs.shape[0] > 0:
        posture_accelerations(a_post, post_kp, post_kd, post_qnom, qpos, post_qidx, qd, post_dofs)
    fill_cost(H, f, nf, J, a, w2, diag2, post_dofs, post_w2, a_post)
