"""Branch and bound on sigma: a certified global optimum, checked three independent ways."""

import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.bnb import _FixedSigma


@pytest.fixture(scope="module")
def small_instances():
    rng = np.random.default_rng(5)
    return [random_instance(rng, 2) for _ in range(6)]


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1.0)


@pytest.mark.parametrize("modes", [("hard", "paper"), ("soft", "exact")])
def test_bnb_matches_a_dense_grid_over_sigma(small_instances, modes):
    """N = 2: the fixed-sigma QP on a 60 x 20 grid of timings, refined around its three best
    points, brackets the global optimum: its minimum is an upper bound, which bnb's cost and
    bound never exceed, and it comes within 2% of bnb's cost."""
    b = make_backend("bnb", 2, *modes, time_limit=0.5)
    grid = _FixedSigma(2, *modes)
    grid.engine_name = "daqp"
    F = grid.form
    for inst in small_instances[:3]:
        sol = b.solve(inst)
        assert sol.ok and sol.nodes >= 1
        p = F.params.pack(inst)

        def cost(sig, inst=inst, p=p):
            out = grid.solve_at(p, sig)
            if out is None:
                return np.inf
            xt, viol = F.true_point(inst, sig, out[0][F.vars.u])
            if modes[0] == "hard" and viol > 1e-6:
                return np.inf
            return F.cost(xt, p, with_penalty=F.vars.soft)

        lo, hi = inst.sigma_min_k, inst.sigma_max_k
        h = (hi - lo) / np.array([59, 19])
        coarse = [
            (cost(np.array([a, c])), a, c)
            for a in np.linspace(lo[0], hi[0], 60)
            for c in np.linspace(lo[1], hi[1], 20)
        ]
        best = min(v for v, *_ in coarse)
        for _, a, c in sorted(coarse)[:3]:  # refine around the three best grid points
            for a2 in np.linspace(a - h[0], a + h[0], 15):
                for c2 in np.linspace(c - h[1], c + h[1], 15):
                    best = min(best, cost(np.clip(np.array([a2, c2]), lo, hi)))
        assert np.isfinite(best)
        assert sol.cost <= best + 1e-6 * abs(best)
        assert sol.lower_bound <= best + 1e-6 * abs(best)
        assert sol.lower_bound <= sol.cost + 1e-9 * abs(sol.cost)
        assert best <= sol.cost * (1 + 2e-2)  # the refined grid comes close
        if sol.info["certified"]:
            assert sol.cost - sol.lower_bound <= max(1e-6, 1e-4 * abs(sol.cost)) + 1e-9


def test_bnb_is_never_above_ipopt_and_bounds_it(instances):
    b = make_backend("bnb", 4, "hard", "paper", time_limit=1.0)
    ip = make_backend("ipopt", 4, "hard", "paper")
    checked = 0
    for inst in instances[:5]:
        sol, ref = b.solve(inst), ip.solve(inst)
        if not ref.ok:
            continue
        checked += 1
        assert sol.ok
        assert sol.cost <= ref.cost * (1 + 1e-6) + 1e-9
        assert sol.lower_bound <= ref.cost * (1 + 1e-9)
        assert (
            0.0
            <= sol.gap
            == pytest.approx((sol.cost - sol.lower_bound) / abs(sol.cost), rel=1e-6, abs=1e-12)
        )
    assert checked >= 3


def test_bnb_reports_infeasible_instances():
    rng = np.random.default_rng(1)
    inst = random_instance(rng, 3)
    inst.z0 = np.array([2.0, 1.5])  # far outside any viable state
    sol = make_backend("bnb", 3, "hard", "paper").solve(inst)
    assert sol.status == "infeasible" and sol.cost is None


def test_bnb_anytime_limit_returns_a_plan_with_its_gap(instances):
    b = make_backend("bnb", 4, "soft", "exact", max_nodes=3)
    sol = b.solve(instances[0])
    assert sol.ok and sol.nodes <= 3 + 2
    assert sol.lower_bound <= sol.cost and sol.gap >= 0.0
    assert sol.status == ("optimal" if sol.info["certified"] else "node_limit")
    d = sol.to_dict()
    assert d["gap"] == sol.gap and d["nodes"] == sol.nodes


@pytest.fixture(scope="module")
def uncertified_at_root():
    """An instance whose root node leaves a 0.9% gap without local descents (``polish``
    off; bnb certified it in about 500 nodes, 0.3-0.7 s, before IPOPT ran from the root
    incumbent: now at the root)."""
    rng = np.random.default_rng(11)
    return [random_instance(rng, 4) for _ in range(20)][19]


