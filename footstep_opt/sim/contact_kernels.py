"""Compiled (numba) kernels of the MuJoCo loop's per-tick contact checks.

Each reads MuJoCo's contact and constraint arrays once per tick, in place of a Python
loop over the contacts (:meth:`footstep_opt.sim.estimation.StateEstimator.read_contacts`,
:meth:`footstep_opt.sim.model.DigitModel.ankle_limit_active`).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def classify_contacts(
    geom, efc_address, dim, efc_force, pyramidal, env, arm, foot_l, foot_r, out
):  # fmt: skip  # pragma: no cover
    """Normal forces on the two feet and the contacts that are falls, in place.

    Parameters
    ----------
    geom : (ncon, 2) int
        The contacts' geom pairs (``data.contact.geom[:ncon]``).
    efc_address, dim : (ncon,) int
        Each contact's first constraint row and its dimension.
    efc_force : (nefc,)
        Constraint forces of the last solve (N).
    pyramidal : bool
        The model's friction cone: pyramidal (the normal force is the sum of the
        pyramid's edge forces) or elliptic (the first row).
    env, arm : (ngeom,) bool
        Geoms of the environment (the world body) and of the arms.
    foot_l, foot_r : int
        The sole geoms.
    out : (4,)
        Left and right normal force (N); 1.0 if a non-foot robot geom touches the
        environment, else 0.0; 1.0 if two robot geoms touch that are not an arm's, else 0.0.
        The same as ``mujoco.mj_contactForce``'s normal component, summed per foot.
    """
    out[:] = 0.0
    for i in range(geom.shape[0]):
        g1, g2 = geom[i, 0], geom[i, 1]
        if not (env[g1] or env[g2]):
            # an arm on the torso or a thigh is contact, not a fall
            if not (arm[g1] or arm[g2]):
                out[3] = 1.0
            continue
        other = g2 if env[g1] else g1
        if other == foot_l:
            k = 0
        elif other == foot_r:
            k = 1
        else:
            out[2] = 1.0
            continue
        a = efc_address[i]
        if pyramidal and dim[i] > 1:
            f = 0.0
            for r in range(2 * (dim[i] - 1)):
                f += efc_force[a + r]
        else:
            f = efc_force[a]
        out[k] += f


@njit(cache=True)
def limit_force_on(efc_type, efc_id, efc_force, limit_type, joint_a, joint_b):  # pragma: no cover
    """True when a joint-limit row of ``joint_a`` or ``joint_b`` carries a force above
    1e-9 (N m) in the last constraint solve."""
    for r in range(efc_type.shape[0]):
        if efc_type[r] == limit_type and (efc_id[r] == joint_a or efc_id[r] == joint_b):
            if abs(efc_force[r]) > 1e-9:
                return True
    return False


@njit(cache=True)
def contact_dcm(c, cd, L, p, mass, k, Lp, xi):  # pragma: no cover
    """Angular momentum about the contact point and the DCM, in place.

    ``Lp = L + m (c - p) x cd`` (kg m^2/s) and ``xi = (c_x - p_x + k_x Lp_y,
    c_y - p_y - k_y Lp_x)`` (m) from the CoM ``c`` (m), its velocity ``cd`` (m/s), the
    angular momentum about the CoM ``L``, the contact point ``p`` (world), the mass (kg)
    and the per-axis factors ``k`` (:class:`~footstep_opt.sim.estimation.StateEstimator`).
    """
    rx, ry, rz = c[0] - p[0], c[1] - p[1], c[2] - p[2]
    Lp[0] = L[0] + mass * (ry * cd[2] - rz * cd[1])
    Lp[1] = L[1] + mass * (rz * cd[0] - rx * cd[2])
    Lp[2] = L[2] + mass * (rx * cd[1] - ry * cd[0])
    xi[0] = rx + k[0] * Lp[1]
    xi[1] = ry - k[1] * Lp[0]
