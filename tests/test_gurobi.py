"""The gurobi backend: agreement with bnb and IPOPT, its statuses, its model builder."""

import math

import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.bnb import ATOL, RTOL

gp = pytest.importorskip("gurobipy")


def _true_cost(form, inst, p, x):
    """(13) at the model point's (sigma, u) with z from the true dynamics."""
    V = form.vars
    sigma = np.clip(x[V.sigma], inst.sigma_min_k, inst.sigma_max_k)
    return form.cost(form.true_point(inst, sigma, x[V.u], p)[0], p)


def _tol(cost):
    return max(ATOL, RTOL * abs(cost))


@pytest.mark.parametrize(
    "N, modes, seed",
    [(2, ("hard", "paper"), 4), (3, ("soft", "exact"), 5), (3, ("hard", "exact"), 6),
     (1, ("hard", "paper"), 7)],
)  # fmt: skip
def test_gurobi_agrees_with_bnb_and_ipopt(N, modes, seed):
    rng = np.random.default_rng(seed)
    g = make_backend("gurobi", N, *modes, time_limit=30.0)
    b = make_backend("bnb", N, *modes)
    ip = make_backend("ipopt", N, *modes)
    for _ in range(3):
        inst = random_instance(rng, N)
        s, t, r = g.solve(inst), b.solve(inst), ip.solve(inst)
        assert s.status == "optimal" and t.status == "optimal", (s.info, t.info)
        assert s.ok and s.nodes is not None and s.info["gurobi_status"] == "OPTIMAL"
        # bnb's certified optimum is never above Gurobi's best point, Gurobi's bound
        # never above bnb's optimum, and the two optima agree within the tolerances.
        assert t.cost <= s.cost + _tol(s.cost)
        assert s.lower_bound <= t.cost + _tol(t.cost)
        assert s.cost == pytest.approx(t.cost, rel=3 * RTOL)
        # IPOPT's local optimum is feasible: never below the certified optimum.
        assert r.ok and r.cost >= t.cost - _tol(t.cost)
        # The gap is the returned point's, computed as bnb's.
        assert s.gap == pytest.approx((s.cost - s.lower_bound) / max(abs(s.cost), 1e-9))


def test_gurobi_at_a_tiny_time_limit_says_time_limit():
    rng = np.random.default_rng(11)
    inst = random_instance(rng, 6)
    s = make_backend("gurobi", 6, "soft", "exact", time_limit=1e-3).solve(inst)
    assert s.status == "time_limit" and s.info["gurobi_status"] == "TIME_LIMIT"
    assert not s.info.get("certified", False)
    if s.ok:  # with the incumbent it had: its gap is the true one, not certified
        assert s.gap is None or s.gap > RTOL


def test_gurobi_rejects_bad_options_and_instances():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="time_limit"):
            make_backend("gurobi", 2, time_limit=bad)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            make_backend("gurobi", 2, threads=bad)
    with pytest.raises(ValueError):
        make_backend("gurobi-daqp", 2)
    from footstep_opt.solvers import on_qp_solver

    with pytest.raises(ValueError, match="solves no QP"):
        on_qp_solver("gurobi", "daqp")
    g = make_backend("gurobi", 2)
    with pytest.raises(ValueError, match="horizon"):
        g.solve(random_instance(np.random.default_rng(0), 3))

    from footstep_opt.solvers.gurobi import build_model

    inst = random_instance(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match="horizon"):
        build_model(g.form, inst, g.form.params.pack(inst))
    inst2 = random_instance(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="parameter vector"):
        build_model(g.form, inst2, np.zeros(3))


def test_gurobi_build_model_takes_extra_rows():
    """The model builder's handles: fixing sigma at bnb's optimal timing with extra rows
    gives bnb's optimum; cutting that timing off gives no lower cost."""
    from footstep_opt.solvers.gurobi import build_model

    N = 3
    inst = random_instance(np.random.default_rng(8), N)
    b = make_backend("bnb", N, "hard", "exact")
    t = b.solve(inst)
    form, p = b.form, b.form.params.pack(inst)
    m, h = build_model(form, inst, p)
    assert h["z"].shape == (N, 2) and h["u"].shape == (N, 2) and h["sigma"].shape == (N,)
    soft = make_backend("gurobi", N, "soft", "exact").form
    assert build_model(soft, inst, soft.params.pack(inst))[1]["s"].shape == (N, 2)
    assert h["s"] is None  # hard mode
    m.addConstr(h["sigma"] == t.sigma)
    m.optimize()
    assert m.Status == gp.GRB.OPTIMAL
    # Gurobi's objective is its own point's, within its feasibility tolerance (a 1e-6
    # violation of a row weighted 1e7 moves it by 1e-4 relative): compare the true cost.
    assert _true_cost(form, inst, p, h["x"].X) == pytest.approx(t.cost, rel=1e-6)
    m2, h2 = build_model(form, inst, p)
    y = m2.addVar(vtype=gp.GRB.BINARY)  # a region choice: sigma^1 below or above its optimum
    lo, hi = inst.sigma_min_k[0], inst.sigma_max_k[0]
    m2.addConstr(h2["sigma"][0] <= t.sigma[0] - 0.2 + (hi - lo) * y)
    m2.addConstr(h2["sigma"][0] >= t.sigma[0] + 0.2 - (hi - lo) * (1 - y))
    m2.optimize()
    assert m2.Status == gp.GRB.OPTIMAL
    assert _true_cost(form, inst, p, h2["x"].X) >= t.cost - _tol(t.cost)


def test_scip_build_model_has_the_same_handles():
    pytest.importorskip("pyscipopt")
    from footstep_opt.solvers.scip import build_model

    N = 2
    inst = random_instance(np.random.default_rng(4), N)
    b = make_backend("bnb", N)
    t = b.solve(inst)
    m, h = build_model(b.form, inst, b.form.params.pack(inst))
    assert h["z"].shape == (N, 2) and h["sigma"].shape == (N,) and h["s"] is None
    assert len(h["x"]) == b.form.n_x
    m.setParam("limits/time", 2.0)
    m.optimize()
    assert m.getStatus() in ("optimal", "gaplimit", "timelimit") and m.getNSols() > 0
    x = np.array([m.getSolVal(m.getBestSol(), v) for v in h["x"]])
    # SCIP's best point is never below bnb's certified optimum, its bound never above.
    assert _true_cost(b.form, inst, b.form.params.pack(inst), x) >= t.cost - _tol(t.cost)
    assert m.getDualbound() <= t.cost + _tol(t.cost)


def test_solve_cli_takes_gurobi_with_a_time_limit(tmp_path):
    import json

    from footstep_opt.cli import main

    inst = random_instance(np.random.default_rng(2), 2)
    f = tmp_path / "i.json"
    f.write_text(json.dumps(inst.to_dict()))
    out = tmp_path / "s.json"
    rc = main(["solve", "--instance", str(f), "--backend", "gurobi", "--time-limit", "20",
               "--json", str(out)])  # fmt: skip
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["status"] == "optimal" and doc["backend"] == "gurobi" and doc["nodes"] >= 0
