"""``footstep-opt report`` (a study list run as sweeps, its tables) and ``compare-runs``."""

from __future__ import annotations

import csv
import json
import re
import shlex
import shutil
from pathlib import Path

import pytest

from footstep_opt.cli import main
from footstep_opt.cli.report import dry_run, sweep_flags
from footstep_opt.experiments.report import MARKERS, Study, StudyError, load_studies, section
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
    """``study`` without the keys this checkout's sweep has no option for yet (``trials``
    arrives with the perturbed trials)."""
    flags = sweep_flags()
    keep = {k: v for k, v in study.options.items() if "--" + k.replace("_", "-") in flags}
    return Study(study.name, study.title, keep, study.quick, study.headline, study.overrides)


def test_the_shipped_study_list_maps_to_valid_sweeps() -> None:
    studies = load_studies()
    names = {s.name for s in studies}
    assert {"mj_headline", "mj_profile_I", "mj_push", "mj_compare", "rom_headline"} <= names
    by = {s.name: s for s in studies}
    assert by["mj_push"].options["trials"] == 10 and by["mj_push"].options["ankle"] == ["off", "on"]
    assert by["rom_headline"].options["seeds"] == "0:200"
    assert [s.name for s in studies if s.quick] == ["mj_headline", "rom_headline"]
    for s in studies:
        for quick in (False, True):
            episodes = dry_run(_without_unknown_options(s), "runs/report", quick=quick)
            assert episodes, s.name
            assert {e.spec.sim for e in episodes} == {s.options["sim"]}
    full = dry_run(by["mj_headline"], "runs/report")
    assert len(full) == 3 * 2 * 20  # profiles x planners x seeds
    assert len(dry_run(by["mj_headline"], "runs/report", quick=True)) == 3 * 2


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
    """The sweep commands after ``label`` with their ``--out`` dropped."""
    out = []
    for m in re.finditer(rf"^{label}: `(footstep-opt sweep [^`]*)`", text, re.M):
        argv = shlex.split(m.group(1))
        i = argv.index("--out")
        out.append(" ".join(argv[:i] + argv[i + 2 :]))
    return out


def _study_commands(studies: list[Study], quick: bool) -> list[str]:
    return _commands(
        "\n".join(f"Command: `{s.command('OUT', quick)}`" for s in studies), "Command"
    )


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
