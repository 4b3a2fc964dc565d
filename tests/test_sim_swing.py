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


@pytest.mark.parametrize("xy_end", [0.8, 0.9])
def test_early_arrival_holds_the_target_until_touchdown(xy_end: float) -> None:
    """``xy_end < 1``: the horizontal reference is at the target, at rest, from
    ``xy_end`` on; the lift-off velocity ``v0_tau`` is still d/dtau at tau = 0."""
    v0 = np.array([0.4, 0.0])
    tr = SwingTrajectory(np.zeros(3), np.array([0.3, 0.1]), apex=0.1, v0_tau=v0, xy_end=xy_end)
    _, vel, _ = tr.evaluate(1e-7, 2.0)
    np.testing.assert_allclose(vel[:2], 2.0 * v0, atol=1e-4)
    for tau in (xy_end, 0.5 * (xy_end + 1.0), 1.0):
        pos, vel, acc = tr.evaluate(tau, 2.0)
        np.testing.assert_allclose(pos[:2], [0.3, 0.1], atol=1e-12)
        np.testing.assert_allclose(vel[:2], 0.0, atol=1e-12)
        np.testing.assert_allclose(acc[:2], 0.0, atol=1e-12)
    # before xy_end the foot is still on its way
    assert tr.evaluate(0.6 * xy_end, 2.0)[0][0] < 0.3 - 1e-3
    # the vertical motion is the paper's (apex at tau = 0.5, ground at tau = 1)
    assert tr.evaluate(0.5, 2.0)[0][2] == pytest.approx(0.1)
    assert tr.evaluate(1.0, 2.0)[0][2] == pytest.approx(0.0)


@pytest.mark.parametrize(("tau", "stop"), [(0.5, 0.8), (0.78, 1.0), (0.85, 1.0)])
def test_early_arrival_retarget_is_c2_and_ends_at_its_stop(tau: float, stop: float) -> None:
    """A re-target before ``xy_end - MIN_XY_SPAN`` still arrives at ``xy_end``; a later
    one (the foot already at or near its old target) arrives at the touchdown."""
    tr = SwingTrajectory(np.zeros(3), np.array([0.2, 0.3]), apex=0.1, xy_end=0.8)
    before = tr.evaluate(tau, 2.0)
    tr.retarget(tau, np.array([0.25, 0.27]))
    after = tr.evaluate(tau, 2.0)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    pos, vel, _ = tr.evaluate(stop, 2.0)
    np.testing.assert_allclose(pos[:2], [0.25, 0.27], atol=1e-12)
    np.testing.assert_allclose(vel[:2], 0.0, atol=1e-12)
    if stop < 1.0:
        assert not np.allclose(tr.evaluate(0.5 * (tau + stop), 2.0)[0][:2], [0.25, 0.27])
    else:
        mid = tr.evaluate(0.5 * (tau + 1.0), 2.0)[0][:2]
        assert not np.allclose(mid, [0.25, 0.27], atol=1e-4)


@pytest.mark.parametrize("bad", [0.0, -0.2, 1.5])
def test_xy_end_outside_unit_interval_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=r"xy_end must be in \(0, 1\]"):
        SwingTrajectory(np.zeros(3), np.array([0.2, 0.3]), xy_end=bad)


def test_compiled_evaluation_matches_the_reference_formulas() -> None:
    """``evaluate`` (compiled) against the trajectory's own float formulas (``_xy_f``,
    ``_z``), before and after a late re-target that re-plans the vertical motion."""
    traj = SwingTrajectory(
        np.array([0.0, 0.1, 0.0]), np.array([0.3, 0.12, 0.0]), apex=0.08,
        z_td_offset=-0.01, td_slope=-0.05, v0_tau=np.array([0.2, 0.0]), xy_end=0.9,
    )  # fmt: skip

    def check() -> None:
        for tau in np.linspace(-0.2, 1.2, 57):
            pos, vel, acc = traj.evaluate(float(tau), 2.5)
            px, py, dpx, dpy, ddpx, ddpy = traj._xy_f(float(tau))
            z, dz, ddz = traj._z(float(tau))
            d1 = np.array([dpx, dpy, dz]) * 2.5
            d2 = np.array([ddpx, ddpy, ddz]) * 6.25
            if tau <= 0.0:
                d1[:], d2[:] = 0.0, 0.0
            elif tau >= 1.0:
                d1[:2], d2[:] = 0.0, 0.0
            np.testing.assert_allclose(pos, [px, py, z], rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(vel, d1, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(acc, d2, rtol=1e-12, atol=1e-11)

    check()
    traj.retarget(0.8, np.array([0.45, 0.2, 0.0]))
    assert traj.tau_z is not None  # the late re-target re-planned the vertical motion
    check()
