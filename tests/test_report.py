"""``footstep-opt report`` (a study list run as sweeps, its tables) and ``compare-runs``."""

from __future__ import annotations

import csv
import json
import re
import shlex
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from footstep_opt.cli import main
from footstep_opt.cli.episodes import sweep_specs
from footstep_opt.cli.report import command_flags, dry_run, parse_command
from footstep_opt.experiments.episode_table import row_provenance
from footstep_opt.experiments.report import (
    MARKERS,
    Study,
    StudyError,
    load_studies,
    machine_lines,
    section,
)
from footstep_opt.experiments.sweep import aggregate, read_rows

ROOT = Path(__file__).resolve().parent.parent

TINY = """
[[study]]
name = "rom_tiny"
title = "ROM, two seeds"
sim = "rom"
profile = "II"
planner = ["mpc", "qp"]
backend = "sqp-osqp"
seeds = "0:2"
headline = true
quick = true

[[study]]
name = "rom_slow"
title = "ROM, not quick"
sim = "rom"
profile = "III"
planner = "mpc"
backend = "sqp-osqp"
seeds = "0:50"
quick = false
"""

DOC = "# Results\n\nhand-written intro.\n\n{start}\n\nold tables\n\n{end}\n\nhand-written outro.\n"


def _without_unknown_options(study: Study) -> Study:
    """``study`` without the keys its command has no option for (none, as long as the list
    and the commands agree: the test then checks every key)."""
    flags = command_flags(study.kind)
    keep = {k: v for k, v in study.options.items() if "--" + k.replace("_", "-") in flags}
    return replace(study, options=keep)


