"""The whole-body controller's dense QP: its rows against MuJoCo's own Jacobians, its
solution against the constraints and against an independent solver."""

import mujoco
import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from footstep_opt.sim.model import SCENE_XML, SIDES, DigitModel, actuate_arms
from footstep_opt.sim.settings import WBCGains
from footstep_opt.sim.wbc import FREE, WBCCommand, WholeBodyController
from footstep_opt.sim.wbc_kernels import fill_cost, orientation_error


def _state(arms: str = "actuated", seed: int = 0):
    """Digit standing, with a seeded random velocity (so that every ``Jdot qd`` term and
    the damping terms are nonzero)."""
    if arms == "actuated":
        spec = mujoco.MjSpec.from_file(str(SCENE_XML))
        actuate_arms(spec)
        dm = DigitModel(model=spec.compile())
    else:
        dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    rng = np.random.default_rng(seed)
    dm.data.qvel[:] = 0.2 * rng.standard_normal(dm.model.nv)
    mujoco.mj_forward(dm.model, dm.data)
    return dm


def _single_support(dm: DigitModel, cop: bool = False) -> WBCCommand:
    p = dm.foot_pos("right").copy()
    return WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.qpos[2]) - 0.01,
        torso_R=np.eye(3),
        swing_side="right",
        swing_pos=p + np.array([0.02, 0.0, 0.03]),
        swing_vel=np.array([0.1, 0.0, 0.2]),
        swing_acc=np.zeros(3),
        swing_R=np.eye(3),
        cop_active=np.array([cop, False]),
        cop=np.array([[0.02, -0.01], [0.0, 0.0]]),
    )


@pytest.mark.parametrize("arms", ["actuated", "fixed"])
def test_contact_columns_are_minus_mujoco_corner_jacobians(arms: str) -> None:
    dm = _state(arms)
    wbc = WholeBodyController(dm, q_nominal=dm.data.qpos.copy())
    wbc.compute(WBCCommand(contact=np.array([True, True]), zero_ankle=np.array([False, False]),
                           pelvis_height=0.9, torso_R=np.eye(3)))  # fmt: skip
    qp = wbc.qps[(True, True)]
    m, d = dm.model, dm.data
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for s in SIDES:
        leg = dm.legs[s]
        R = d.site_xmat[leg.foot_site].reshape(3, 3)
        for k, corner in enumerate(wbc.corners):
            point = d.site_xpos[leg.foot_site] + R @ corner
            mujoco.mj_jac(m, d, jacp, jacr, point, leg.foot_body)
            cols = qp.fcol[s].start + 3 * k + np.arange(3)
            np.testing.assert_allclose(qp.A[qp.dof_row][:, cols], -jacp.T, atol=1e-12)
        np.testing.assert_allclose(qp.A[qp.crow[s], qp.nf :], wbc.Jfoot[s], atol=0)


def test_the_hessian_block_is_the_stacked_tasks() -> None:
    rng = np.random.default_rng(3)
    nv, nf = 7, 4
    J = rng.standard_normal((14, nv))
    a = rng.standard_normal(14)
    w2 = rng.uniform(0.5, 2.0, 14)
    w2[[4, 5, 12]] = 0.0  # tasks off this tick
    diag2 = rng.uniform(0.1, 1.0, nv)
    dofs = np.array([1, 5])
    pw2, ap = np.array([0.3, 0.7]), np.array([2.0, -1.0])
    H, f = np.zeros((nf + nv, nf + nv)), np.zeros(nf + nv)
    fill_cost(H, f, nf, J, a, w2, diag2, dofs, pw2, ap)
    W = np.diag(w2)
    np.testing.assert_allclose(H[nf:, nf:], J.T @ W @ J + np.diag(diag2), rtol=1e-13)
    expect = -J.T @ W @ a
    expect[dofs] -= pw2 * ap
    np.testing.assert_allclose(f[nf:], expect, rtol=1e-13, atol=1e-13)
    assert not H[:nf].any() and not f[:nf].any()


