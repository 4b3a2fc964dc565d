"""Sweeps under crashes: torn rows, atomic files, one live sweep per directory, SIGKILL."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from footstep_opt.episode import write_atomic
from footstep_opt.experiments.spec import EpisodeSpec, prepare_all
from footstep_opt.experiments.sweep import (
    LOCK_NAME,
    ROW_FIELDS,
    SweepLocked,
    acquire_lock,
    expand,
    format_row,
    repair_csv_tail,
    run_sweep,
)

TIMING = ("solve_ms_median", "solve_ms_p99")
N_KILL_SEEDS = 10  # enough episodes that three kills, each after a new row, fall mid-sweep


def _specs(n=4):
    base = EpisodeSpec(steps=2)
    return expand(base, list(range(n)), planner=["mpc"], backend=["sqp-osqp"], profile=["II"])


def _rows(d: Path) -> list[dict]:
    return list(csv.DictReader((d / "episodes.csv").open(newline="")))


def _seeds(d: Path) -> list[int]:
    return sorted(int(r["seed"]) for r in _rows(d))


def _strip(doc):
    """The aggregate without the wall-time fields (they differ between any two runs)."""
    return [{k: v for k, v in g.items() if k not in TIMING} for g in doc["groups"]]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    doc = run_sweep(prepare_all(_specs()), d, progress=False)
    return d, doc


@pytest.mark.closed_loop
def test_torn_last_row_is_dropped_and_run_again(tmp_path, reference, capsys):
    """A file cut in the middle of its last row: before, the next appended row was glued
    to the torn one (one seed lost, another written twice)."""
    ref_dir, ref_doc = reference
    specs = _specs()
    text = (ref_dir / "episodes.csv").read_text()
    lines = text.splitlines(keepends=True)
    assert len(lines) == 1 + len(specs)
    cut = "".join(lines[:3]) + lines[3][: len(lines[3]) // 2]  # header, 2 rows, half a row
    (tmp_path / "episodes.csv").write_text(cut)
    doc = run_sweep(prepare_all(specs), tmp_path, progress=False)
    assert "torn last row" in capsys.readouterr().err
    assert _seeds(tmp_path) == [0, 1, 2, 3]  # every episode exactly once
    for r in _rows(tmp_path):
        assert None not in r and all(r[k] is not None for k in ROW_FIELDS)
    assert _strip(doc) == _strip(ref_doc)


def test_repair_keeps_a_complete_file_and_drops_a_short_row(tmp_path):
    f = tmp_path / "episodes.csv"
    f.write_text("a,b,c\n1,2,3\n")
    assert repair_csv_tail(f) == 0 and f.read_text() == "a,b,c\n1,2,3\n"
    f.write_text("a,b,c\n1,2,3\n4,5\n")  # ends in a newline but lacks a field
    assert repair_csv_tail(f) == len("4,5\n") and f.read_text() == "a,b,c\n1,2,3\n"


def test_a_row_is_one_line_even_with_newlines_in_values():
    line = format_row({"error": "Boom: line one\nline two", "seed": 3})
    assert line.endswith("\n") and line.count("\n") == 1
    assert next(csv.reader([line])) and "line one\\nline two" in line


def test_write_atomic_never_leaves_half_a_file(tmp_path, monkeypatch):
    f = tmp_path / "aggregate.json"
    write_atomic(f, '{"old": 1}')

    def crash(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError):
        write_atomic(f, '{"new": 2}' * 1000)
    assert json.loads(f.read_text()) == {"old": 1}


@pytest.mark.closed_loop
def test_a_live_sweep_holds_its_directory(tmp_path, capsys):
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / LOCK_NAME).write_text(f"{holder.pid}\n")
        with pytest.raises(SweepLocked, match=f"pid {holder.pid}"):
            run_sweep(prepare_all(_specs(1)), tmp_path, progress=False)
        assert not (tmp_path / "episodes.csv").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale, taken over with a message, released at the end
    run_sweep(prepare_all(_specs(1)), tmp_path, progress=False)
    assert "stale lock" in capsys.readouterr().err
    assert not (tmp_path / LOCK_NAME).exists()
    assert _seeds(tmp_path) == [0]


def test_the_cli_refuses_a_held_directory(tmp_path, capsys):
    from footstep_opt.cli import main

    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / LOCK_NAME).write_text(f"{holder.pid}\n")
        argv = "sweep --sim rom --profile II --steps 2 --backend sqp-osqp --seeds 0:1 --out"
        code = main([*argv.split(), str(tmp_path)])
    finally:
        holder.kill()
        holder.wait()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("error: --out ") and "another sweep" in err[-1]


def test_lock_is_reentrant_for_its_own_process(tmp_path):
    p = acquire_lock(tmp_path)
    assert acquire_lock(tmp_path) == p
    assert p.read_text().strip() == str(os.getpid())


@pytest.mark.closed_loop
@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume(tmp_path):
    """Three SIGKILLs of a running sweep (the full 20 in footstep_studies.kill_resume)."""
    from footstep_studies.kill_resume import kill_and_resume

    ref_doc = run_sweep(prepare_all(_specs(N_KILL_SEEDS)), tmp_path / "ref", progress=False)
    out = tmp_path / "killed"
    report = kill_and_resume(
        out, kills=3, seeds=N_KILL_SEEDS, seed=1, min_s=0.0, max_s=0.2, steps=2,
        backend="sqp-osqp",
    )  # fmt: skip
    assert report["kills"] == 3
    assert _seeds(out) == list(range(N_KILL_SEEDS))
    doc = json.loads((out / "aggregate.json").read_text())
    assert _strip(doc) == _strip(ref_doc)