def test_the_shipped_study_list_maps_to_valid_commands(monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # a study's profile file is a path from the repository root
    studies = load_studies()
    names = {s.name for s in studies}
    assert {"mj_headline", "mj_profile_I", "mj_push", "mj_compare", "rom_headline"} <= names
    by = {s.name: s for s in studies}
    assert by["mj_push"].options["trials"] == 10 and by["mj_push"].options["ankle"] == ["off", "on"]
    assert by["rom_headline"].options["seeds"] == "0:200"
    assert {s.kind for s in studies} == {"sweep", "bench", "certify", "viability", "recover"}
    quick = [s.name for s in studies if s.quick]
    assert quick[:2] == ["mj_headline", "rom_headline"]
    assert {"bench", "certify", "viability_II"} <= set(quick)
    mujoco = [s for s in studies if s.kind == "sweep" and s.options["sim"] == "mujoco"]
    assert [s.name for s in mujoco if s.quick] == ["mj_headline"]
    for s in studies:
        assert _without_unknown_options(s).options == s.options, s.name
        work = dry_run(s, "runs/report", quick=True)  # every episode built (courses, options)
        assert work, s.name
        if s.kind == "sweep":
            assert {e.spec.sim for e in work} == {s.options["sim"]}
            # the full command: parsed and expanded by the sweep (its episodes are those of
            # the quick one on more seeds)
            assert len(sweep_specs(parse_command(s, "runs/report", quick=False))) >= len(work)
        else:
            assert dry_run(s, "runs/report", quick=False), s.name
    full = dry_run(by["mj_headline"], "runs/report")
    assert len(full) == 3 * 2 * 20  # profiles x planners x seeds
    assert len(dry_run(by["mj_headline"], "runs/report", quick=True)) == 3 * 2
    assert by["rom_bnb"].max_workers == 1 and by["mj_bnb"].max_workers == 1
    assert len(dry_run(by["viability_II"], "runs/report")) == 50
    assert by["certify_loop"].command("OUT") == (
        "footstep-opt certify --episodes II:0:2 --time-limit 0.04 --scip-instances 0 "
        "--out OUT/certify_loop"
    )


def test_the_shipped_mujoco_studies_of_the_hand_written_tables_exist() -> None:
    by = {s.name: s for s in load_studies()}
    for L in ("0.2", "0.3", "0.4", "0.5"):
        s = by[f"mj_flat_L{L}"]
        assert s.options["profile"] == "flat" and s.options["L"] == float(L) and not s.quick
    assert by["mj_pushes"].command("O") == (
        "footstep-opt sweep --sim mujoco --profile II --planner mpc,qp --backend ipopt "
        "--seeds 0:20 --pushes random:2:25:100 --ankle off,on --out O/mj_pushes"
    )
    assert by["mj_backends"].options["ankle"] == ["off", "on"]
    assert by["mj_bnb"].options["backend"] == "bnb"


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("report")
    (base / "studies.toml").write_text(TINY)
    for name, tag in (("docs/results.md", "results"), ("README.md", "headline")):
        start, end = MARKERS[tag]
        (base / name).parent.mkdir(parents=True, exist_ok=True)
        (base / name).write_text(DOC.format(start=start, end=end))
    rc = main(
        ["report", "--studies", str(base / "studies.toml"), "--quick", "--write-docs"]
        + ["--root", str(base), "--out", str(base / "out")]
    )
    assert rc == 0
    return base


def test_report_writes_tables_with_commands_intervals_and_the_machine(tiny_report: Path) -> None:
    text = (tiny_report / "out" / "results.md").read_text()
    out = tiny_report / "out"
    assert "Command: `footstep-opt sweep --sim rom --profile II --planner mpc,qp " in text
    assert f"--backend sqp-osqp --seeds 0:2 --out {out}/rom_tiny`" in text
    mpc = r"\| mpc \| sqp-osqp \| II \| 4 \| default \| 2/2 \| \[0\.34, 1\.00\] \|"
    assert re.search(mpc, text)
    assert re.search(r"\| qp \| alip-qp \| II \| 1 \| .* \| 0/2 \| \[0\.00, 0\.66\] \|", text)
    assert "RMSE IQR (m)" in text
    assert re.search(r"^Machine: .*; \w+ [\d.]+, core type \w+; footstep_opt ", text, re.M)
    assert "ROM, not quick" in text and "Not run by this report" in text
    assert not (out / "rom_slow").exists()
    headline = (out / "headline.md").read_text()
    assert "ROM, two seeds" in headline and "ROM, not quick" not in headline
    agg = json.loads((out / "rom_tiny" / "aggregate.json").read_text())
    assert agg["provenance"]["blas"]["architecture"]
    assert agg["provenance"]["cpu_model"]


def test_write_docs_keeps_the_text_outside_the_markers(tiny_report: Path) -> None:
    for name, tag in (("docs/results.md", "results"), ("README.md", "headline")):
        text = (tiny_report / name).read_text()
        assert text.startswith("# Results\n\nhand-written intro.\n\n")
        assert text.endswith("\n\nhand-written outro.\n")
        assert "old tables" not in text
        assert "ROM, two seeds" in section(text, tag)
    assert "ROM, not quick" not in section((tiny_report / "README.md").read_text(), "headline")


def test_write_docs_without_markers_is_refused_before_running(tmp_path: Path, capsys) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "results.md").write_text("# Results\n")
    (tmp_path / "README.md").write_text("# x\n")
    (tmp_path / "studies.toml").write_text(TINY)
    argv = ["report", "--studies", str(tmp_path / "studies.toml"), "--quick", "--write-docs"]
    assert main(argv + ["--root", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "no <!-- report:results --> ... <!-- /report:results --> section" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "out").exists()


def test_a_resumed_report_runs_nothing_again(tiny_report: Path, capsys) -> None:
    rc = main(
        ["report", "--studies", str(tiny_report / "studies.toml"), "--only", "rom_tiny"]
        + ["--out", str(tiny_report / "out")]
    )
    assert rc == 0
    assert "resuming: 4 of 4 episodes already done" in capsys.readouterr().err


def test_compare_runs_agrees_with_a_copy(tiny_report: Path, tmp_path: Path, capsys) -> None:
    a = tiny_report / "out"
    b = tmp_path / "b"
    shutil.copytree(a, b)
    assert main(["compare-runs", str(a), str(b), "--out", str(tmp_path / "cmp.md")]) == 0
    text = (tmp_path / "cmp.md").read_text()
    assert "All groups agree." in text and "**differ**" not in text
    assert "| rom_tiny | mpc | sqp-osqp | II | 4 | default | 2/2 [0.34, 1.00] |" in text
    # a single sweep folder compares the same way
    assert main(["compare-runs", str(a / "rom_tiny"), str(b / "rom_tiny")]) == 0


def test_compare_runs_names_the_differing_group_and_episode(
    tiny_report: Path, tmp_path: Path, capsys
) -> None:
    a = tiny_report / "out" / "rom_tiny"
    b = tmp_path / "b"
    shutil.copytree(a, b)
    rows = read_rows(b / "episodes.csv")
    for r in rows:  # the MPC's errors 5 cm larger on every episode
        if r["planner"] == "mpc":
            r["rmse_m"] = repr(float(r["rmse_m"]) + 0.05)
    with (b / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (b / "aggregate.json").write_text(json.dumps(aggregate(rows)))
    capsys.readouterr()
    assert main(["compare-runs", str(a), str(b)]) == 1
    text = capsys.readouterr().out
    bad = [line for line in text.splitlines() if "**differ**" in line]
    assert len(bad) == 1 and "| mpc | sqp-osqp | II |" in bad[0]
    assert "II seed 0: rmse" in bad[0]  # the first differing episode, by spec
    assert "1 of 2 groups differ." in text


def test_compare_runs_refuses_missing_folders(tmp_path: Path, capsys) -> None:
    assert main(["compare-runs", str(tmp_path / "nope"), str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope: no such folder" in err
    assert main(["compare-runs", str(tmp_path), str(tmp_path)]) == 2
    assert "not a sweep" in capsys.readouterr().err


def test_report_refuses_an_unknown_study_name(tmp_path: Path, capsys) -> None:
    assert main(["report", "--only", "mj_headline,nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--only: unknown study 'nope'" in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda t: t.replace('seeds = "0:2"', "seeds = 2"), "seeds"),
        (lambda t: t.replace('sim = "rom"', 'sim = "gazebo"', 1), "sim"),
        (lambda t: t.replace('title = "ROM, two seeds"\n', ""), "title"),
        (lambda t: t.replace("quick = true", 'quick = "yes"'), "quick"),
        (lambda t: t.replace("headline = true", "workers = 2"), "workers"),
        (lambda t: t.replace('name = "rom_slow"', 'name = "rom_tiny"'), "name"),
        (lambda t: t.replace('backend = "sqp-osqp"', "backend = []", 1), "backend"),
        (lambda t: t.replace("[[study]]", "[[study]", 1), "invalid TOML"),
    ],
)
def test_a_malformed_study_list_is_one_error_line_naming_the_field(
    tmp_path: Path, capsys, edit, field: str
) -> None:
    path = tmp_path / "studies.toml"
    path.write_text(edit(TINY))
    with pytest.raises(StudyError, match=re.escape(field)):
        load_studies(path)
    assert main(["report", "--studies", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and field in err


def test_a_study_key_that_is_no_sweep_option_is_refused(tmp_path: Path, capsys) -> None:
    path = tmp_path / "studies.toml"
    path.write_text(TINY.replace("headline = true", "colour = 3"))
    assert main(["report", "--studies", str(path), "--quick", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "rom_tiny: colour: footstep-opt sweep has no option --colour" in err


def _commands(text: str, label: str) -> list[str]:
    """The study commands (sweep, bench, certify, viability, recover) after ``label`` with their
    ``--out`` dropped."""
    out = []
    kinds = "sweep|bench|certify|viability|recover"
    for m in re.finditer(rf"^{label}: `(footstep-opt (?:{kinds}) [^`]*)`", text, re.M):
        argv = shlex.split(m.group(1))
        i = argv.index("--out")
        argv = argv[:i] + argv[i + 2 :]
        if "--from" in argv:  # a recover study: its sweep's folder, under the same --out
            j = argv.index("--from") + 1
            argv[j] = Path(argv[j]).name
        out.append(" ".join(argv))
    return out


def _study_commands(studies: list[Study], quick: bool) -> list[str]:
    return _commands("\n".join(f"Command: `{s.command('OUT', quick)}`" for s in studies), "Command")


@pytest.mark.parametrize(
    ("page", "tag"), [("docs/results.md", "results"), ("README.md", "headline")]
)
def test_the_committed_docs_name_exactly_the_study_lists_commands(page: str, tag: str) -> None:
    text = section((ROOT / page).read_text(), tag)
    assert text is not None, f"{page}: no generated section between {MARKERS[tag]}"
    studies = load_studies()
    if tag == "headline":
        studies = [s for s in studies if s.headline]
    assert _commands(text, "Command") == _study_commands(studies, quick=False)
    head = next(line for line in text.splitlines() if line.startswith("Generated by"))
    quick_run = "--quick" in head
    shown = _commands(text, "Figures from the `--quick` subset")
    if quick_run:
        assert shown == _study_commands([s for s in studies if s.quick], quick=True)
    else:
        assert shown == []


# ---------------------------------------------------------------------------------------
# Studies that are no sweep: bench, certify, viability
# ---------------------------------------------------------------------------------------

KINDS_TOML = """
[[study]]
name = "tiny_bench"
title = "Bench, three instances"
command = "bench"
instances = 3
seed = 7
scaling_instances = 2
qp_solvers = ""

[[study]]
name = "tiny_certify"
title = "Certify, three instances"
command = "certify"
instances = 3
seed = 11
scip_instances = 0

[[study]]
name = "tiny_viability"
title = "Oracle, two seeds"
command = "viability"
profile = "II"
seeds = "0:2"
max_workers = 1

[[study]]
name = "tiny_sweep"
title = "ROM, one seed, two trials"
sim = "rom"
profile = "II"
planner = "mpc"
backend = "sqp-osqp"
seeds = "0:1"
trials = 2

[[study]]
name = "tiny_pushed"
title = "ROM, two seeds, two random pushes"
sim = "rom"
profile = "II"
planner = "mpc"
backend = "sqp-osqp"
seeds = "3:5"
pushes = "random:2:25:100"

[[study]]
name = "tiny_recover"
title = "Recoverability of the pushed states, two seeds"
command = "recover"
from = "tiny_pushed"
"""


def test_each_kind_of_study_parses_and_validates_against_its_command(tmp_path: Path) -> None:
    path = tmp_path / "studies.toml"
    path.write_text(KINDS_TOML)
    by = {s.name: s for s in load_studies(path)}
    assert [s.kind for s in by.values()] == [
        "bench",
        "certify",
        "viability",
        "sweep",
        "sweep",
        "recover",
    ]
    assert by["tiny_recover"].command("O") == (
        "footstep-opt recover --from O/tiny_pushed --out O/tiny_recover"
    )
    assert by["tiny_bench"].command("O") == (
        "footstep-opt bench --instances 3 --seed 7 --scaling-instances 2 --qp-solvers '' "
        "--out O/tiny_bench"
    )
    assert by["tiny_viability"].command("O") == (
        "footstep-opt viability --profile II --seeds 0:2 --out O/tiny_viability"
    )
    assert by["tiny_viability"].workers(2) == 1 and by["tiny_bench"].workers(2) == 2
    assert dry_run(by["tiny_viability"], "O") == [0, 1]
    assert dry_run(by["tiny_bench"], "O")[0].instances == 3
    assert dry_run(by["tiny_certify"], "O")[0].scip_instances == 0
    # the same key is an option of one command and not of another
    bad = replace(by["tiny_viability"], options={**by["tiny_viability"].options, "seed": 3})
    with pytest.raises(StudyError, match="tiny_viability: seed: footstep-opt viability has no"):
        dry_run(bad, "O")


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda t: t.replace('command = "bench"', 'command = "tune"'), "command"),
        (lambda t: t.replace("seed = 7\n", ""), "seed"),
        (lambda t: t.replace("instances = 3\nseed = 11", "seed = 11"), "instances"),
        (lambda t: t.replace('"II"\nseeds = "0:2"', '["II"]\nseeds = "0:2"'), "profile"),
        (lambda t: t.replace('seeds = "0:2"', 'seeds = "2:2"'), "seeds"),
        (lambda t: t.replace("instances = 3\nseed = 7", "instances = 0\nseed = 7"), "instances"),
        (lambda t: t.replace("max_workers = 1", "max_workers = 0"), "max_workers"),
        (lambda t: t.replace("scip_instances = 0", "out = 'x'"), "out"),
        (lambda t: t.replace("max_workers = 1", "workers = 2"), "workers"),
        (lambda t: t.replace("scip_instances = 0", "quick_instances = -1"), "instances"),
    ],
)  # fmt: skip
def test_a_malformed_study_of_another_kind_names_file_study_and_field(
    tmp_path: Path, capsys, edit, field: str
) -> None:
    path = tmp_path / "studies.toml"
    path.write_text(edit(KINDS_TOML))
    with pytest.raises(StudyError, match=re.escape(field)) as exc:
        load_studies(path)
    assert str(path) in str(exc.value) and "study " in str(exc.value)
    assert main(["report", "--studies", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and field in err


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("colour", "3", "tiny_bench: colour: footstep-opt bench has no option --colour"),
        ("z_bounds", '"medium"', "tiny_bench: footstep-opt bench: argument --z-bounds"),
        ("horizon", "0", "tiny_bench: --horizon: must be in 1..24, got 0"),
    ],
)
def test_a_bench_study_the_bench_command_refuses_is_refused_before_running(
    tmp_path: Path, capsys, key: str, value: str, message: str
) -> None:
    path = tmp_path / "studies.toml"
    path.write_text(KINDS_TOML.replace('qp_solvers = ""', f'qp_solvers = ""\n{key} = {value}'))
    assert main(["report", "--studies", str(path), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def kinds_report(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("kinds")
    (base / "studies.toml").write_text(KINDS_TOML)
    rc = main(["report", "--studies", str(base / "studies.toml"), "--out", str(base / "out")])
    assert rc == 0
    return base


def _block(text: str, title: str) -> str:
    return text.split(f"### {title}\n", 1)[1].split("\n### ", 1)[0]


def test_the_tables_of_bench_certify_and_viability_come_from_their_outputs(
    kinds_report: Path,
) -> None:
    out = kinds_report / "out"
    text = (out / "results.md").read_text()
    bench = _block(text, "Bench, three instances")
    doc = json.loads((out / "tiny_bench" / "bench.json").read_text())
    assert "Command: `footstep-opt bench --instances 3 --seed 7 " in bench
    assert "3 random instances (seed 7), N = 4, z bounds hard" in bench
    assert f"| `sqp-osqp` | {doc['backends']['sqp-osqp']['median_ms']:.3g} |" in bench
    assert "| backend | N = 1 | N = 2 | N = 4 | N = 8 | N = 16 |" in bench
    cert = _block(text, "Certify, three instances")
    assert "3 random instances (seed 11): 3 instances, N = 4" in cert
    assert re.search(r"`bnb` \(limit 1 s per instance\) finds a feasible point on \d, cert", cert)
    assert re.search(r"\| `ipopt` \| \d/\d \| \d \|", cert)
    assert "| `mccormick-osqp` |" in cert
    viab = _block(text, "Oracle, two seeds")
    assert re.search(r"\| II \| 0-1 \| 2/2 \| \d/2 \| \d/2 \|", viab)
    commit = json.loads((out / "tiny_viability" / "viability.json").read_text())["provenance"]
    for block in (bench, cert, viab):
        assert re.search(r"^Machine: .*; footstep_opt \S+ (at [0-9a-f]{10}|\(no git)", block, re.M)
        assert re.search(
            r"^Wall time: [\d.]+ s for the command \(1 report run, 1 worker\)", block, re.M
        )
    if commit["git_commit"]:
        assert commit["git_commit"][:10] in viab
    sweep = _block(text, "ROM, one seed, two trials")
    assert "| mpc/sqp-osqp II default | 1 | 1 | 1/1 | 1/1 | 1/1 | 1/1 |" in sweep
    assert "solve median / p99 (ms)" in sweep
    rec = _block(text, "Recoverability of the pushed states, two seeds")
    doc = json.loads((out / "tiny_recover" / "recover.json").read_text())
    g = doc["groups"][0]
    assert g["episodes"] == 2 and g["pushed"] == 2 and g["disagreements"] == 0
    row = (
        f"| rom | mpc | sqp-osqp | 4 | pushes=random:2:25:100 | 2 | {g['recoverable']} | "
        f"{g['unrecoverable']} | {g['unknown']} |"
    )
    assert row in rec and "Command: `footstep-opt recover --from " in rec


def test_a_finished_bench_certify_or_viability_is_not_run_again(kinds_report: Path, capsys) -> None:
    out = kinds_report / "out"
    before = (out / "tiny_bench" / "bench.json").read_text()
    rc = main(
        [
            "report",
            "--studies",
            str(kinds_report / "studies.toml"),
            "--only",
            "tiny_viability,tiny_bench",
        ]
        + ["--out", str(out)]
    )
    assert rc == 0
    err = capsys.readouterr().err
    assert "tiny_bench: finished in" in err and "not run again" in err
    assert err.index("tiny_viability:") < err.index("tiny_bench:")  # the --only order
    assert (out / "tiny_bench" / "bench.json").read_text() == before
    rec = json.loads((out / "tiny_bench" / "study.json").read_text())
    assert [r["ran"] for r in rec["runs"]][-2:] == [True, False]
    text = (out / "results.md").read_text()
    # the unselected studies' finished folders are still rendered, and said to be earlier runs
    cert = _block(text, "Certify, three instances")
    assert "the table is the folder's earlier run of this command" in cert
    assert "| `ipopt` |" in cert
    assert "this report resumed it" in _block(text, "Bench, three instances")


def test_the_machine_line_names_the_commits_that_ran_the_episodes() -> None:
    base = {"footstep_opt": "0.1.0", "git_dirty": False, "cpu_model": "CPU X", "python": "3.11",
            "blas": {"library": "openblas", "version": "0.3", "architecture": "Haswell"},
            "packages": {"numpy": "2.4"}}  # fmt: skip
    a = {**base, "git_commit": "a" * 40}
    b = {**base, "git_commit": "b" * 40, "git_dirty": True}
    agg = {**base, "git_commit": "c" * 40}
    (one,) = machine_lines([a, a], agg)
    assert "footstep_opt 0.1.0 at aaaaaaaaaa;" in one and "cccccccccc" not in one
    (mixed,) = machine_lines([a, b, a], agg)
    assert "episodes run by footstep_opt 0.1.0 at aaaaaaaaaa (2), " in mixed
    assert "footstep_opt 0.1.0 at bbbbbbbbbb (modified) (1)" in mixed
    (old,) = machine_lines([None, None], agg)
    assert "the code that ran the 2 episodes is not recorded" in old and "cccccccccc" in old
    (some,) = machine_lines([a, None], agg)
    assert "at aaaaaaaaaa (1), 1 by code not recorded (run before" in some
    two = machine_lines([a, {**a, "cpu_model": "CPU Y"}], agg)
    assert len(two) == 2 and two[1].startswith("Machine of 1 episodes: CPU Y;")


def test_a_resumed_sweep_keeps_the_commit_of_its_episodes(tiny_report: Path) -> None:
    rows = read_rows(tiny_report / "out" / "rom_tiny" / "episodes.csv")
    provs = {json.dumps(row_provenance(r)) for r in rows}
    assert len(provs) == 1 and json.loads(provs.pop())["footstep_opt"]
    text = (tiny_report / "out" / "results.md").read_text()
    assert "Wall time: " in _block(text, "ROM, two seeds")


def test_a_moved_report_folder_is_still_finished(
    kinds_report: Path, tmp_path: Path, capsys
) -> None:
    moved = tmp_path / "moved"
    shutil.copytree(kinds_report / "out", moved)
    argv = ["report", "--studies", str(kinds_report / "studies.toml"), "--only", "tiny_certify"]
    assert main(argv + ["--out", str(moved)]) == 0
    assert "tiny_certify: finished in" in capsys.readouterr().err
    text = (moved / "results.md").read_text()
    assert f"--out {moved}/tiny_bench`" in text  # rendered from the moved folder
    assert "Wall time: " in _block(text, "Bench, three instances")


def test_a_field_sweep_counts_its_success_among_the_crossable_fields(tmp_path: Path) -> None:
    from footstep_opt.experiments.report_kinds import crossable_table, field_viability_table

    (tmp_path / "viability.csv").write_text(
        "seed,viable,rmse_m,verdict,certified,steps,solve_s\n"
        "0,1,0.05,crossable,1,16,0.4\n1,0,,not crossable,1,,0.1\n2,1,0.04,crossable,1,17,0.5\n"
    )
    rows = [
        {"planner": "mpc", "backend": "bnb", "profile": "field", "horizon": "4",
         "options": "default", "seed": s, "completed": c}
        for s, c in (("0", "1"), ("1", "0"), ("2", "0"))
    ]  # fmt: skip
    table = crossable_table(rows, tmp_path / "viability.csv")
    assert "| mpc | bnb | 1/2 |" in table and table.rstrip().endswith("| 0/1 |")
    assert crossable_table(rows, tmp_path / "missing.csv") is None
    keys = ("seed", "verdict", "steps", "solve_s")
    vals = (("0", "crossable", "16", "0.4"), ("1", "not crossable", "", "0.1"))
    vrows = [dict(zip(keys, r, strict=True)) for r in vals]
    assert "| 1/2 | 1/2 | 0/2 | 16 [16, 16] |" in "\n".join(field_viability_table("field", vrows))
