"""ALIP model, DCM and the step-to-step map against hand derivations."""

import numpy as np
import pytest

from footstep_opt import alip

P = alip.ALIPParams()


def test_lambda_and_sigma():
    assert P.lam == pytest.approx(np.sqrt(9.81 / 0.9))
    assert P.sigma_des == pytest.approx(np.exp(P.lam * 0.5))
    assert P.duration(P.sigma_des) == pytest.approx(0.5)


def test_dcm_grows_exponentially_under_the_flow():
    state = np.array([0.02, -0.03, 1.5, 2.0])
    xi0 = alip.dcm_from_state(P, state)
    for t in (0.1, 0.37, 0.6):
        xi_t = alip.dcm_from_state(P, alip.alip_flow(P, state, t))
        np.testing.assert_allclose(xi_t, xi0 * np.exp(P.lam * t), rtol=1e-12)
        np.testing.assert_allclose(alip.dcm_at(P, xi0, t), xi_t, rtol=1e-12)
        np.testing.assert_allclose(alip.initial_dcm_estimate(P, xi_t, t), xi0, rtol=1e-12)


def test_flow_matches_matrix_exponential():
    from scipy.linalg import expm

    state = np.array([0.05, 0.01, -0.7, 3.1])
    t = 0.43
    np.testing.assert_allclose(
        alip.alip_flow(P, state, t), expm(alip.alip_matrix(P) * t) @ state, rtol=1e-10
    )


@pytest.mark.parametrize("L", [0.0, 0.2, 0.55])
@pytest.mark.parametrize("W", [-0.15, 0.0, 0.15])
@pytest.mark.parametrize("T", [0.35, 0.5, 0.65])
def test_periodic_gait_is_a_fixed_point_of_the_step_map(L, W, T):
    """(6), (7) are the fixed point of two steps of (10) with alternating sides."""
    s = float(P.sigma(T))
    w = P.step_width
    z = np.array([alip.nominal_dcm_x(L, s), alip.nominal_dcm_y(1, W, s, w)])
    z1 = alip.step_map(z, s, np.array([L, w + W]))  # left swing lands at +w + W
    np.testing.assert_allclose(z1, [alip.nominal_dcm_x(L, s), alip.nominal_dcm_y(-1, W, s, w)])
    z2 = alip.step_map(z1, s, np.array([L, -w + W]))
    np.testing.assert_allclose(z2, z, atol=1e-14)


def test_x_bound_is_invariant_under_the_extreme_step():
    """(9): from z_max the step (L_max, T_min) returns exactly to z_max."""
    lo, hi = alip.z_bounds_x(P)
    assert lo == -hi
    assert hi * P.sigma_min - P.L_max == pytest.approx(hi)
    # Any smaller start stays below z_max with that step (the set is invariant).
    for z in np.linspace(lo, hi, 7):
        assert z * P.sigma_min - P.L_max <= hi + 1e-12


def test_lateral_bounds_are_invariant_under_two_extreme_steps():
    """(25), (26): the two-step cycle at T_min with extreme W maps each bound onto itself."""
    s, w = P.sigma_min, P.step_width
    lo_l, hi_l = alip.z_bounds_y(P, 1)
    lo_r, hi_r = alip.z_bounds_y(P, -1)
    assert (lo_r, hi_r) == pytest.approx((-hi_l, -lo_l))
    assert lo_l < alip.nominal_dcm_y(1, 0.0, P.sigma_des, w) < hi_l
    # Upper bound: the widest left step (W_l_max), then the right step W_r = -W_l_min.
    z = alip.step_map(hi_l, s, w + P.W_l_max)
    z = alip.step_map(z, s, -w - P.W_l_min)
    assert z == pytest.approx(hi_l)
    # Lower bound: the narrowest left step (W_l_min), then W_r = -W_l_max.
    z = alip.step_map(lo_l, s, w + P.W_l_min)
    z = alip.step_map(z, s, -w - P.W_l_max)
    assert z == pytest.approx(lo_l)


def test_rollout_equals_repeated_step_map():
    rng = np.random.default_rng(0)
    sigma = rng.uniform(3, 8, 5)
    u = rng.normal(size=(5, 2))
    z0 = np.array([0.1, -0.04])
    z = alip.rollout(z0, sigma, u)
    prev = z0
    for k in range(5):
        prev = alip.step_map(prev, sigma[k], u[k])
        np.testing.assert_allclose(z[k], prev)


def test_bad_parameters_raise():
    with pytest.raises(ValueError):
        alip.ALIPParams(T_min=0.6, T_des=0.5)
    with pytest.raises(ValueError):
        alip.z_bounds_y(P, 0)
    with pytest.raises(ValueError):
        alip.initial_dcm_estimate(P, np.zeros(2), -0.1)
