"""Phase variable (19), (20) against hand-computed values."""

import pytest

from footstep_opt.sim.phase import PhaseVariable


def test_fixed_duration_is_linear():
    ph = PhaseVariable(0.5)
    assert ph.tau(0.0) == pytest.approx(0.0)
    assert ph.tau(0.25) == pytest.approx(0.5)
    assert ph.tau(0.5) == pytest.approx(1.0)
    assert ph.rate() == pytest.approx(2.0)


def test_updates_follow_19_and_20():
    ph = PhaseVariable(0.5)
    # update at t1 = 0.2 with T1 = 0.6: tau1 = 0.4, slope (1 - 0.4) / (0.6 - 0.2) = 1.5
    ph.update(0.2, 0.6)
    assert ph.tau_i == pytest.approx(0.4)
    assert ph.rate() == pytest.approx(1.5)
    assert ph.tau(0.4) == pytest.approx(0.7)
    assert ph.tau(0.6) == pytest.approx(1.0)
    # update at t2 = 0.4 with T2 = 0.5: tau2 = 0.7, slope 0.3 / 0.1 = 3
    ph.update(0.4, 0.5)
    assert ph.tau_i == pytest.approx(0.7)
    assert ph.rate() == pytest.approx(3.0)
    assert ph.tau(0.45) == pytest.approx(0.85)
    assert ph.tau(0.5) == pytest.approx(1.0)
    assert ph.T_des == pytest.approx(0.5)
    assert ph.n_updates == 2


def test_continuity_at_updates():
    ph = PhaseVariable(0.5)
    for t, T in [(0.04, 0.45), (0.08, 0.62), (0.12, 0.38), (0.16, 0.55)]:
        before = ph.tau(t)
        ph.update(t, T)
        assert ph.tau(t) == pytest.approx(before, abs=1e-12)
        assert ph.tau(T) == pytest.approx(1.0)


def test_duration_in_the_past_is_clamped():
    ph = PhaseVariable(0.5, min_remaining=0.01)
    ph.update(0.45, 0.3)  # asks for a touchdown before now
    assert ph.T_des == pytest.approx(0.46)
    assert ph.tau(0.46) == pytest.approx(1.0)
    assert ph.tau(0.45) == pytest.approx(0.9)
    assert ph.clamped(1.0) == 1.0


def test_update_before_last_raises():
    ph = PhaseVariable(0.5)
    ph.update(0.2, 0.5)
    with pytest.raises(ValueError):
        ph.update(0.1, 0.5)
    with pytest.raises(ValueError):
        PhaseVariable(0.0)


def test_reset_restarts_the_step():
    ph = PhaseVariable(0.5)
    ph.update(0.3, 0.4)
    ph.reset(0.6)
    assert ph.tau(0.3) == pytest.approx(0.5)
    assert ph.rate() == pytest.approx(1.0 / 0.6)
