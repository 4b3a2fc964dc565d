"""The region-choice search (FieldSearch) against brute force, its baselines, its limits
and its errors; the random field instances; certify --fields; the MIQCP references."""

import itertools
import json

import numpy as np
import pytest

from footstep_opt.experiments.certify_fields import greedy_instance
from footstep_opt.experiments.field_instances import random_field_instance
from footstep_opt.field_instance import FieldInstance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.bnb import ATOL, RTOL
from footstep_opt.solvers.field_bnb import FieldSearch

SEEDS = [25, 33, 48, 65]
"""Instances with 6-8 choices of stones (brute force stays cheap)."""


def _tol(c):
    return max(ATOL, RTOL * abs(c))


@pytest.fixture(scope="module")
def bnb():
    return make_backend("bnb", 4, "soft", "field", time_limit=5.0)


def test_random_field_instance_is_seeded_and_planner_built():
    a, b = random_field_instance(7), random_field_instance(7)
    assert a.counts == b.counts and a.ids == b.ids
    for x, y in zip(a.lo + a.hi, b.lo + b.hi, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.base.z0, b.base.z0)
    assert a.horizon == 4 and all(1 <= n <= 4 for n in a.counts)
    # the planner's modes: soft z bounds (finite rho), exact stones
    assert a.base.u_min.shape == (4, 2)
    with pytest.raises(ValueError, match="seed"):
        random_field_instance(-1)


@pytest.mark.parametrize("seed", SEEDS)
def test_field_search_equals_brute_force(bnb, seed):
    f = random_field_instance(seed)
    fs = FieldSearch(bnb, "free")
    sol = fs.solve(f)
    assert sol.status == "optimal"
    ub, lb = np.inf, np.inf
    for choice in itertools.product(*[range(n) for n in f.counts]):
        if not f.compatible([[j] for j in choice]):
            continue
        bnb.reset()
        s = bnb.solve(f.assign(choice))
        if s.cost is not None:
            ub = min(ub, s.cost)
        if s.lower_bound is not None:
            lb = min(lb, s.lower_bound)
        elif s.status == "infeasible":
            continue
        else:
            lb = -np.inf
    # the certified optimum is the best over every compatible choice, within tolerance
    assert sol.cost <= ub + _tol(ub)
    assert sol.cost >= lb - _tol(sol.cost)
    assert sol.lower_bound <= ub + _tol(ub)
    choice = sol.info["choice"]
    assert f.compatible([[j] for j in choice])
    assert sol.info["stones"] == [f.ids[k][j] for k, j in enumerate(choice)]


@pytest.mark.parametrize("seed", SEEDS[:2])
def test_baselines_never_beat_the_joint_optimum(bnb, seed):
    f = random_field_instance(seed)
    joint = FieldSearch(bnb, "free").solve(f)
    assert joint.status == "optimal"
    for search, inst in (
        (FieldSearch(bnb, "fixed"), f),
        (FieldSearch(bnb, "first"), f),
        (FieldSearch(bnb, "free"), greedy_instance(f)),
    ):
        s = search.solve(inst)
        if s.cost is None:  # greedy stones the legs cannot take
            assert s.status == "infeasible" and inst is not f
            continue
        assert s.cost >= joint.cost - _tol(joint.cost)
    fixed = FieldSearch(bnb, "fixed").solve(f)
    t1 = FieldSearch(bnb, "first").solve(f)
    assert t1.cost <= fixed.cost + _tol(fixed.cost)  # step 1 free relaxes nominal timing


def test_statuses_at_the_limits():
    f = random_field_instance(SEEDS[0])
    b = make_backend("bnb", 4, "soft", "field", time_limit=5.0, max_nodes=1)
    s = FieldSearch(b).solve(f)
    assert s.status in ("node_limit", "optimal")
    if s.status == "node_limit":
        assert s.ok and s.gap is not None and s.gap > 0
    b2 = make_backend("bnb", 4, "soft", "field", time_limit=1e-4)
    s2 = FieldSearch(b2).solve(random_field_instance(3))
    assert s2.status in ("time_limit", "optimal")
    assert s2.status != "time_limit" or s2.gap is None or s2.gap >= 0


