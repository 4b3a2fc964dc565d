"""Every backend compiled from the one formulation: fixed points, agreement, bounds."""

import numpy as np
import pytest

from footstep_opt import alip
from footstep_opt.experiments.instance_gen import walking_instance
from footstep_opt.formulations.mpc import build_formulation
from footstep_opt.solvers import BACKENDS, make_backend

P = alip.ALIPParams()
MODES = [("hard", "paper"), ("soft", "paper"), ("soft", "exact"), ("hard", "exact")]


def nominal_instance(L=0.3, W=0.1, N=4):
    sd = P.sigma_des
    z0 = [alip.nominal_dcm_x(L, sd), alip.nominal_dcm_y(1, W, sd, P.step_width)]
    return walking_instance([L] * (N + 1), [W] * (N + 1), 1, z0, P)


@pytest.mark.parametrize("name", list(BACKENDS))
@pytest.mark.parametrize("modes", MODES)
def test_nominal_gait_is_the_optimum(name, modes):
    """From the periodic gait's own initial DCM the optimum is that gait, at zero cost."""
    inst = nominal_instance()
    b = make_backend(name, 4, *modes)
    sol = b.solve(inst)
    assert sol.status == "optimal"
    # A relaxation is only pinned where the cost is: its first step (beta^4 = 1 leaves the
    # last durations almost free in the relaxed problem).
    n = 1 if b.relaxation else 4
    np.testing.assert_allclose(sol.T[:n], 0.5, atol=2e-4)
    np.testing.assert_allclose(sol.u[:n], inst.u_des[:n], atol=2e-4)
    np.testing.assert_allclose(sol.z[:n], inst.z_des[:n], atol=2e-4)
    # Weights are ~2e7 per m^2: 20 is a 1 mm error (the OSQP relaxation stops at 1e-5).
    assert (sol.lower_bound if b.relaxation else sol.cost) == pytest.approx(0.0, abs=20.0)


@pytest.fixture(scope="module")
def ipopt_runs(instances):
    out = {}
    for modes in MODES:
        b = make_backend("ipopt", 4, *modes)
        out[modes] = [b.solve(i) for i in instances]
    return out


@pytest.mark.parametrize("name", ["sqp-osqp", "sqp-clarabel"])
@pytest.mark.parametrize("modes", MODES)
def test_converged_sqp_matches_ipopt(name, modes, instances, ipopt_runs):
    b = make_backend(name, 4, *modes)
    agree = 0
    for inst, ref in zip(instances, ipopt_runs[modes], strict=True):
        b.reset()
        sol = b.solve(inst)
        if ref.ok and sol.ok:
            agree += abs(sol.cost - ref.cost) <= 1e-4 * max(abs(ref.cost), 1.0)
    solved = sum(r.ok for r in ipopt_runs[modes])
    assert solved >= 15
    assert agree >= 0.9 * solved


@pytest.mark.parametrize("name", ["mccormick-osqp", "mccormick-clarabel"])
@pytest.mark.parametrize("modes", MODES)
def test_mccormick_is_a_lower_bound(name, modes, instances, ipopt_runs):
    b = make_backend(name, 4, *modes)
    checked = 0
    for inst, ref in zip(instances, ipopt_runs[modes], strict=True):
        sol = b.solve(inst)
        if not (ref.ok and sol.ok):
            continue
        checked += 1
        assert sol.lower_bound <= ref.cost + 1e-6 * max(abs(ref.cost), 1.0)
        assert sol.cost >= ref.cost - 1e-6 * max(abs(ref.cost), 1.0)  # a feasible-ish point
        # The first step of the relaxation is exact: z^1 = sigma^1 z^0 - u^1.
        V = b.form.vars
        xr = sol.info["x_relaxed"]
        np.testing.assert_allclose(xr[V.z[0]], xr[V.sigma[0]] * inst.z0 - xr[V.u[0]], atol=1e-5)
        # The propagated bounds contain the exact optimum.
        lo, hi = b.bounds(b.form.params.pack(inst))
        assert np.all(ref.x >= lo - 1e-6) and np.all(ref.x <= hi + 1e-6)
    assert checked >= 15


