"""The whole-body QP solved on a guessed active set: accepted only at the optimum, and then
the optimum DAQP finds; rejected for a wrong or degenerate guess."""

import daqp
import numpy as np
import pytest

from footstep_opt.sim.active_set import (
    ActiveSetWork,
    equalities_only,
    solve_on_active_set,
    state_from_multipliers,
)
from footstep_opt.sim.wbc import DUAL_TOL, FREE, WholeBodyController
from tests.test_wbc_qp import _single_support, _state

NF, NQ, M, N_EQ = 12, 26, 30, 6


def _random_qp(seed: int):
    """A QP of the controller's shape: diagonal force block, dense acceleration block,
    bounded normal forces, equality rows, then two-sided inequality rows."""
    rng = np.random.default_rng(seed)
    n = NF + NQ
    H = np.zeros((n, n))
    H[:NF, :NF] = 2e-3 * np.eye(NF)
    B = rng.standard_normal((NQ, NQ))
    H[NF:, NF:] = B @ B.T + 0.1 * np.eye(NQ)
    f = rng.standard_normal(n)
    A = rng.standard_normal((M, n))
    bl, bu = np.full(NF + M, -FREE), np.full(NF + M, FREE)
    bl[2:NF:3], bu[2:NF:3] = 0.0, 5.0
    eq = rng.standard_normal(N_EQ)
    bl[NF : NF + N_EQ] = bu[NF : NF + N_EQ] = eq
    bl[NF + N_EQ :] = -rng.uniform(0.5, 2.0, M - N_EQ)
    bu[NF + N_EQ :] = rng.uniform(0.5, 2.0, M - N_EQ)
    sense = np.zeros(NF + M, dtype=np.intc)
    sense[NF : NF + N_EQ] = 5
    return H, f, A, bl, bu, sense


def _solve(H, f, A, bl, bu, sense, work: ActiveSetWork) -> bool:
    w = work
    return bool(
        solve_on_active_set(
            H, f, A, bl, bu, sense, NF, M, w.state, 1e-6, DUAL_TOL, w.x, w.lam, w.Lq, w.Y,
            w.S, w.rhs, w.w, w.v, w.idx,
        )  # fmt: skip
    )


@pytest.mark.parametrize("seed", range(20))
def test_the_optimal_active_set_gives_daqps_solution_and_multipliers(seed: int) -> None:
    H, f, A, bl, bu, sense = _random_qp(seed)
    x, _, flag, info = daqp.solve(H, f, A, bu, bl, sense, primal_tol=1e-10)
    assert flag == 1
    work = ActiveSetWork(NF + NQ, NF, M)
    state_from_multipliers(info["lam"], sense, NF + M, work.state)
    assert (work.state != 0).sum() > N_EQ  # some inequalities are active
    assert _solve(H, f, A, bl, bu, sense, work)
    np.testing.assert_allclose(work.x, x, atol=1e-9)
    np.testing.assert_allclose(work.lam, info["lam"], atol=1e-7)


@pytest.mark.parametrize("seed", range(20))
def test_a_guess_without_the_active_inequalities_is_rejected(seed: int) -> None:
    H, f, A, bl, bu, sense = _random_qp(seed)
    work = ActiveSetWork(NF + NQ, NF, M)
    equalities_only(sense, work.state)
    # the equality-constrained minimizer breaks an inequality in these QPs (checked
    # through DAQP: its optimum has active inequalities), so the guess must fail
    _, _, _, info = daqp.solve(H, f, A, bu, bl, sense)
    assert np.count_nonzero(info["lam"][sense == 0]) > 0
    assert not _solve(H, f, A, bl, bu, sense, work)


def test_an_active_bound_with_a_multiplier_of_the_wrong_sign_is_rejected() -> None:
    H, f, A, bl, bu, sense = _random_qp(3)
    _, _, _, info = daqp.solve(H, f, A, bu, bl, sense, primal_tol=1e-10)
    work = ActiveSetWork(NF + NQ, NF, M)
    state_from_multipliers(info["lam"], sense, NF + M, work.state)
    c = int(np.flatnonzero((work.state == 1) | (work.state == -1))[0])
    work.state[c] = -work.state[c]  # the other side of the same constraint
    assert not _solve(H, f, A, bl, bu, sense, work)


def test_dependent_active_rows_are_rejected_not_divided_by_zero() -> None:
    H, f, A, bl, bu, sense = _random_qp(5)
    A[N_EQ] = A[0]  # an inequality row equal to an equality row
    bl[NF + N_EQ], bu[NF + N_EQ] = bl[NF], bu[NF] + 1.0
    work = ActiveSetWork(NF + NQ, NF, M)
    equalities_only(sense, work.state)
    work.state[NF + N_EQ] = -1  # active at its lower bound: the same plane as row 0
    assert not _solve(H, f, A, bl, bu, sense, work)


def test_the_equalities_of_this_tick_replace_an_earlier_ticks() -> None:
    H, f, A, bl, bu, sense = _random_qp(7)
    work = ActiveSetWork(NF + NQ, NF, M)
    work.state[NF + N_EQ + 3] = 2  # an equality of an earlier QP, an inequality now
    _solve(H, f, A, bl, bu, sense, work)
    assert work.state[NF + N_EQ + 3] == 0
    assert (work.state[NF : NF + N_EQ] == 2).all()


@pytest.mark.parametrize("cop", [False, True])
def test_the_controllers_warm_solve_is_the_daqp_optimum_tick_after_tick(cop: bool) -> None:
    """The controller on a moving robot state: every tick solved on the last tick's active
    set gives the torques of a controller that solves every tick with DAQP."""
    import mujoco

    dm = _state(seed=4)
    warm = WholeBodyController(dm, q_nominal=dm.data.qpos.copy())
    cold = WholeBodyController(dm, q_nominal=dm.data.qpos.copy(), warm_active_set=False)
    cmd = _single_support(dm, cop)
    for _ in range(30):
        tau_w = warm.compute(cmd).copy()
        tau_c = cold.compute(cmd).copy()
        np.testing.assert_allclose(tau_w, tau_c, atol=1e-6, rtol=1e-9)
        dm.data.ctrl[:] = tau_c
        mujoco.mj_step(dm.model, dm.data)
    assert warm.guess_solves >= 15 and cold.guess_solves == 0  # both paths exercised
    assert warm.fail_count == cold.fail_count == 0
