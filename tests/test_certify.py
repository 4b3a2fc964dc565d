"""certify (bnb against the local solvers), the scip backend and the QP-solver names."""

import json

import numpy as np
import pytest

from footstep_opt.cli import main
from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.engines import qp_solver_names


def test_certify_writes_the_design_schema(tmp_path, capsys):
    out = tmp_path / "c"
    rc = main(
        [
            "certify", "--instances", "3", "--seed", "2", "--horizon", "2",
            "--time-limit", "0.3", "--local", "ipopt,sqp-daqp",
            "--relaxations", "mccormick-daqp", "--scip-instances", "0", "--out", str(out),
        ]
    )  # fmt: skip
    assert rc == 0
    doc = json.loads((out / "certify.json").read_text())
    assert doc["instances"] == 3 and doc["seed"] == 2
    assert set(doc["global"]) >= {"backend", "certified", "median_ms", "p99_ms", "nodes_median"}
    assert doc["global"]["backend"] == "bnb"
    for e in doc["local"].values():
        assert 0.0 <= e["global_fraction"] <= 1.0 and "worst_gap" in e
    for e in doc["relaxations"].values():
        # A lower bound never exceeds the certified optimum.
        assert e["lb_ratio_median"] is None or e["lb_ratio_median"] <= 1.0 + 1e-4
        assert e["lb_above_global"] == 0
    assert doc["ipopt_median_ms"] > 0
    assert (out / "certify.txt").exists() and (out / "instances.csv").exists()


def test_certify_rejects_bad_episode_spec(tmp_path, capsys):
    rc = main(["certify", "--episodes", "II:zero", "--out", str(tmp_path)])
    assert rc == 2
    assert capsys.readouterr().err.startswith("error: --episodes")


def test_qp_solver_names_and_unknown_solver():
    names = qp_solver_names()
    assert names[:3] == ["osqp", "clarabel", "daqp"]
    with pytest.raises(ValueError, match="installed"):
        make_backend("sqp-osqp", 4, qp_solver="nosuchqp")
    assert make_backend("mccormick-daqp", 2).name == "mccormick-daqp"
    assert make_backend("fixed-timing-daqp", 2).name == "fixed-timing-daqp"
    assert make_backend("sqp-daqp-rti", 2).name == "sqp-daqp-rti"


@pytest.mark.parametrize("qp", [q for q in qp_solver_names() if q not in ("scs",)])
def test_sqp_agrees_with_ipopt_on_every_qp_solver(qp):
    rng = np.random.default_rng(3)
    inst = random_instance(rng, 3)
    ref = make_backend("ipopt", 3).solve(inst)
    sol = make_backend("sqp-osqp", 3, qp_solver=qp).solve(inst)
    assert sol.ok and ref.ok
    assert sol.cost == pytest.approx(ref.cost, rel=1e-4)  # as test_backends: 1e-4


def test_scip_brackets_bnb():
    pytest.importorskip("pyscipopt")
    rng = np.random.default_rng(4)
    scip = make_backend("scip", 2, "hard", "paper", time_limit=2.0)
    bnb = make_backend("bnb", 2, "hard", "paper")
    for _ in range(3):
        inst = random_instance(rng, 2)
        s, b = scip.solve(inst), bnb.solve(inst)
        assert s.ok and b.ok
        assert b.cost <= s.cost * (1 + 1e-6)  # bnb never above SCIP's best point
        assert s.lower_bound <= b.cost * (1 + 1e-6)  # SCIP's bound never above bnb's optimum
        assert s.lower_bound <= s.cost * (1 + 1e-9)


def _scip_case(N, modes, index, time_limit):
    pytest.importorskip("pyscipopt")
    rng = np.random.default_rng(11)
    inst = [random_instance(rng, N) for _ in range(index + 1)][index]
    return make_backend("scip", N, *modes, time_limit=time_limit).solve(inst)


def _true_gap(s):
    return (s.cost - s.lower_bound) / max(abs(s.cost), 1e-9)


def test_scip_at_its_time_limit_says_time_limit():
    """N = 4 in 0.3 s: SCIP stops at its time limit with a point and a weak bound. The status
    is SCIP's (``timelimit`` -> ``time_limit``, once reported ``optimal``) and the gap is the
    returned point's, as bnb's."""
    s = _scip_case(4, ("hard", "paper"), 0, 0.3)
    assert s.info["scip_status"] == "timelimit" and s.status == "time_limit"
    assert s.ok and not s.info["certified"]
    assert s.gap > 1e-4 and s.gap == pytest.approx(_true_gap(s), rel=1e-9)


def test_scip_gap_is_the_returned_points_in_soft_mode():
    """Soft bounds: SCIP closes its own gap (status ``optimal``) on a point whose slacks sit
    1e-8 below 0 (its tolerance), worth rho * 1e-8 = 2 per slack; its bound is that far
    below the cost of the returned point. The reported gap is that true one (it was 0.0)."""
    s = _scip_case(2, ("soft", "paper"), 3, 10.0)
    assert s.info["scip_status"] == "optimal" and s.status == "optimal"
    assert s.info["scip_gap"] < 1e-6  # SCIP's own view
    assert s.gap == pytest.approx(_true_gap(s), rel=1e-9) and s.gap > 1e-4
    assert not s.info["certified"]


