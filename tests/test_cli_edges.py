"""The command line at its edges: output paths checked before any work, folders holding
files this tool did not write refused untouched, size limits, failed planner calls and
errored episodes named, an unreachable scheduler and a bad GL backend as one error line,
``--version``, defaults and help in ``--help``, rounded output, ``plot`` of a sweep."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import footstep_opt
from footstep_opt import limits
from footstep_opt.cli import build_parser, main
from footstep_opt.experiments.instance_gen import random_instance

ROOT = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^error: [^\n]+$")


class Computed(Exception):
    """Raised by a patched compute function: the command did work it should not have."""


def _one_error(capsys, argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and LINE.match(lines[0]), (argv, err)
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Every command's computation raises :class:`Computed`."""

    def boom(*a, **k):
        raise Computed

    import footstep_opt.analysis.viability as via
    import footstep_opt.experiments.bench as bench
    import footstep_opt.experiments.certify as cert
    import footstep_opt.experiments.spec as spec
    import footstep_opt.experiments.sweep as sweep
    import footstep_opt.solvers as solvers

    for mod, name in [(spec, "run_episode"), (sweep, "run_sweep"), (bench, "run_bench"),
                      (cert, "run_certify"), (via, "run_viability"),
                      (solvers, "make_backend")]:  # fmt: skip
        monkeypatch.setattr(mod, name, boom)


@pytest.fixture(scope="module")
def instance_file(tmp_path_factory) -> Path:
    import numpy as np

    p = tmp_path_factory.mktemp("inst") / "inst.json"
    p.write_text(json.dumps(random_instance(np.random.default_rng(0), 4).to_dict()))
    return p


def _commands(out: str, instance: Path) -> dict[str, list[str]]:
    return {
        "run": ["run", "--sim", "rom", "--steps", "1", "--out", out],
        "sweep": ["sweep", "--sim", "rom", "--steps", "1", "--seeds", "0:1", "--out", out],
        "bench": ["bench", "--instances", "1", "--no-scaling", "--out", out],
        "certify": ["certify", "--instances", "1", "--scip-instances", "0", "--out", out],
        "viability": ["viability", "--seeds", "0:1", "--out", out],
        "compare": ["compare", "--sim", "rom", "--steps", "1", "--out", out],
        "solve": ["solve", "--instance", str(instance), "--json", out],
    }


COMMANDS = ["run", "sweep", "bench", "certify", "viability", "compare", "solve"]


# --------------------------------------------------------------------------------------
# --out before any work
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("cmd", COMMANDS)
def test_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys, no_work, cmd,
                                                       instance_file):  # fmt: skip
    f = tmp_path / "taken"
    f.write_text("mine\n")
    target = str(f / "sub.json") if cmd == "solve" else str(f)
    line = _one_error(capsys, _commands(target, instance_file)[cmd])
    assert "taken" in line and "file" in line
    assert f.read_text() == "mine\n"


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_read_only_folder_is_refused_before_any_work(capsys, no_work, cmd, instance_file):
    ro = Path("/sys/kernel")
    if not ro.is_dir() or os.access(ro, os.W_OK) and _can_write(ro):
        pytest.skip("no read-only folder on this machine")
    target = str(ro / "out.json") if cmd == "solve" else str(ro)
    line = _one_error(capsys, _commands(target, instance_file)[cmd])
    assert "cannot be written" in line


def _can_write(d: Path) -> bool:
    try:
        (d / ".probe").write_text("")
    except OSError:
        return False
    (d / ".probe").unlink()
    return True


def test_solve_json_that_is_a_folder_is_refused(tmp_path, capsys, no_work, instance_file):
    line = _one_error(capsys, ["solve", "--instance", str(instance_file), "--json", str(tmp_path)])
    assert "folder" in line


# --------------------------------------------------------------------------------------
# Files this tool did not write
# --------------------------------------------------------------------------------------

FOREIGN = {
    "sweep": ("episodes.csv", "a,b\n1,2\n"),
    "run": ("summary.json", '{"mine": 1}\n'),
    "bench": ("bench.json", "[1, 2, 3]\n"),
    "certify": ("certify.txt", "my notes\n"),
    "viability": ("viability.csv", "x,y\n"),
    "compare": ("compare.md", "# my notes\n"),
}