def test_bad_input_raises(bnb):
    f = random_field_instance(SEEDS[0])
    b3 = make_backend("bnb", 3, "soft", "field")
    with pytest.raises(ValueError, match="horizon"):
        FieldSearch(b3).solve(f)
    with pytest.raises(ValueError, match="at least one candidate"):
        FieldInstance(f.base, [np.zeros((0, 2))] * 4, [np.zeros((0, 2))] * 4, [[]] * 4)
    with pytest.raises(ValueError, match="each of its 4 steps"):
        FieldInstance(f.base, f.lo[:3], f.hi[:3], f.ids[:3])
    with pytest.raises(ValueError, match="exact or field stone mode"):
        FieldSearch(make_backend("bnb", 4, "soft", "paper"))
    with pytest.raises(ValueError, match="timing"):
        FieldSearch(bnb, "late")
    with pytest.raises(TypeError, match="FieldInstance"):
        FieldSearch(bnb).solve(f.base)


def test_certify_fields_cli(tmp_path, capsys):
    from footstep_opt.cli import main

    out = tmp_path / "f"
    rc = main(
        [
            "certify", "--fields", "--instances", "3", "--seed", "25", "--time-limit", "1",
            "--scip-instances", "0", "--gurobi-instances", "0", "--out", str(out),
        ]
    )  # fmt: skip
    assert rc == 0
    doc = json.loads((out / "certify.json").read_text())
    f = doc["fields"]
    assert f["instances"] == 3 and f["seed"] == 25
    assert {"certified", "median_ms", "p90_ms", "p99_ms", "max_ms", "nodes_median"} <= set(f)
    for key in ("greedy", "miqp_fixed", "miqp_t1"):
        assert f[key]["below_joint_beyond_tolerance"] == 0
    assert "certified" in capsys.readouterr().out
    assert (out / "instances.csv").exists() and (out / "certify.txt").exists()


@pytest.mark.parametrize("solver", ["gurobi", "scip"])
def test_miqcp_agrees_with_field_search(bnb, solver):
    pytest.importorskip("gurobipy" if solver == "gurobi" else "pyscipopt")
    from footstep_opt.solvers.field_miqcp import FieldMIQCP

    for seed in SEEDS[:2] if solver == "gurobi" else SEEDS[1:2]:
        f = random_field_instance(seed)
        joint = FieldSearch(bnb).solve(f)
        assert joint.status == "optimal"
        for form in ("hull", "bigm"):
            m = FieldMIQCP(4, "soft", solver, form, time_limit=30.0)
            s = m.solve_field(f)
            assert s.status in ("optimal", "time_limit")
            assert s.cost is not None
            # bnb's certified optimum is never above the reference's best point, and the
            # reference's bound never above bnb's optimum (beyond the certificate's tolerance)
            assert joint.cost <= s.cost + _tol(s.cost)
            assert s.lower_bound is None or s.lower_bound <= joint.cost + _tol(joint.cost)
            if s.status == "optimal" and s.info["certified"]:
                assert abs(s.cost - joint.cost) <= 2 * _tol(joint.cost)


def test_relaxation_bounds_below_the_optimum(bnb):
    pytest.importorskip("gurobipy")
    from footstep_opt.solvers.field_miqcp import root_bound

    for seed in SEEDS:
        f = random_field_instance(seed)
        joint = FieldSearch(bnb).solve(f)
        hull, bigm = root_bound(f, "hull"), root_bound(f, "bigm")
        assert hull is not None and bigm is not None
        assert hull <= joint.cost + _tol(joint.cost)
        assert bigm <= joint.cost + _tol(joint.cost)
        # the hull is the tighter form (up to the QP solver's tolerance)
        assert hull >= bigm - 1e-4 * max(1.0, abs(joint.cost))