def test_fixed_timing_pins_sigma_and_is_a_restriction(instances, ipopt_runs):
    b = make_backend("fixed-timing-osqp", 4, "soft", "paper")
    solved = 0
    for inst, ref in zip(instances, ipopt_runs[("soft", "paper")], strict=True):
        sol = b.solve(inst)
        if sol.ok:
            solved += 1
            np.testing.assert_allclose(sol.sigma, inst.sigma_des, rtol=1e-9)
            assert ref.ok and sol.cost >= ref.cost - 1e-6 * abs(ref.cost)
        else:  # infeasible with the timing pinned: a status, never a bogus point
            assert sol.status in ("infeasible", "failed")
    # the property must have been checked: these instances give 10 of 20 solved
    assert solved >= 5, solved


def test_alip_qp_is_exact_for_one_step(instances):
    qp = make_backend("alip-qp", 1, "soft")
    nlp = make_backend("ipopt", 1, "soft")
    from footstep_opt.instance import ProblemInstance

    for inst in instances[:8]:
        d = inst.to_dict()
        for k in (
            "u_des",
            "z_des",
            "sigma_des",
            "u_min",
            "u_max",
            "z_min",
            "z_max",
            "alpha",
            "beta",
        ):
            d[k] = d[k][:1]
        d["horizon"] = 1
        one = ProblemInstance.from_dict(d)
        a, b = qp.solve(one), nlp.solve(one)
        assert a.ok and b.ok
        assert a.cost == pytest.approx(b.cost, rel=1e-5, abs=1e-3)
        np.testing.assert_allclose(a.u, b.u, atol=1e-5)
    with pytest.raises(ValueError):
        make_backend("alip-qp", 4)


def test_rti_iterations_converge_to_the_nlp_solution(instances, ipopt_runs):
    b = make_backend("sqp-osqp-rti", 4, "soft", "exact")
    ref = ipopt_runs[("soft", "exact")][3]
    inst = instances[3]
    for _ in range(30):
        sol = b.solve(inst)
    assert sol.cost == pytest.approx(ref.cost, rel=1e-5)


@pytest.mark.parametrize("name", [*BACKENDS, "sqp-osqp-rti"])
def test_infeasible_instance_reports_status_not_exception(name):
    inst = nominal_instance()
    inst.z0 = np.array([2.0, 1.5])  # far outside any viable state: no step can recover
    sol = make_backend(name, 4, "hard", "paper").solve(inst)
    assert sol.status in ("infeasible", "failed")
    assert sol.cost is None


def test_soft_bounds_always_answer():
    inst = nominal_instance()
    inst.z0 = np.array([0.6, -0.3])
    for name in ("ipopt", "sqp-clarabel", "mccormick-clarabel"):
        sol = make_backend(name, 4, "soft", "paper").solve(inst)
        assert sol.ok and sol.z_violation > 0


def test_unknown_backend_lists_valid_names():
    with pytest.raises(ValueError, match="valid names: ipopt"):
        make_backend("nosuch-nlp", 4)


def test_formulation_is_built_once():
    assert build_formulation(4, "soft", "exact") is build_formulation(4, "soft", "exact")


@pytest.mark.parametrize("name", list(BACKENDS))
@pytest.mark.parametrize("modes", [("hard", "paper"), ("soft", "paper")])
def test_first_step_offset_enters_every_backend(name, modes):
    """With the affine first step z^1 = sigma z^0 - u^1 + d, the nominal gait with its
    first step (target and box) moved by d is again the optimum at zero cost."""
    from dataclasses import replace

    base = nominal_instance()
    d = np.array([0.012, -0.007])
    u_des, u_min, u_max = base.u_des.copy(), base.u_min.copy(), base.u_max.copy()
    for a in (u_des, u_min, u_max):
        a[0] += d
    inst = replace(base, u_des=u_des, u_min=u_min, u_max=u_max, z_offset=d)
    sol = make_backend(name, 4, *modes).solve(inst)
    assert sol.status == "optimal"
    np.testing.assert_allclose(sol.u[0], base.u_des[0] + d, atol=2e-4)
    np.testing.assert_allclose(sol.z[0], base.z_des[0], atol=2e-4)
    np.testing.assert_allclose(sol.T[0], 0.5, atol=2e-4)
    # the reported z is the true (affine) rollout
    assert (sol.lower_bound if sol.lower_bound is not None else sol.cost) == pytest.approx(
        0.0, abs=20.0
    )