def test_orientation_error_is_the_rotation_vector() -> None:
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    ang = 0.7
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R_des = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
    np.testing.assert_allclose(orientation_error(np.eye(3), R_des), ang * axis, atol=1e-12)
    np.testing.assert_allclose(orientation_error(R_des, R_des), 0.0, atol=1e-12)


@pytest.mark.parametrize(("cop", "mu"), [(False, 0.6), (True, 0.6), (False, 0.02)])
def test_the_solution_meets_the_dynamics_and_contact_rows(cop: bool, mu: float) -> None:
    """Also with a friction coefficient so low that the core QP's forces break the
    pyramid: then the whole QP is solved, and its forces meet it."""
    dm = _state(seed=1)
    gains = WBCGains(angmom_w=0.3)
    wbc = WholeBodyController(dm, mu=mu, q_nominal=dm.data.qpos.copy(), gains=gains)
    cmd = _single_support(dm, cop)
    tau = wbc.compute(cmd)
    assert wbc.status == "optimal" and wbc.fail_count == 0
    if mu < 0.1:
        assert wbc.full_solves == 1
    m, d = dm.model, dm.data
    qdd, f = wbc.x[: m.nv], wbc.x[m.nv :].reshape(2, 4, 3)
    # the rigid-body equation with the contact forces: M qdd + h = S' tau + J_c' f
    h = d.qfrc_bias - d.qfrc_passive
    gen = np.zeros(m.nv)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    leg = dm.legs["left"]
    R = d.site_xmat[leg.foot_site].reshape(3, 3)
    for k, corner in enumerate(wbc.corners):
        mujoco.mj_jac(m, d, jacp, jacr, d.site_xpos[leg.foot_site] + R @ corner, leg.foot_body)
        gen += jacp.T @ f[0, k]
    tau_dof = np.zeros(m.nv)
    tau_dof[dm.act_dof] = tau
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    resid = M @ qdd + h - gen - tau_dof
    assert np.abs(resid[:6]).max() < 1e-5  # floating base: no actuator
    # the stance foot does not accelerate; the swing foot carries nothing
    acc = wbc.Jfoot["left"] @ qdd + wbc.Jdqd["left"]
    assert np.abs(acc).max() < 1e-6
    assert not f[1].any()
    fz = f[0, :, 2]
    assert np.all(fz >= -1e-6)
    assert np.all(np.abs(f[0, :, :2]) <= wbc.mu * fz[:, None] + 1e-6)
    ankle = tau[dm.legs["left"].act[4:6]]
    if cop:
        r = (R @ wbc.corners.T).T
        centre = (fz @ r[:, :2]) / fz.sum()
        np.testing.assert_allclose(centre, cmd.cop[0], atol=1e-6)
    else:
        assert not ankle.any()  # the ALIP stance ankle: zero torque


def test_daqp_agrees_with_osqp_at_tight_tolerances() -> None:
    dm = _state(seed=2)
    wbc = WholeBodyController(dm, q_nominal=dm.data.qpos.copy())
    wbc.qp_log = []
    wbc.compute(_single_support(dm))
    rec = wbc.qp_log[-1]
    nf, H, A = rec["nf"], rec["H"], rec["A"]
    n = H.shape[0]
    # DAQP's simple bounds on the first nf variables as rows of an identity block
    Aall = np.vstack([np.eye(n)[:nf], A])
    lo = np.where(rec["bl"] <= -FREE, -np.inf, rec["bl"])
    up = np.where(rec["bu"] >= FREE, np.inf, rec["bu"])
    solver = osqp.OSQP()
    P = sp.csc_matrix(np.triu(H))
    solver.setup(P, rec["f"], sp.csc_matrix(Aall), lo, up, eps_abs=1e-10, eps_rel=1e-10,
                 max_iter=200000, polishing=True, verbose=False)  # fmt: skip
    res = solver.solve()
    assert res.info.status == "solved"
    cost = lambda x: 0.5 * x @ H @ x + rec["f"] @ x  # noqa: E731
    assert abs(cost(rec["x"]) - cost(res.x)) <= 1e-6 * abs(cost(res.x))
    np.testing.assert_allclose(rec["x"][nf:], res.x[nf:], atol=1e-4)  # accelerations
