"""The QP engines on the project's own templates: same primal and dual solutions, and the
structure (variable-bound rows, dense scatter maps) that the dense engine relies on."""

import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.formulations.mpc import build_formulation
from footstep_opt.solvers.engines import make_engine
from footstep_opt.solvers.engines.base import DenseMaps
from footstep_opt.solvers.engines.daqp import DAQPEngine
from footstep_opt.solvers.qp_templates import lagrangian_qp, linearized_qp, mccormick_qp

MODES = [("hard", "paper"), ("soft", "exact")]


def _inputs(kind, F, inst):
    """Template inputs at the instance's initial guess (feasible QPs by construction)."""
    p = F.params.pack(inst)
    x = F.initial_guess(inst, p)
    n_bil = F.g_bil.shape[0]
    if kind == "linearized":
        return linearized_qp(F), (x, p)
    if kind == "sqp":
        return linearized_qp(F, lagrangian_hessian=True), (x, np.zeros(n_bil), p)
    if kind == "mccormick":
        tpl = mccormick_qp(F)
        pairs = np.array(F.bilinear_pairs).reshape(-1, 2)
        lo = np.concatenate([inst.sigma_min_k, np.full(F.n_x, -3.0)])
        hi = np.concatenate([inst.sigma_max_k, np.full(F.n_x, 3.0)])
        # factor i is sigma (its own bounds), factor j a z (a wide box around the guess)
        si = np.searchsorted(F.vars.sigma, pairs[:, 0])
        return tpl, (p, lo[si], hi[si], x[pairs[:, 1]] - 3.0, x[pairs[:, 1]] + 3.0)
    tpl = lagrangian_qp(F)
    lo = np.full(F.n_x, -5.0)
    hi = np.full(F.n_x, 5.0)
    lo[F.vars.sigma], hi[F.vars.sigma] = inst.sigma_min_k, inst.sigma_max_k
    return tpl, (np.zeros(n_bil), np.ones(F.N), lo, hi, p)


@pytest.mark.parametrize("modes", MODES)
@pytest.mark.parametrize("kind", ["linearized", "sqp", "mccormick", "lagrangian"])
def test_daqp_with_simple_bounds_solves_the_template_qp(kind, modes):
    """DAQP gets the variable-bound rows as simple bounds and maps its multipliers back to
    the template's rows. Its (x, y) is a KKT point of the template's QP, row by row
    (stationarity, feasibility, complementarity with OSQP's sign convention: y > 0 only
    on active upper sides, y < 0 only on active lower sides), and its objective is
    Clarabel's (which keeps every row). Several of these QPs have non-unique minimisers
    (McCormick products without cost, soft slacks), so x itself is not compared."""
    F = build_formulation(4, *modes)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(6):
        inst = random_instance(rng, 4)
        tpl, args = _inputs(kind, F, inst)
        P_nz, q, A_nz, lo, hi = tpl.evaluate(*args)
        da = DAQPEngine(tpl).solve(P_nz, q, A_nz, lo, hi)
        cl = make_engine("clarabel", tpl).solve(P_nz, q, A_nz, lo, hi)
        assert da.status == cl.status
        if da.status != "optimal":
            continue
        checked += 1
        # McCormick QPs are singular (no cost on the products): DAQP's proximal iterations
        # stop within ~1e-4 of the optimum there (as before simple bounds; the relaxation's
        # certified bound comes from its dual, not from this objective).
        rel = 1e-4 if kind == "mccormick" else 1e-6
        assert da.obj == pytest.approx(cl.obj, rel=rel, abs=1e-8)
        P, A = tpl.P_matrix(P_nz).toarray(), tpl.A_matrix(A_nz).toarray()
        H = np.triu(P) + np.triu(P, 1).T
        x, y = da.x, da.y
        scale = 1.0 + np.abs(q).max() + np.abs(y).max()
        assert np.abs(H @ x + q + A.T @ y).max() <= 1e-6 * scale
        r = A @ x
        assert np.all(r >= lo - 1e-6) and np.all(r <= hi + 1e-6)
        tol = 1e-7 * scale
        assert np.all((y <= tol) | (r >= hi - 1e-6)), "positive multiplier off the upper side"
        assert np.all((y >= -tol) | (r <= lo + 1e-6)), "negative multiplier off the lower side"
    assert checked >= 3


@pytest.mark.parametrize("modes", MODES)
def test_bound_rows_are_exactly_the_variable_bounds(modes):
    """``bound_var`` marks the rows ``1 * x_j`` (the last n rows of the linearised QP) and
    no dynamics or soft-bound row."""
    F = build_formulation(3, *modes)
    tpl = linearized_qp(F)
    assert np.array_equal(tpl.bound_var[tpl.m - F.n_x :], np.arange(F.n_x))
    assert np.all(tpl.bound_var[tpl.meta["bil_rows"]] == -1)
    # Any other marked row is a unit row too (with exact stones: the first step's box on
    # u^1 itself), and every unmarked row is not.
    A = tpl.A_matrix(np.ones(tpl.A_pattern.nnz)).toarray()
    unit = (np.count_nonzero(A, axis=1) == 1) & (A.sum(axis=1) == 1)
    lin = np.arange(tpl.meta["n_lin"])
    marked = tpl.bound_var[lin] >= 0
    assert marked.sum() == (2 if modes[1] == "exact" else 0)
    assert np.all(unit[lin[marked]])
    # McCormick: the x rows and the w rows are bounds; the envelopes are not.
    mc = mccormick_qp(F)
    n_w = len(F.bilinear_pairs)
    assert np.array_equal(mc.bound_var[mc.m - F.n_x - n_w :], np.arange(F.n_x + n_w))
    n_lin = F.g_lin.shape[0]
    assert np.all(mc.bound_var[n_lin : mc.m - F.n_x - n_w] == -1)  # dynamics, envelopes


def test_dense_maps_reproduce_the_sparse_matrices():
    """The flat scatter maps give the symmetric P and the selected rows of A."""
    F = build_formulation(4, "soft", "exact")
    tpl = linearized_qp(F, lagrangian_hessian=True)
    rng = np.random.default_rng(0)
    P_nz = rng.normal(size=tpl.P_pattern.nnz)
    A_nz = rng.normal(size=tpl.A_pattern.nnz)
    rows = np.array([0, 3, 5, tpl.m - 1])
    maps = DenseMaps(tpl, rows)
    H, A = maps.dense(P_nz, A_nz)
    P = tpl.P_matrix(P_nz).toarray()
    assert np.array_equal(H, np.triu(P) + np.triu(P, 1).T)
    assert np.array_equal(A, tpl.A_matrix(A_nz).toarray()[rows])