def test_bnb_stopped_by_its_time_limit_says_so(uncertified_at_root):
    """1 ms: the root node and no more; the incumbent comes back as a plan with status
    ``time_limit``, its bound and a gap above the certification tolerance."""
    sol = make_backend("bnb", 4, "hard", "paper", time_limit=1e-3).solve(uncertified_at_root)
    assert sol.status == "time_limit" and sol.ok and not sol.info["certified"]
    assert sol.gap > 1e-4 and sol.cost - sol.lower_bound > max(1e-6, 1e-4 * sol.cost)
    assert sol.gap == pytest.approx((sol.cost - sol.lower_bound) / sol.cost, rel=1e-9)
    assert sol.z_violation <= 1e-6  # a feasible plan
    d = sol.to_dict()
    assert d["status"] == "time_limit" and d["gap"] == sol.gap and d["lower_bound"] is not None


def test_bnb_stopped_by_its_node_limit_says_so(uncertified_at_root):
    """One node (the root) with time to spare: status ``node_limit`` (a node limit does not
    depend on the machine's speed). Without the local descents (which certify this
    instance at the root), the root leaves its gap."""
    b = make_backend("bnb", 4, "hard", "paper", time_limit=60.0, max_nodes=1, polish=False)
    sol = b.solve(uncertified_at_root)
    assert sol.status == "node_limit" and sol.ok and sol.nodes == 1
    assert sol.gap > 1e-4 and sol.lower_bound < sol.cost


def test_bnb_with_time_to_spare_certifies(uncertified_at_root):
    """No node limit and a generous time limit: status ``optimal`` only with the gap within
    1e-4, and the certified optimum is no worse than a limited search's incumbent."""
    b = make_backend("bnb", 4, "hard", "paper", time_limit=60.0, max_nodes=None)
    sol = b.solve(uncertified_at_root)
    short = make_backend("bnb", 4, "hard", "paper", max_nodes=1).solve(uncertified_at_root)
    assert sol.status == "optimal" and sol.info["certified"]
    assert sol.gap <= 1e-4 and sol.lower_bound <= sol.cost
    assert sol.cost <= short.cost * (1 + 1e-9) and sol.lower_bound >= short.lower_bound


def test_bnb_limit_before_any_plan_is_a_limit_without_a_point():
    """Hard bounds, cold start, one node: the fixed-sigma QP at the root relaxation's timing
    is infeasible here, so without the local descents (IPOPT from the start point finds a
    plan at the root) the search stops at its node limit without a feasible point. The
    status is the limit's (it was ``failed``), with no plan (not ``ok``)."""
    rng = np.random.default_rng(11)
    inst = [random_instance(rng, 4) for _ in range(26)][25]
    b = make_backend("bnb", 4, "hard", "paper", time_limit=60.0, max_nodes=1, polish=False)
    sol = b.solve(inst)
    assert sol.status == "node_limit" and sol.nodes == 1
    assert not sol.ok and sol.cost is None and sol.x is None
    full = make_backend("bnb", 4, "hard", "paper", time_limit=60.0).solve(inst)
    assert full.status == "optimal"  # feasible after all: the limit, not the instance
    root = make_backend("bnb", 4, "hard", "paper", time_limit=60.0, max_nodes=1).solve(inst)
    assert root.ok and root.cost >= full.cost - max(1e-6, 1e-4 * full.cost)


def test_bnb_runs_on_every_persistent_qp_solver(small_instances):
    inst = small_instances[0]
    costs = [
        make_backend("bnb", 2, "hard", "paper", qp_solver=q).solve(inst).cost
        for q in ("daqp", "osqp", "clarabel")
    ]
    assert max(costs) - min(costs) <= 1e-4 * abs(min(costs))


def test_polished_relaxation_is_feasible_and_bounded(instances):
    b = make_backend("mccormick-polished-daqp", 4, "hard", "paper")
    g = make_backend("bnb", 4, "hard", "paper", time_limit=0.5)
    for inst in instances[:3]:
        s, ref = b.solve(inst), g.solve(inst)
        assert s.ok and ref.ok
        assert s.z_violation <= 1e-6  # a feasible plan, z from the true dynamics
        assert s.cost >= ref.lower_bound * (1 - 1e-9)  # never below the certified bound
        assert s.lower_bound <= ref.cost * (1 + 1e-6)