@pytest.mark.parametrize(
    "name, expect",
    [
        ("sqp-osqp", "sqp-piqp"),
        ("sqp-clarabel-rti", "sqp-piqp-rti"),
        ("mccormick-polished-daqp", "mccormick-polished-piqp"),
        ("mccormick-pw2-daqp", "mccormick-pw2-piqp"),
        ("fixed-timing-osqp", "fixed-timing-piqp"),
        ("bnb", "bnb-piqp"),
    ],
)
def test_on_qp_solver_names_a_backend_that_exists(name, expect):
    from footstep_opt.solvers import is_backend_name, on_qp_solver

    assert on_qp_solver(name, "piqp") == expect and is_backend_name(expect)


def test_bnb_on_another_qp_solver_says_so():
    b = make_backend("bnb-osqp", 2)
    assert b.qp_solver == "osqp" and b.name == "bnb-osqp"
    assert make_backend("bnb", 2).name == "bnb"
    for bad in ("ipopt", "scip", "gurobi", "bnb-rti"):
        with pytest.raises(ValueError):
            from footstep_opt.solvers import on_qp_solver

            on_qp_solver(bad, "daqp")


def _every_name() -> list[str]:
    """One canonical name of every form the grammar accepts, on every installed QP solver."""
    from footstep_opt.solvers.engines import qp_solver_names

    names = ["ipopt", "bnb", "alip-qp", "scip", "gurobi", "shor", "shor-scs"]
    for q in qp_solver_names():
        names += [f"sqp-{q}", f"sqp-{q}-rti", f"mccormick-{q}", f"fixed-timing-{q}", f"bnb-{q}"]
        names += [f"mccormick-polished-{q}", f"mccormick-obbt-{q}", f"lagrangian-{q}"]
        names += [f"mccormick-pw2-{q}", f"mccormick-pw13-{q}"]
    return names


@pytest.mark.parametrize("name", _every_name())
def test_backend_names_round_trip(name):
    from footstep_opt.solvers import is_backend_name, parse_backend_name

    parsed = parse_backend_name(name)
    assert str(parsed) == name and is_backend_name(name)
    assert parse_backend_name(str(parsed)) == parsed


def test_parsed_backend_name_fields():
    from footstep_opt.solvers import BackendName, parse_backend_name

    assert parse_backend_name("sqp-daqp-rti") == BackendName("sqp", "daqp", True, None)
    assert parse_backend_name("mccormick-pw3-osqp") == BackendName("mccormick-pw", "osqp", False, 3)
    assert parse_backend_name("mccormick-polished-daqp").method == "mccormick-polished"
    assert parse_backend_name("bnb") == BackendName("bnb")
    assert parse_backend_name("shor-scs") == BackendName("shor", "scs")


@pytest.mark.parametrize(
    "bad",
    ["cplex", "", "sqp", "sqp-nosuch", "sqp-osqp-rti-rti", "mccormick-osqp-rti", "bnb-rti",
     "ipopt-osqp", "alip-qp-rti", "shor-clarabel", "mccormick-pw-osqp", "mccormick-pw3",
     "mccormick-pw3-osqp-rti", "SQP-OSQP", "sqp--osqp"],
)  # fmt: skip
def test_bad_backend_names_say_the_grammar(bad):
    from footstep_opt.solvers import backend_patterns, is_backend_name, parse_backend_name

    assert not is_backend_name(bad)
    with pytest.raises(ValueError, match="unknown backend") as err:
        parse_backend_name(bad)
    for pattern in backend_patterns():
        assert pattern in str(err.value)
    assert "sqp-<qp>[-rti]" in backend_patterns() and "mccormick-pw<K>-<qp>" in backend_patterns()