def test_scip_is_quiet_on_stderr(capfd):
    """SoPlex's "Cannot set feasibility tolerance ... without GMP" lines (written to the
    C-level stderr while SCIP tightens its LP tolerance) are counted, not printed."""
    s = _scip_case(2, ("hard", "paper"), 5, 10.0)
    err = capfd.readouterr().err
    assert "GMP" not in err, err[:200]
    assert s.status == "optimal" and s.info["certified"] and s.gap <= 1e-4
    assert s.info["soplex_gmp_warnings"] >= 0


def test_soplex_filter_passes_every_other_byte(capfd):
    pytest.importorskip("pyscipopt")
    import os

    from footstep_opt.solvers.scip import soplex_quiet

    info = {}
    with soplex_quiet(info):
        os.write(2, b"Cannot set feasibility tolerance to small value 1e-12 without GMP")
        os.write(2, b" - using 1e-10.\nsomething else\n")
        os.write(1, b"on stdout\n")
    out = capfd.readouterr()
    assert out.err == "something else\n" and out.out == "on stdout\n"
    assert info["soplex_gmp_warnings"] == 1


@pytest.mark.closed_loop
def test_episode_instances_are_the_planner_calls_with_their_warm_starts():
    from footstep_opt.experiments.certify import episode_instances

    insts, starts, zb, st = episode_instances("I", 0, "sqp-daqp", steps=2)
    assert insts and len(starts) == len(insts)
    assert (zb, st) == ("soft", "exact")  # the planner's defaults
    assert all(i.horizon == 4 for i in insts)
    # Later calls are warm-started by the loop (its previous plan).
    assert any(s is not None for s in starts[1:])


def test_wide_generator_is_seeded_and_covers_its_ranges():
    from footstep_opt.experiments.instance_gen import WIDE_HORIZONS, generate

    a = generate("wide", 120, 5)
    b = generate("wide", 30, 5)
    assert [i.to_dict() for i in a[:30]] == [i.to_dict() for i in b]  # one stream per index
    assert [i.to_dict() for i in generate("wide", 3, 6)] != [i.to_dict() for i in a[:3]]
    assert {i.horizon for i in a} == set(range(WIDE_HORIZONS[0], WIDE_HORIZONS[1] + 1))
    assert {(i.meta["z_bounds"], i.meta["stones"]) for i in a} == {
        ("hard", "paper"), ("hard", "exact"), ("soft", "paper"), ("soft", "exact")}  # fmt: skip
    assert any((i.z0 == 0).any() for i in a)
    assert any((i.z_offset != 0).any() for i in a) and any((i.z_u_gain != 0).any() for i in a)
    assert any(not np.isfinite(i.z_max).all() for i in a)
    assert any(i.beta[-1] > i.beta[0] for i in a) and any(i.beta[-1] < i.beta[0] for i in a)
    fixed = generate("wide", 10, 5, horizon=3, z_bounds="soft", stones="exact")
    assert all(i.horizon == 3 and i.meta["z_bounds"] == "soft" for i in fixed)
    with pytest.raises(ValueError, match="generator"):
        generate("nosuch", 1, 0)
    # the paper generator is the one certify always drew
    rng = np.random.default_rng(2)
    assert generate("paper", 2, 2, horizon=3)[1].to_dict() == [
        random_instance(rng, 3) for _ in range(2)][1].to_dict()  # fmt: skip


def test_certify_on_the_wide_generator_with_gurobi(tmp_path, capsys):
    """Mixed horizons and modes: every instance is solved by backends of its own N and
    modes; bnb's certified optima agree with Gurobi's points and bounds."""
    have_gurobi = True
    try:
        import gurobipy  # noqa: F401
    except ImportError:
        have_gurobi = False
    out = tmp_path / "w"
    rc = main(
        [
            "certify", "--generator", "wide", "--instances", "8", "--seed", "1",
            "--time-limit", "2", "--local", "ipopt", "--relaxations", "mccormick-daqp",
            "--scip-instances", "0", "--gurobi-instances", "8", "--gurobi-time-limit", "20",
            "--out", str(out),
        ]
    )  # fmt: skip
    assert rc == 0
    doc = json.loads((out / "certify.json").read_text())
    assert doc["generator"] == "wide" and doc["instances"] == 8
    assert sum(doc["horizons"].values()) == 8 and sum(doc["modes"].values()) == 8
    g = doc["global"]
    assert {"p90_ms", "max_ms", "feasible", "failed"} <= set(g)
    rows = list(__import__("csv").DictReader(open(out / "instances.csv")))
    assert {r["horizon"] for r in rows} <= {str(n) for n in range(2, 9)}
    for r in rows:
        if r["bnb_status"] == "optimal":
            assert float(r["bnb_gap"]) <= 1e-4 or float(r["bnb_cost"]) - float(r["bnb_lb"]) <= 1e-6
    if have_gurobi:
        s = doc["gurobi"]
        assert s["instances"] == 8 and sum(s["statuses"].values()) == 8
        assert s["bnb_above_gurobi"] == 0 and s["gurobi_bound_above_bnb"] == 0
        assert s["gurobi_feasible_bnb_infeasible"] == 0
        assert "gurobi:" in (out / "certify.txt").read_text()
    else:
        assert "gurobi" not in doc
