"""cvxpy as an independent modelling path: the same QPs written by hand from the paper.

The McCormick relaxation and the fixed-timing QP are built here directly in cvxpy from the
problem instance (equations (13)-(17) typed in again, independently of the CasADi
formulation) and must reach the optima of the compiled backends.
"""

import pytest

cp = pytest.importorskip("cvxpy")

from footstep_opt.solvers import make_backend  # noqa: E402


def _cost(inst, z, s, u):
    terms = []
    for k in range(inst.horizon):
        a, b = inst.alpha[k], inst.beta[k]
        terms.append(
            b
            * (
                a[0] * cp.square(z[k, 0] - inst.z_des[k, 0])
                + a[1] * cp.square(z[k, 1] - inst.z_des[k, 1])
                + a[2] * cp.square(s[k] - inst.sigma_des[k])
                + a[3] * cp.square(u[k, 0] - inst.u_des[k, 0])
                + a[4] * cp.square(u[k, 1] - inst.u_des[k, 1])
            )
        )
    return cp.sum(cp.hstack(terms))


def _box(inst, z, s, u):
    return [
        u >= inst.u_min,
        u <= inst.u_max,
        z >= inst.z_min,
        z <= inst.z_max,
        s >= inst.sigma_min_k,
        s <= inst.sigma_max_k,
    ]


def mccormick_cvxpy(inst, lo, hi, V):
    """McCormick relaxation of (13)-(17), paper stones, hard bounds, factor bounds lo/hi."""
    N = inst.horizon
    z, s, u = cp.Variable((N, 2)), cp.Variable(N), cp.Variable((N, 2))
    w = cp.Variable((N - 1, 2))
    cons = _box(inst, z, s, u)
    cons += [z[0] == s[0] * inst.z0 - u[0]]
    for k in range(1, N):
        sl, su = lo[V.sigma[k]], hi[V.sigma[k]]
        for d in range(2):
            zl, zu = lo[V.z[k - 1, d]], hi[V.z[k - 1, d]]
            sk, zk, wk = s[k], z[k - 1, d], w[k - 1, d]
            cons += [
                wk >= sl * zk + zl * sk - sl * zl,
                wk >= su * zk + zu * sk - su * zu,
                wk <= su * zk + zl * sk - su * zl,
                wk <= sl * zk + zu * sk - sl * zu,
                z[k, d] == wk - u[k, d],
            ]
    prob = cp.Problem(cp.Minimize(_cost(inst, z, s, u)), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob


def fixed_timing_cvxpy(inst):
    N = inst.horizon
    z, u = cp.Variable((N, 2)), cp.Variable((N, 2))
    s = inst.sigma_des
    cons = [u >= inst.u_min, u <= inst.u_max, z >= inst.z_min, z <= inst.z_max]
    prev = inst.z0
    for k in range(N):
        cons.append(z[k] == s[k] * prev - u[k])
        prev = z[k]
    prob = cp.Problem(cp.Minimize(_cost(inst, z, cp.Constant(s), u)), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob


@pytest.mark.parametrize("name", ["mccormick-osqp", "mccormick-clarabel"])
def test_mccormick_matches_cvxpy(instances, name):
    b = make_backend(name, 4, "hard", "paper")
    checked = 0
    for inst in instances[:10]:
        sol = b.solve(inst)
        bounds = b.bounds(b.form.params.pack(inst))
        if bounds is None or not sol.ok:
            continue
        prob = mccormick_cvxpy(inst, *bounds, b.form.vars)
        assert prob.status == "optimal"
        # The backend's bound is certified (weak duality): never above the relaxation's
        # optimum, and within the QP solver's accuracy of it.
        assert sol.lower_bound <= prob.value * (1 + 1e-7) + 1e-6
        assert sol.lower_bound == pytest.approx(prob.value, rel=1e-4)
        checked += 1
    assert checked >= 8


def test_fixed_timing_matches_cvxpy(instances):
    b = make_backend("fixed-timing-osqp", 4, "hard", "paper")
    agree = 0
    for inst in instances:
        sol = b.solve(inst)
        prob = fixed_timing_cvxpy(inst)
        if prob.status == "infeasible":
            assert sol.status in ("infeasible", "failed")
            continue
        assert sol.ok
        assert sol.cost == pytest.approx(prob.value, rel=1e-5, abs=1e-2)
        agree += 1
    assert agree >= 5
