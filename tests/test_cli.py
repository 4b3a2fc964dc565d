"""The footstep-opt command line: its contracts (docs/cli.md, docs/outputs.md) and one-line
errors."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from footstep_opt.cli import main


def _write(tmp_path, d, name="inst.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def test_solve_writes_the_contract(instances, tmp_path):
    inst = _write(tmp_path, instances[0].to_dict())
    out = tmp_path / "sol.json"
    assert (
        main(["solve", "--instance", str(inst), "--backend", "sqp-osqp", "--json", str(out)]) == 0
    )
    sol = json.loads(out.read_text())
    for key in ("backend", "status", "cost", "z", "sigma", "u", "T", "solve_ms", "lower_bound"):
        assert key in sol
    assert sol["status"] == "optimal" and sol["lower_bound"] is None
    assert np.shape(sol["u"]) == (4, 2)


def test_solve_relaxation_reports_lower_bound(instances, tmp_path):
    inst = _write(tmp_path, instances[1].to_dict())
    out = tmp_path / "sol.json"
    main(
        [
            "solve",
            "--instance",
            str(inst),
            "--backend",
            "mccormick-clarabel",
            "--z-bounds",
            "soft",
            "--json",
            str(out),
        ]
    )
    sol = json.loads(out.read_text())
    assert sol["lower_bound"] is not None and sol["lower_bound"] <= sol["cost"] + 1e-6


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda d: d.pop("z0"), "missing key(s): 'z0'"),
        (lambda d: d.update(z_des=[[0, 0]]), "'z_des' has shape [1, 2]"),
        (lambda d: d.update(beta=[1, float("nan"), 1, 1]), "'beta' contains NaN"),
        (lambda d: d.update(sigma_min=8.0, sigma_max=4.0), "greater than 'sigma_max'"),
    ],
)
def test_solve_malformed_instance_is_one_clear_error(instances, tmp_path, mutate, needle):
    d = instances[0].to_dict()
    mutate(d)
    inst = _write(tmp_path, d)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "footstep_opt.cli",
            "solve",
            "--instance",
            str(inst),
            "--json",
            str(tmp_path / "o.json"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0]
    assert "Traceback" not in proc.stderr


def test_solve_infeasible_instance_reports_status(instances, tmp_path):
    d = instances[0].to_dict()
    d["z0"] = [2.0, 1.5]
    inst = _write(tmp_path, d)
    out = tmp_path / "sol.json"
    assert main(["solve", "--instance", str(inst), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["status"] == "infeasible"


def _uncertified_at_root(tmp_path):
    """An instance whose bnb root node leaves a 0.9% gap (certified in about 500 nodes)."""
    from footstep_opt.experiments.instance_gen import random_instance

    rng = np.random.default_rng(11)
    return _write(tmp_path, [random_instance(rng, 4) for _ in range(20)][19].to_dict())


def test_solve_bnb_time_limit_reports_the_limit_and_the_gap(tmp_path):
    inst = _uncertified_at_root(tmp_path)
    short, full = tmp_path / "short.json", tmp_path / "full.json"
    argv = ["solve", "--instance", str(inst), "--backend", "bnb"]
    assert main([*argv, "--time-limit", "0.001", "--json", str(short)]) == 0
    assert main([*argv, "--json", str(full)]) == 0  # default: until certified (<= 60 s)
    s, f = json.loads(short.read_text()), json.loads(full.read_text())
    assert s["status"] == "time_limit" and s["gap"] > 1e-4
    assert s["lower_bound"] < s["cost"] and np.shape(s["u"]) == (4, 2)
    assert f["status"] == "optimal" and f["gap"] <= 1e-4
    assert f["cost"] <= s["cost"] * (1 + 1e-9)


@pytest.mark.parametrize(
    "value, needle",
    [
        ("0", "positive finite"),
        ("-2", "positive finite"),
        ("nan", "positive finite"),
        ("inf", "positive finite"),
        ("soon", "invalid float value"),
    ],
)
def test_solve_time_limit_is_validated(instances, tmp_path, capsys, value, needle):
    inst = _write(tmp_path, instances[0].to_dict())
    argv = ["solve", "--instance", str(inst), "--backend", "bnb", "--json", "-"]
    assert main([*argv, "--time-limit", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--time-limit" in err[0] and needle in err[0], err


def test_solve_time_limit_is_refused_for_a_local_backend(instances, tmp_path, capsys):
    inst = _write(tmp_path, instances[0].to_dict())
    argv = ["solve", "--instance", str(inst), "--backend", "ipopt", "--json", "-"]
    assert main([*argv, "--time-limit", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --time-limit:") and "'ipopt' takes no time limit" in err


def test_unknown_backend_is_a_user_error(instances, tmp_path, capsys):
    inst = _write(tmp_path, instances[0].to_dict())
    assert main(["solve", "--instance", str(inst), "--backend", "cplex", "--json", "-"]) == 2
    assert "unknown backend 'cplex'" in capsys.readouterr().err


def test_bench_lists_all_six_backends(tmp_path):
    assert (
        main(["bench", "--instances", "4", "--seed", "1", "--no-scaling", "--out", str(tmp_path)])
        == 0
    )
    doc = json.loads((tmp_path / "bench.json").read_text())
    assert doc["instances"] == 4
    for name in (
        "ipopt",
        "sqp-osqp",
        "sqp-clarabel",
        "mccormick-osqp",
        "mccormick-clarabel",
        "fixed-timing-osqp",
    ):
        e = doc["backends"][name]
        assert {"median_ms", "p99_ms", "solved", "cost_gap_vs_ipopt", "u1_dev_vs_ipopt_m"} <= set(e)
        # solved is a fraction of the 4 instances, and the statuses add up to it
        st = e["statuses"]
        assert sum(st.values()) == 4 and e["solved"] == st["optimal"] / 4
        assert 0.0 < e["median_ms"] <= e["p99_ms"]
    B = doc["backends"]
    assert B["ipopt"]["solved"] == 1.0
    assert B["ipopt"]["cost_gap_vs_ipopt"] == {"median": 0.0, "max": 0.0}
    for name in ("sqp-osqp", "sqp-clarabel"):  # converged SQP reaches IPOPT's optimum
        assert B[name]["solved"] == 1.0
        assert abs(B[name]["cost_gap_vs_ipopt"]["max"]) < 1e-4
        assert B[name]["u1_dev_vs_ipopt_m"]["max"] < 1e-4
    for name in ("mccormick-osqp", "mccormick-clarabel"):  # relaxations: bound below
        assert B[name]["lower_bound_excess_vs_ipopt"]["max"] <= 1e-9
        assert B[name]["cost_gap_vs_ipopt"]["median"] > 0  # their plan is not optimal
    ft = B["fixed-timing-osqp"]  # a restriction: never cheaper than the NLP optimum
    assert ft["solved"] > 0 and ft["cost_gap_vs_ipopt"]["median"] >= -1e-6


@pytest.mark.closed_loop
def test_run_rom_writes_summary_and_steps(tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--sim",
                "rom",
                "--profile",
                "II",
                "--seed",
                "2",
                "--steps",
                "6",
                "--planner",
                "mpc",
                "--backend",
                "sqp-osqp",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["steps_total"] == 6 and s["backend"] == "sqp-osqp"
    header = (out / "steps.csv").read_text().splitlines()[0]
    assert header == (
        "step,stone_x,stone_y,touchdown_x,touchdown_y,planned_x,planned_y,"
        "planned_T,actual_T,z0_x,z0_y,err_m,failed,model_res_x,model_res_y"
    )


def test_run_bad_profile_file_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / "p.toml"
    bad.write_text('name = "x"\nL = [0.3, 0.3]\nW = [0.1]\n')
    assert main(["run", "--profile", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")


def test_run_bad_option_is_a_user_error(tmp_path, capsys):
    assert main(["run", "--z-target", "later", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.startswith("error: z-target: ")


@pytest.mark.closed_loop
def test_compare_on_the_rom(tmp_path):
    out = tmp_path / "cmp"
    assert (
        main(
            [
                "compare",
                "--sim",
                "rom",
                "--profile",
                "I",
                "--L",
                "0.2",
                "--W",
                "-0.15",
                "--steps",
                "5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    table = (out / "compare.md").read_text()
    assert "ALIP-MPC" in table and "ALIP-QP" in table
    assert (out / "footprints.png").stat().st_size > 10_000
    assert (out / "mpc" / "summary.json").exists() and (out / "qp" / "steps.csv").exists()


def test_run_bad_ankle_value_is_a_user_error(tmp_path, capsys):
    assert main(["run", "--ankle", "maybe", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--ankle" in err[0]


@pytest.mark.closed_loop
def test_run_qp_solver_puts_the_backend_on_that_solver(tmp_path):
    """``--backend sqp-osqp --qp-solver daqp`` runs (and records) ``sqp-daqp``."""
    out = tmp_path / "run"
    argv = ["run", "--sim", "rom", "--profile", "II", "--steps", "3", "--backend", "sqp-osqp"]
    assert main([*argv, "--qp-solver", "daqp", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["backend"] == "sqp-daqp"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--backend", "ipopt", "--qp-solver", "daqp"], "'ipopt' solves no QP"),
        (["run", "--planner", "qp", "--qp-solver", "daqp"], "applies to --planner mpc"),
        (["sweep", "--backend", "sqp-osqp", "--qp-solver", "cplex"], "unknown QP solver"),
    ],
)
def test_qp_solver_errors_are_one_line(tmp_path, capsys, argv, needle):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --qp-solver: ") and needle in err[0]


@pytest.mark.closed_loop
def test_sweep_takes_a_list_of_step_weight_bases(tmp_path):
    """``--beta-base 0.5,10`` on ``sweep``: one group per base, each recorded in the rows."""
    out = tmp_path / "sw"
    argv = ["sweep", "--sim", "rom", "--profile", "II", "--seeds", "0:1", "--steps", "3"]
    assert main([*argv, "--beta-base", "0.5,10", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert sorted(float(r["beta_base"]) for r in rows) == [0.5, 10.0]
    groups = json.loads((out / "aggregate.json").read_text())["groups"]
    assert sorted(g["options"] for g in groups) == ["beta_base=0.5", "beta_base=10.0"]


@pytest.mark.parametrize("bad", ["0.5,abc", "0,1", "nan", ","])
def test_a_bad_step_weight_base_list_is_one_error(tmp_path, capsys, bad):
    argv = ["sweep", "--sim", "rom", "--profile", "II", "--seeds", "0:1", "--steps", "2"]
    assert main([*argv, "--beta-base", bad, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "beta-base" in err[0]


def test_run_and_sweep_read_the_model_file_and_the_pushes_once(tmp_path, monkeypatch):
    """The command line checks and builds an episode once (``prepare``): ``run`` reads
    ``--model`` and parses ``--pushes`` once, a sweep reads the model once for all its
    episodes."""
    import footstep_opt.experiments.spec as spec_mod
    import footstep_opt.sim.calibration as calibration

    calls = {"model": 0, "pushes": 0}
    load_model, parse_pushes = calibration.load_model, spec_mod.parse_pushes

    def counted_model(path=None):
        calls["model"] += 1
        return load_model(path)

    def counted_pushes(text):
        calls["pushes"] += 1
        return parse_pushes(text)

    monkeypatch.setattr(calibration, "load_model", counted_model)
    monkeypatch.setattr(spec_mod, "parse_pushes", counted_pushes)
    model = str(calibration.MODEL_TOML)
    common = ["--sim", "rom", "--profile", "flat", "--steps", "2", "--model", model]
    argv = ["run", *common, "--pushes", "random:1:10:10", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    assert calls == {"model": 1, "pushes": 1}
    calls.update(model=0, pushes=0)
    argv = ["sweep", *common, "--seeds", "0:2", "--backend", "sqp-osqp,ipopt"]
    assert main([*argv, "--out", str(tmp_path / "s")]) == 0
    assert calls["model"] == 1
    with open(tmp_path / "s" / "episodes.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4
