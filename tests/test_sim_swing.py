"""Swing trajectory: boundary conditions, apex, C2 re-targeting."""

import numpy as np
import pytest

from footstep_opt.sim.swing import SwingTrajectory


def test_endpoints_and_apex():
    p0 = np.array([0.0, 0.14, 0.0])
    tr = SwingTrajectory(p0, np.array([0.3, 0.16]), apex=0.1)
    pos, vel, acc = tr.evaluate(0.0, 2.0)
    np.testing.assert_allclose(pos, p0, atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)
    pos, vel, acc = tr.evaluate(1.0, 2.0)
    np.testing.assert_allclose(pos, [0.3, 0.16, 0.0], atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)
    pos, _, _ = tr.evaluate(0.5, 2.0)
    assert pos[2] == pytest.approx(0.1)  # flat ground: apex h at tau = 0.5
    np.testing.assert_allclose(pos[:2], [0.15, 0.15], atol=1e-12)  # quintic midpoint


def test_velocity_is_derivative_times_tau_dot():
    tr = SwingTrajectory(np.zeros(3), np.array([0.2, -0.1]), apex=0.1)
    rate, tau, h = 1.7, 0.3, 1e-6
    p1, v, a = tr.evaluate(tau, rate)
    p2, v2, _ = tr.evaluate(tau + h, rate)
    np.testing.assert_allclose((p2 - p1) / h * rate, v, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose((v2 - v) / h * rate, a, rtol=1e-3, atol=1e-4)


def test_retarget_is_continuous_and_reaches_new_target():
    tr = SwingTrajectory(np.zeros(3), np.array([0.2, 0.3]), apex=0.1)
    tau = 0.4
    before = tr.evaluate(tau, 2.0)
    tr.retarget(tau, np.array([0.25, 0.25]))
    after = tr.evaluate(tau, 2.0)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    end, vend, _ = tr.evaluate(1.0, 2.0)
    np.testing.assert_allclose(end[:2], [0.25, 0.25], atol=1e-12)
    np.testing.assert_allclose(vend, 0.0, atol=1e-12)
    # the new target really changed the path after the re-target
    assert not np.allclose(
        tr.evaluate(0.7, 2.0)[0],
        SwingTrajectory(np.zeros(3), np.array([0.2, 0.3])).evaluate(0.7, 2.0)[0],
    )


def test_late_retarget_is_continuous():
    """A re-target late in the phase must not make the desired position jump."""
    tr = SwingTrajectory(np.zeros(3), np.array([0.2, 0.3]), min_retarget_margin=0.05)
    before = tr.evaluate(0.98, 2.0)[0]
    tr.retarget(0.98, np.array([0.21, 0.3]))
    after = tr.evaluate(0.98, 2.0)[0]
    np.testing.assert_allclose(after, before, atol=1e-12)
    end, _, _ = tr.evaluate(1.0, 2.0)
    np.testing.assert_allclose(end[:2], [0.21, 0.3], atol=1e-12)


def test_liftoff_velocity_v0_tau():
    """``v0_tau`` sets d/dtau at lift-off; the touchdown end is unchanged."""
    traj = SwingTrajectory(
        np.array([0.0, 0.0, 0.0]), np.array([0.5, 0.1]), apex=0.1, v0_tau=np.array([0.4, 0.0])
    )
    _, vel, _ = traj.evaluate(1e-6, 2.0)
    assert np.allclose(vel[:2], [0.8, 0.0], atol=1e-4)  # 0.4 m per unit phase * 2 1/s
    pos, vel, _ = traj.evaluate(1.0 - 1e-9, 2.0)
    assert np.allclose(pos[:2], [0.5, 0.1], atol=1e-6)
    assert np.allclose(vel[:2], 0.0, atol=1e-5)