def test_register_backend_makes_a_new_name_usable():
    from footstep_opt.solvers import (
        backend_patterns,
        is_backend_name,
        on_qp_solver,
        parse_backend_name,
        register_backend,
    )
    from footstep_opt.solvers import names as N
    from footstep_opt.solvers.sqp import SQPBackend

    class MySQP(SQPBackend):
        """A user's SQP variant: same solver, its own name."""

        @property
        def name(self) -> str:  # type: ignore[override]
            return f"my-sqp-{self.engine_name}"

    assert not is_backend_name("my-sqp-daqp")
    try:
        register_backend("my-sqp", MySQP, qp="required", rti=True)
        assert is_backend_name("my-sqp-daqp") and is_backend_name("my-sqp-osqp-rti")
        assert not is_backend_name("my-sqp")
        assert "my-sqp-<qp>[-rti]" in backend_patterns()
        assert str(parse_backend_name("my-sqp-daqp-rti")) == "my-sqp-daqp-rti"
        assert on_qp_solver("my-sqp-osqp", "daqp") == "my-sqp-daqp"
        b = make_backend("my-sqp-daqp-rti", 2)
        assert isinstance(b, MySQP) and b.engine_name == "daqp" and b.mode == "rti"
        assert b.name == "my-sqp-daqp"
        with pytest.raises(ValueError, match="already registered"):
            register_backend("my-sqp", MySQP)
        with pytest.raises(ValueError, match="bad backend method"):
            register_backend("My SQP", MySQP)
    finally:
        N.REGISTRY.pop("my-sqp", None)
    assert not is_backend_name("my-sqp-daqp")


def test_cli_solve_help_lists_every_backend_pattern(capsys):
    from footstep_opt.cli import main
    from footstep_opt.solvers import backend_patterns

    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    text = " ".join(capsys.readouterr().out.split()).replace("- ", "-")  # wrapped at hyphens
    for pattern in backend_patterns():
        assert pattern in text


@pytest.mark.parametrize("modes", [("hard", "paper"), ("soft", "exact")])
def test_ipopt_warm_multipliers_reach_the_cold_optimum_in_fewer_iterations(modes):
    """Consecutive planner-like calls (the same step, its DCM drifting as between 40 ms
    calls): starting from the last multipliers gives the optimum of the cold start."""
    from footstep_opt.solvers.ipopt import IpoptBackend

    warm = IpoptBackend(4, *modes)
    cold = IpoptBackend(4, *modes, warm_multipliers=False)
    base = nominal_instance(L=0.3, W=0.05)
    it_warm = it_cold = 0
    for k in range(12):
        inst = nominal_instance(L=0.3, W=0.05)
        inst.z0 = base.z0 + np.array([0.002, -0.001]) * k
        sw, sc = warm.solve(inst), cold.solve(inst)
        assert sw.status == sc.status == "optimal"
        np.testing.assert_allclose(sw.x, sc.x, atol=1e-6)
        it_warm, it_cold = it_warm + sw.iterations, it_cold + sc.iterations
    assert warm.warm_runs == 11 and cold.warm_runs == 0
    assert it_warm < it_cold


def test_ipopt_stale_multipliers_cost_a_retry_never_the_plan():
    """Multipliers of an unrelated instance (a far DCM, other targets): the call still
    returns the cold start's optimum, and ``reset`` forgets them."""
    from footstep_opt.solvers.ipopt import IpoptBackend

    b = IpoptBackend(4, "soft", "exact")
    ref = IpoptBackend(4, "soft", "exact", warm_multipliers=False)
    rng = np.random.default_rng(0)
    from footstep_opt.experiments.instance_gen import random_instance

    for _ in range(15):
        inst = random_instance(rng, 4, P, z0_noise=(0.05, 0.03))
        s, r = b.solve(inst), ref.solve(inst)
        assert s.status == r.status
        if r.ok:
            assert s.cost == pytest.approx(r.cost, rel=1e-6, abs=1e-3)
    assert b.warm_runs + b.cold_retries == 14
    b.reset()
    assert b._lam is None