@pytest.mark.parametrize("cmd", list(FOREIGN))
def test_a_file_this_tool_did_not_write_is_refused_and_left_untouched(
    tmp_path, capsys, no_work, cmd, instance_file
):
    out = tmp_path / "o"
    out.mkdir()
    name, text = FOREIGN[cmd]
    (out / name).write_text(text)
    (out / "notes.txt").write_text("keep\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    line = _one_error(capsys, _commands(str(out), instance_file)[cmd])
    assert name in line and "did not write" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_foreign_solution_file_is_left_untouched(tmp_path, capsys, no_work, instance_file):
    f = tmp_path / "out.json"
    f.write_text('{"a": 1}')
    line = _one_error(capsys, ["solve", "--instance", str(instance_file), "--json", str(f)])
    assert "did not write" in line and f.read_text() == '{"a": 1}'


def test_a_sweep_folder_this_tool_wrote_resumes(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["sweep", "--sim", "rom", "--profile", "III", "--steps", "1", "--out", str(out)]
    assert main([*argv, "--seeds", "0:1"]) == 0
    (out / "notes.txt").write_text("keep\n")  # another file: never read, never touched
    capsys.readouterr()
    assert main([*argv, "--seeds", "0:2"]) == 0
    assert "resuming: 1 of 2" in capsys.readouterr().err
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 3 and (out / "notes.txt").read_text() == "keep\n"


def test_a_run_folder_this_tool_wrote_is_run_again(tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", "--sim", "rom", "--profile", "III", "--steps", "1", "--plots", "--out", str(out)]
    assert main(argv) == 0
    assert main(argv) == 0  # its summary, steps, trace and figures are recognised


# --------------------------------------------------------------------------------------
# Size limits
# --------------------------------------------------------------------------------------


def _profile(tmp_path: Path, **extra) -> Path:
    p = tmp_path / "p.toml"
    body = {"name": '"mine"', "L": "[0.3, 0.35, 0.3]", "W": "[0.0, 0.0, 0.0]", **extra}
    p.write_text("".join(f"{k} = {v}\n" for k, v in body.items()))
    return p


@pytest.mark.parametrize(
    ("argv", "limit"),
    [
        (["run", "--horizon", "100000"], f"1..{limits.MAX_HORIZON}"),
        (["run", "--horizon", "32"], f"1..{limits.MAX_HORIZON}"),
        (["sweep", "--horizon", "4,64", "--seeds", "0:1"], f"1..{limits.MAX_HORIZON}"),
        (["run", "--steps", "100000000"], f"1..{limits.MAX_STONES}"),
        (["run", "--seed", str(2**40)], str(limits.MAX_SEED)),
        (["sweep", "--seeds", "0:1000000000000"], str(limits.MAX_SEEDS)),
        (["sweep", "--seeds=-3:2"], str(limits.MAX_SEED)),
        (["sweep", "--workers", "100000", "--seeds", "0:1"], str(limits.MAX_WORKERS)),
        (["viability", "--seeds", "0:10000000"], str(limits.MAX_SEEDS)),
        (["run", "--pushes", "random:100000:1:2"], str(limits.MAX_PUSHES)),
        (["bench", "--instances", "10000000"], str(limits.MAX_INSTANCES)),
        (["bench", "--horizon", "1000"], str(limits.MAX_HORIZON)),
        (["bench", "--scaling-instances", "10000000"], str(limits.MAX_INSTANCES)),
        (["certify", "--instances", "10000000"], str(limits.MAX_INSTANCES)),
        (["certify", "--time-limit", "1e9"], f"{limits.MAX_TIME_LIMIT_S:g}"),
        (["certify", "--episodes", "II:0:100000000"], str(limits.MAX_SEEDS)),
        (["calibrate", "--walks", "100000"], str(limits.MAX_CALIBRATE_WALKS)),
    ],
)  # fmt: skip
def test_size_limits_are_one_error_line_naming_the_limit(tmp_path, capsys, no_work, argv, limit):
    line = _one_error(capsys, [*argv, "--out", str(tmp_path / "o")])
    assert limit in line, line


@pytest.mark.parametrize(
    ("extra", "limit"),
    [
        ({"approach_steps": "100000000"}, f"0..{limits.MAX_APPROACH_STEPS}"),
        ({"L": "[" + ", ".join(["0.3"] * 1001) + "]", "W": "[" + ", ".join(["0.0"] * 1001) + "]"},
         str(limits.MAX_STONES)),
    ],
)  # fmt: skip
def test_profile_sizes_are_limited(tmp_path, capsys, no_work, extra, limit):
    prof = _profile(tmp_path, **extra)
    line = _one_error(capsys, ["run", "--profile", str(prof), "--out", str(tmp_path / "o")])
    assert limit in line and str(prof) in line


def test_a_profile_with_too_many_pushes_is_refused(tmp_path, capsys, no_work):
    prof = _profile(tmp_path)
    push = "[[push]]\nstep = 1\nforce = [1.0, 0.0]\n"
    prof.write_text(prof.read_text() + push * (limits.MAX_PUSHES + 1))
    line = _one_error(capsys, ["run", "--profile", str(prof), "--out", str(tmp_path / "o")])
    assert f"at most {limits.MAX_PUSHES} pushes" in line


def test_an_instance_beyond_the_horizon_limit_is_refused(tmp_path, capsys, no_work):
    import numpy as np

    n = limits.MAX_HORIZON + 1
    p = tmp_path / "big.json"
    p.write_text(json.dumps(random_instance(np.random.default_rng(0), n).to_dict()))
    line = _one_error(capsys, ["solve", "--instance", str(p), "--json", str(tmp_path / "o.json")])
    assert f"at most {limits.MAX_HORIZON}" in line


def test_the_profile_sizes_are_also_checked_in_the_library():
    from footstep_opt.terrain import ProfileError, build_course

    with pytest.raises(ProfileError, match="approach_steps"):
        build_course("x", [0.3], [0.0], approach_steps=10**8)


SIZE_OPTIONS = [
    ("run", "--horizon", 1, limits.MAX_HORIZON),
    ("run", "--steps", 1, limits.MAX_STONES),
    ("run", "--seed", 0, limits.MAX_SEED),
    ("sweep", "--workers", 1, limits.MAX_WORKERS),
    ("bench", "--instances", 1, limits.MAX_INSTANCES),
    ("bench", "--horizon", 1, limits.MAX_HORIZON),
    ("certify", "--scip-instances", 0, limits.MAX_INSTANCES),
    ("certify", "--gurobi-instances", 0, limits.MAX_INSTANCES),
    ("calibrate", "--rounds", 1, limits.MAX_CALIBRATE_WALKS),
    ("tune", "--confirm", 1, limits.MAX_CONFIRM),
]


@settings(max_examples=150, deadline=None, database=None)
@given(
    case=st.sampled_from(SIZE_OPTIONS),
    beyond=st.one_of(st.integers(1, 10**3), st.integers(10**3, 10**30)),
    below=st.booleans(),
)
def test_fuzz_size_options_beyond_their_limits_are_refused(case, beyond, below):
    """Any value past either end of a size option's range is one error line naming the
    range, before any work (and before ``--out`` is looked at: it does not exist)."""
    import contextlib
    import io

    cmd, opt, lo, hi = case
    v = lo - beyond if below else hi + beyond
    argv = [cmd, opt, str(v), "--out", "/nonexistent-footstep-opt/x"]
    if cmd == "sweep":
        argv += ["--seeds", "0:1"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    lines = err.getvalue().strip().splitlines()
    assert code == 2 and len(lines) == 1 and LINE.match(lines[0]), (argv, err.getvalue())
    assert str(hi) in lines[0] or f"{hi:g}" in lines[0], lines[0]


@settings(max_examples=100, deadline=None, database=None)
@given(
    a=st.integers(-(10**15), 10**15),
    n=st.one_of(st.integers(-5, 10), st.integers(limits.MAX_SEEDS - 2, 10**15)),
)
def test_fuzz_seed_ranges(a, n):
    """``A:B`` is accepted exactly when it selects 1..MAX_SEEDS seeds in 0..MAX_SEED; the
    refusal names the limit and never builds the list."""
    from footstep_opt.experiments.sweep import parse_seeds

    b = a + n
    ok = 1 <= n <= limits.MAX_SEEDS and a >= 0 and b - 1 <= limits.MAX_SEED
    if ok:
        assert len(parse_seeds(f"{a}:{b}")) == n
    else:
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(f"{a}:{b}")


@settings(max_examples=60, deadline=None, database=None)
@given(k=st.one_of(st.integers(-10, -1), st.integers(limits.MAX_APPROACH_STEPS + 1, 10**12)))
def test_fuzz_approach_steps(k):
    from footstep_opt.terrain import ProfileError, build_course

    with pytest.raises(ProfileError, match=rf"0\.\.{limits.MAX_APPROACH_STEPS}"):
        build_course("x", [0.3], [0.0], approach_steps=k)


# --------------------------------------------------------------------------------------
# Failed planner calls, errored episodes
# --------------------------------------------------------------------------------------


@pytest.fixture
def failing_planner(monkeypatch):
    """Every MPC plan fails (the backend raises)."""
    from footstep_opt import planner as pl

    def fail(self, inp):
        raise RuntimeError("solver broke")

    monkeypatch.setattr(pl.MPCPlanner, "plan", fail)


def test_failed_planner_calls_are_in_the_summary_line(tmp_path, capsys, failing_planner):
    main(["run", "--sim", "rom", "--profile", "III", "--steps", "2", "--out", str(tmp_path)])
    line = capsys.readouterr().out.splitlines()[0]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["solver_failures"] > 0
    assert "every planner call failed" in line and f"{s['solver_failures']}/" in line, line


def test_failed_planner_calls_are_in_the_sweep_table():
    from footstep_opt.experiments.sweep import format_aggregate

    g = {"planner": "mpc", "backend": "ipopt", "profile": "II", "horizon": 32,
         "options": "default", "episodes": 2, "completed": 2, "success_rate": 1.0,
         "success_ci95": [0.34, 1.0], "rmse_median_m": 0.04, "rmse_iqr_m": [0.03, 0.05],
         "solve_ms_median": 57.135766499413876, "solve_ms_p99": 86.6, "solver_failures": 51,
         "failure_step": None, "errors": 1}  # fmt: skip
    header, _, row = format_aggregate({"groups": [g]}).splitlines()
    cells = dict(zip(header.strip("|").split("|"), row.strip("|").split("|"), strict=True))
    cells = {k.strip(): v.strip() for k, v in cells.items()}
    assert cells["solver failures"] == "51" and cells["errors"] == "1"
    assert cells["solve median (ms)"] == "57.14"


def test_a_sweep_with_errored_episodes_says_so_and_exits_non_zero(tmp_path, capsys, monkeypatch):
    import footstep_opt.experiments.sweep as sweep

    real = sweep.run_episode

    def flaky(episode, *a, **k):
        if episode.spec.seed == 1:
            raise RuntimeError("profile not found on the worker")
        return real(episode, *a, **k)

    monkeypatch.setattr(sweep, "run_episode", flaky)
    argv = ["sweep", "--sim", "rom", "--profile", "III", "--steps", "1", "--seeds", "0:2"]
    code = main([*argv, "--out", str(tmp_path)])
    cap = capsys.readouterr()
    assert code == 1
    assert "1 of 2 episodes raised an error" in cap.err
    row = [r for r in cap.out.splitlines() if r.startswith("| mpc")][0]
    assert row.rstrip().endswith("| 1 |")  # the errors column


# --------------------------------------------------------------------------------------
# Engines and GL
# --------------------------------------------------------------------------------------


def test_an_unreachable_scheduler_is_one_error_line(tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    argv = ["sweep", "--sim", "rom", "--steps", "1", "--seeds", "0:1", "--engine", "dask",
            "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "d")]  # fmt: skip
    line = _one_error(capsys, argv)
    assert "--scheduler" in line and "127.0.0.1:1" in line


def test_a_bad_mujoco_gl_is_one_error_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "bogus"}
    argv = ["run", "--sim", "mujoco", "--steps", "1", "--out", str(tmp_path / "m")]
    p = subprocess.run([sys.executable, "-m", "footstep_opt.cli", *argv], env=env,
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert lines[0].startswith("error: MUJOCO_GL=bogus") and not (tmp_path / "m").exists()


# --------------------------------------------------------------------------------------
# --version, --help, backends, rounding, plot of a sweep
# --------------------------------------------------------------------------------------


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"footstep-opt {footstep_opt.__version__}"


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("name", list(_subparsers()))
def test_every_option_has_help_and_shows_its_default(name):
    sp = _subparsers()[name]
    text = re.sub(r"\s+", " ", sp.format_help())
    for a in sp._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        assert a.help, f"{name} {a.option_strings or a.dest}: no help text"
        if a.option_strings and a.nargs != 0 and not a.required:
            helped = sp._get_formatter()._get_help_string(a)
            assert "default" in helped.lower(), f"{name} {a.option_strings[0]}: no default"
    if any(
        a.default not in (None, False) for a in sp._actions if a.option_strings[1:2] != ["--help"]
    ):
        assert "(default: " in text


def test_backend_help_lists_every_registered_backend():
    from footstep_opt.solvers.names import backend_patterns

    for name in ("solve", "run", "sweep"):
        sp = _subparsers()[name]
        (a,) = [a for a in sp._actions if "--backend" in a.option_strings]
        missing = [b for b in backend_patterns() if b != "alip-qp" and b not in a.help]
        assert not missing, (name, missing)


def test_certify_report_rounds_its_figures():
    from footstep_opt.experiments.certify import format_report

    doc = {"instances": 3, "seed": 1, "horizon": 4, "z_bounds": "hard", "stones": "paper",
           "infeasible": 0, "bnb_time_limit_s": 1.0, "ipopt_median_ms": 4.435053999941374,
           "global": {"certified": 1.0, "time_limit": 0, "node_limit": 0, "median_ms": 6.1234567,
                      "p99_ms": 7.2, "nodes_median": 1.0},
           "local": {}, "relaxations": {},
           "gap_histogram": {"edges": [0.0, 1.0], "counts": {}}}  # fmt: skip
    text = format_report(doc)
    assert "ipopt median 4.44 ms" in text
    assert not re.search(r"\d\.\d{5,}", text), text


def test_plot_of_a_sweep_folder(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["sweep", "--sim", "rom", "--profile", "III", "--steps", "1", "--seeds", "0:2"]
    assert main([*argv, "--horizon", "2,4", "--out", str(out)]) == 0
    assert main(["plot", str(out), "--out", str(tmp_path / "fig")]) == 0
    names = {p.name for p in (tmp_path / "fig").iterdir()}
    assert {"success.png", "success.pdf", "rmse.png", "rmse.pdf"} <= names
    (out / "aggregate.json").unlink()  # an interrupted sweep: from its episodes.csv
    assert main(["plot", str(out), "--out", str(tmp_path / "fig2")]) == 0
    assert (tmp_path / "fig2" / "success.png").exists()
    capsys.readouterr()
    line = _one_error(capsys, ["plot", str(tmp_path / "nothing"), "--out", str(tmp_path / "f")])
    assert "neither a run folder" in line


@pytest.mark.parametrize("where", ["--out", "--profile", "--model"])
def test_a_name_longer_than_the_file_system_allows_is_one_error_line(tmp_path, capsys, where):
    """Found by ``footstep_studies.hostile_inputs``: a traceback (ENAMETOOLONG) before."""
    long = str(tmp_path / ("x" * 300))
    argv = {"--out": ["run", "--out", long],
            "--profile": ["run", "--profile", "I" * 300, "--out", str(tmp_path / "o")],
            "--model": ["run", "--model", long, "--out", str(tmp_path / "o")]}[where]  # fmt: skip
    _one_error(capsys, argv)


def test_an_option_given_as_a_bare_double_dash_is_one_error_line(tmp_path, capsys):
    """Found by ``footstep_studies.hostile_inputs``: argparse reads ``--beta-base=--`` as an
    empty list, which reached the planner (a TypeError) before."""
    line = _one_error(capsys, ["run", "--beta-base=--", "--out", str(tmp_path / "o")])
    assert "--beta-base" in line


def test_run_sweep_itself_refuses_a_foreign_episodes_csv(tmp_path):
    """The library's :func:`run_sweep` (not only the command line) leaves a foreign
    ``episodes.csv`` as it was (it rewrote its header and emptied its rows before)."""
    from footstep_opt.experiments.spec import EpisodeSpec, prepare
    from footstep_opt.experiments.sweep import ForeignOutput, run_sweep

    (tmp_path / "episodes.csv").write_text("a,b\n1,2\n")
    ep = prepare(EpisodeSpec(profile="III", steps=1))
    with pytest.raises(ForeignOutput, match="not written by footstep-opt"):
        run_sweep([ep], tmp_path, progress=False)
    assert (tmp_path / "episodes.csv").read_text() == "a,b\n1,2\n"
    assert not (tmp_path / ".sweep.lock").exists()


@pytest.mark.parametrize("cmd", ["run", "solve"])
def test_a_partition_count_past_its_limit_is_one_error_line(tmp_path, capsys, cmd,
                                                             instance_file):  # fmt: skip
    """Found by ``footstep_studies.hostile_inputs``: ``mccormick-pw999999999-osqp`` ran past
    30 s (a billion partitions per sigma) before."""
    name = "mccormick-pw999999999-osqp"
    argv = {"run": ["run", "--backend", name, "--out", str(tmp_path / "o")],
            "solve": ["solve", "--instance", str(instance_file), "--backend", name,
                      "--json", str(tmp_path / "o.json")]}[cmd]  # fmt: skip
    line = _one_error(capsys, argv)
    assert f"1..{limits.MAX_PARTITIONS}" in line