@pytest.mark.parametrize(
    "name", ["mccormick-obbt-daqp", "mccormick-pw2-daqp", "lagrangian-daqp", "shor"]
)
def test_tighter_relaxations_bound_the_global_optimum(name, small_instances):
    pytest.importorskip("cvxpy")
    modes = ("hard", "paper")
    r = make_backend(name, 2, *modes)
    mc = make_backend("mccormick-daqp", 2, *modes)
    g = make_backend("bnb", 2, *modes)
    for inst in small_instances[:3]:
        s, ref, plain = r.solve(inst), g.solve(inst), mc.solve(inst)
        assert s.ok and ref.ok and plain.ok
        tol = 1e-6 * abs(ref.cost)
        assert s.lower_bound <= ref.cost + tol  # below the certified optimum
        assert s.cost >= ref.lower_bound - tol  # its plan is feasible
        if name.startswith("mccormick-"):  # a tightened box only tightens McCormick
            assert s.lower_bound >= plain.lower_bound - tol


@pytest.fixture(scope="module")
def certify_seed11():
    """The instances of ``footstep-opt certify --instances 1000 --seed 11``."""
    rng = np.random.default_rng(11)
    return [random_instance(rng, 4) for _ in range(893)]


@pytest.mark.parametrize("index", [210, 892])
def test_bnb_bound_keeps_moving_on_instances_that_stalled(certify_seed11, index):
    """Two instances where the search once stalled at a fixed lower bound (gap 2.7e-3 and
    4.9e-3 after 20000 nodes): branching on the alpha-BB error while the Lagrangian bound
    with fixed multipliers no longer improved split one sigma ever finer (892), or a sigma
    already 1e-12 wide (210). With the McCormick rule in those nodes both certify in a
    few hundred nodes. A node limit, not a time limit: the test does not depend on speed."""
    b = make_backend("bnb", 4, "hard", "paper", time_limit=120.0, max_nodes=3000)
    sol = b.solve(certify_seed11[index])
    assert sol.ok and sol.info["certified"], (sol.gap, sol.nodes)
    assert sol.nodes < 3000


def _standing_start(z0):
    """The first steps from rest (0.1 m, then 0.2 and 0.3 m): ``z0_x = 0``, as the ALIP's
    standing start gives, and approach-step boxes (0.5 x 0.2 m half sizes)."""
    from footstep_opt.experiments.instance_gen import walking_instance

    L = np.array([0.1, 0.2, 0.3, 0.3, 0.3])
    return walking_instance(L, np.zeros(5), 1, np.array(z0), half_box=np.array([0.5, 0.2]))


@pytest.mark.parametrize("modes", [("hard", "paper"), ("hard", "exact")])
def test_bnb_certifies_a_standing_start_at_ipopts_optimum(modes):
    """``z^0_x = 0`` makes the coefficient of sigma^1 in the first dynamics row zero (the
    bound tightening once divided by it): bnb certifies the optimum IPOPT finds."""
    inst = _standing_start([0.0, 0.045])
    sol = make_backend("bnb", 4, *modes, time_limit=30.0).solve(inst)
    ref = make_backend("ipopt", 4, *modes).solve(inst)
    assert ref.ok
    assert sol.status == "optimal" and sol.info["certified"], sol.info.get("error")
    assert sol.cost == pytest.approx(ref.cost, rel=1e-4)
    assert sol.lower_bound <= ref.cost * (1 + 1e-9)
    assert sol.gap <= 1e-4


def test_bnb_at_a_zero_dcm_is_below_ipopt():
    """Both components of ``z^0`` zero: bnb certifies a global optimum at or below IPOPT's
    (here IPOPT stops at a local one, 0.4% above)."""
    inst = _standing_start([0.0, 0.0])
    sol = make_backend("bnb", 4, "hard", "paper", time_limit=30.0).solve(inst)
    ref = make_backend("ipopt", 4, "hard", "paper").solve(inst)
    assert ref.ok and sol.status == "optimal" and sol.info["certified"]
    assert sol.cost <= ref.cost * (1 + 1e-6)
    assert sol.z_violation <= 1e-6


def test_bnb_never_calls_a_soft_bound_instance_infeasible():
    """Soft z bounds (every plan is feasible), sigma up to 18 over 6 steps: the DCM runs
    10 km past its bounds and DAQP called the root relaxation infeasible, which bnb took
    as a proof. A relaxation the QP solver calls infeasible in soft mode is now a failed
    node (no bound), so the answer is a plan with an honest gap, never ``infeasible``."""
    from pathlib import Path

    from footstep_opt.instance import ProblemInstance

    inst = ProblemInstance.load(Path(__file__).parent / "data" / "soft_dcm_far_past_bounds.json")
    sol = make_backend("bnb", inst.horizon, "soft", "exact", time_limit=0.5).solve(inst)
    assert sol.status != "infeasible"
    assert sol.ok and sol.status in ("optimal", "time_limit")
    assert sol.lower_bound is None or sol.lower_bound <= sol.cost
