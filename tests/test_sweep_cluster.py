"""Sweeps beyond one machine: shards and their merge, Dask from another working directory,
the workers' software stack."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import pytest

from footstep_opt.cli import main
from footstep_opt.experiments import sweep as sw
from footstep_opt.experiments.spec import EpisodeSpec, prepare_all
from footstep_opt.experiments.sweep import (
    ShardError,
    WorkerMismatch,
    aggregate,
    expand,
    merge_shards,
    parse_shard,
    run_sweep,
    select_shard,
    shard_manifest,
    stack_mismatch,
    stack_versions,
)

SWEEP = ["sweep", "--profile", "II", "--seeds", "0:8", "--steps", "4", "--backend", "sqp-osqp"]
"""A small ROM sweep: 8 episodes of 4 stones."""


def timing_column(name: str) -> bool:
    """The ``episodes.csv`` columns that are wall-clock measurements: they differ from run
    to run of the same episode (solve times, wall time, the real-time factor)."""
    return name in ("wall_s", "realtime_factor") or name.startswith(("solve_ms", "timing"))


TIMING_GROUP_FIELDS = ("solve_ms_median", "solve_ms_p99")
"""The aggregate group fields computed from solve times."""


def _rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as fh:
        r = csv.DictReader(fh)
        return list(r.fieldnames or []), list(r)


def test_parse_and_select_shards():
    assert parse_shard("0/4") == (0, 4) and parse_shard("3/4") == (3, 4)
    for bad in ("4/4", "-1/4", "1/0", "a/b", "1", "1/2/3"):
        with pytest.raises(ShardError):
            parse_shard(bad)
    specs = expand(EpisodeSpec(steps=2), list(range(10)), backend=["sqp-osqp"])
    parts = [select_shard(specs, i, 4) for i in range(4)]
    assert [len(p) for p in parts] == [3, 3, 2, 2]
    assert sorted((s.key() for p in parts for s in p), key=str) == sorted(
        (s.key() for s in specs), key=str
    )  # every episode in exactly one shard
    m = [shard_manifest(specs, i, 4) for i in range(4)]
    assert len({x["sweep_id"] for x in m}) == 1
    assert [i for x in m for i, _ in x["positions"]] == [0, 4, 8, 1, 5, 9, 2, 6, 3, 7]
    other = expand(EpisodeSpec(steps=3), list(range(10)), backend=["sqp-osqp"])
    assert shard_manifest(other, 0, 4)["sweep_id"] != m[0]["sweep_id"]


@pytest.mark.closed_loop
def test_four_shards_merge_into_the_unsharded_sweep(tmp_path, capsys):
    """``sweep --shard i/4`` four times, then ``merge``: the same episodes.csv as one
    unsharded sweep, row by row in the sweep's order, every column equal except the
    wall-clock ones (:func:`timing_column`: solve times, wall time, real-time factor, which
    differ between two runs of one episode); each merged row is its shard's row byte for
    byte; the aggregate groups equal the unsharded ones except the solve-time fields, and
    equal the aggregate of the merged rows exactly."""
    assert main([*SWEEP, "--out", str(tmp_path / "full")]) == 0
    shards = [tmp_path / f"s{i}" for i in range(4)]
    for i, d in enumerate(shards):
        assert main([*SWEEP, "--shard", f"{i}/4", "--out", str(d)]) == 0
        assert json.loads((d / "shard.json").read_text())["shard"] == i
    # a missing shard, a repeated one and a foreign folder are refused, nothing written
    assert main(["merge", *map(str, shards[:3]), "--out", str(tmp_path / "m3")]) == 2
    assert "shards missing: 3/4" in capsys.readouterr().err
    assert main(["merge", *map(str, shards), str(shards[0]), "--out", str(tmp_path / "m5")]) == 2
    assert main(["merge", *map(str, shards[:3]), str(tmp_path / "full"),
                 "--out", str(tmp_path / "mx")]) == 2  # fmt: skip
    assert not any((tmp_path / m).exists() for m in ("m3", "m5", "mx"))
    capsys.readouterr()
    merged = tmp_path / "merged"
    assert main(["merge", *map(str, reversed(shards)), "--out", str(merged)]) == 0
    assert "4 shards, 8 episodes" in capsys.readouterr().out

    head_full, full = _rows(tmp_path / "full" / "episodes.csv")
    head_merged, rows = _rows(merged / "episodes.csv")
    assert head_merged == head_full and len(rows) == len(full) == 8
    compared = [c for c in head_full if not timing_column(c)]
    assert {"seed", "rmse_m", "error"} <= set(compared)
    for a, b in zip(full, rows, strict=True):
        assert {c: a[c] for c in compared} == {c: b[c] for c in compared}
    shard_lines = set()
    for d in shards:
        shard_lines |= set((d / "episodes.csv").read_text().splitlines()[1:])
    merged_lines = (merged / "episodes.csv").read_text().splitlines()
    assert set(merged_lines[1:]) == shard_lines

    g_full = json.loads((tmp_path / "full" / "aggregate.json").read_text())["groups"]
    g_merged = json.loads((merged / "aggregate.json").read_text())["groups"]
    assert g_merged == aggregate(rows)["groups"]

    def untimed(groups):
        return [{k: v for k, v in g.items() if k not in TIMING_GROUP_FIELDS} for g in groups]

    assert untimed(g_merged) == untimed(g_full)
    assert g_merged[0]["episodes"] == 8
    # merging again into the merged folder is refused (it holds a sweep now)
    assert main(["merge", *map(str, shards), "--out", str(merged)]) == 2


@pytest.mark.closed_loop
def test_an_incomplete_shard_and_a_folder_of_another_shard_are_refused(tmp_path):
    specs = expand(EpisodeSpec(steps=2), [0, 1, 2, 3], backend=["sqp-osqp"])
    for i in range(2):
        part = select_shard(specs, i, 2)
        if i == 1:
            part = part[:1]  # shard 1 stopped after one of its two episodes
        run_sweep(prepare_all(part), tmp_path / f"s{i}", progress=False,
                  manifest=shard_manifest(specs, i, 2))  # fmt: skip
    with pytest.raises(ShardError, match="incomplete .1 of 2 episodes missing"):
        merge_shards([tmp_path / "s0", tmp_path / "s1"], tmp_path / "m")
    # a shard folder takes only its own shard, and an unsharded folder no shard
    with pytest.raises(ShardError, match="another shard"):
        run_sweep(prepare_all(select_shard(specs, 0, 2)), tmp_path / "s1", progress=False,
                  manifest=shard_manifest(specs, 0, 2))  # fmt: skip
    run_sweep(prepare_all(specs[:1]), tmp_path / "plain", progress=False)
    with pytest.raises(ShardError, match="unsharded"):
        run_sweep(prepare_all(specs[:1]), tmp_path / "plain", progress=False,
                  manifest=shard_manifest(specs, 0, 2))  # fmt: skip


def test_a_shard_beyond_the_sweep_is_one_error_line(tmp_path, capsys):
    args = ["sweep", "--profile", "II", "--seeds", "0:2", "--steps", "2", "--backend", "sqp-osqp"]
    assert main([*args, "--shard", "5/8", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --shard 5/8: the sweep has only 2 episodes"]
    assert main([*args, "--shard", "2/2", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_stack_mismatch_names_each_difference():
    mine = stack_versions()
    assert mine["numpy"] and mine["python"].count(".") == 1
    assert stack_mismatch(mine, dict(mine)) == []
    other = {**mine, "numpy": "0.0.1", "footstep_opt commit": None}
    assert stack_mismatch(mine, other) == [f"numpy 0.0.1 (driver {mine['numpy']})"]
    assert stack_mismatch(mine, {**mine, "mujoco": None}) == [
        f"mujoco None (driver {mine['mujoco']})"
    ]


class _Client:
    """A Dask client stand-in whose ``run`` answers for two workers."""

    def __init__(self, versions):
        self.versions = versions

    def run(self, fn):
        return {addr: v for addr, v in self.versions.items()}


def test_check_workers_refuses_a_worker_with_another_numpy():
    mine = stack_versions()
    ok = _Client({"tcp://a:1": mine, "tcp://b:2": dict(mine)})
    assert sw.check_workers(ok) == 2
    bad = _Client({"tcp://a:1": mine, "tcp://b:2": {**mine, "numpy": "1.0.0"}})
    with pytest.raises(WorkerMismatch) as exc:
        sw.check_workers(bad)
    msg = str(exc.value)
    assert "tcp://b:2: numpy 1.0.0" in msg and "tcp://a:1" not in msg and "\n" not in msg
    with pytest.raises(WorkerMismatch, match="no worker"):
        sw.check_workers(_Client({}))


@pytest.mark.closed_loop
def test_a_dask_sweep_from_another_directory_with_a_relative_profile(tmp_path, monkeypatch):
    """A profile given by a relative path, a sweep started in the folder that holds it,
    Dask workers whose working directory is another folder (where that path names
    nothing): every episode runs (the course travels with the task by content), and a
    worker whose stack differs stops the sweep before any episode."""
    distributed = pytest.importorskip("dask.distributed")
    home = tmp_path / "project"
    home.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy(Path(sw.__file__).parents[1] / "profiles" / "zigzag.toml", home / "mine.toml")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    try:
        with distributed.Client(cluster) as client:
            client.run(os.chdir, str(elsewhere))
            cwds = client.run(os.getcwd)
            assert set(cwds.values()) == {str(elsewhere)}
        monkeypatch.chdir(home)
        out = tmp_path / "out"
        args = ["sweep", "--profile", "mine.toml", "--seeds", "0", "--steps", "3",
                "--backend", "sqp-osqp,fixed-timing-osqp", "--engine", "dask",
                "--scheduler", cluster.scheduler_address, "--out", str(out)]  # fmt: skip
        assert main(args) == 0
        _, rows = _rows(out / "episodes.csv")
        assert len(rows) == 2
        assert all(r["error"] == "" and r["completed"] == "1" for r in rows), rows
        assert {r["profile"] for r in rows} == {"mine.toml"}
        doc = json.loads((out / "aggregate.json").read_text())
        assert sum(g["errors"] for g in doc["groups"]) == 0

        # a worker with another numpy: one error line, exit 2, no episode run
        with distributed.Client(cluster) as client:
            client.run(_fake_numpy_version)
        out2 = tmp_path / "out2"
        assert main([*args[:-1], str(out2)]) == 2
        assert not (out2 / "episodes.csv").exists() or len(_rows(out2 / "episodes.csv")[1]) == 0
    finally:
        cluster.close()


def _fake_numpy_version() -> None:
    """On a worker: report another numpy version from now on."""
    from footstep_opt.experiments import sweep

    real = sweep.stack_versions

    def fake() -> dict:
        return {**real(), "numpy": "0.0.0"}

    sweep.stack_versions = fake


def test_an_episode_carries_its_files_by_content(tmp_path, monkeypatch):
    """What a task sends is the episode with its profile file's course and its model file's
    model already read: unpickled where the relative paths name nothing (another working
    directory, the files gone), it builds the same course and planner."""
    import pickle

    import numpy as np

    from footstep_opt.sim.calibration import MODEL_TOML

    here = tmp_path / "here"
    here.mkdir()
    shutil.copy(Path(sw.__file__).parents[1] / "profiles" / "zigzag.toml", here / "p.toml")
    shutil.copy(MODEL_TOML, here / "m.toml")
    monkeypatch.chdir(here)
    (ep,) = prepare_all([EpisodeSpec(sim="mujoco", profile="p.toml", model="m.toml",
                                     backend="sqp-osqp", steps=3)])  # fmt: skip
    blob = pickle.dumps(ep)
    shutil.rmtree(here)
    there = tmp_path / "there"
    there.mkdir()
    monkeypatch.chdir(there)
    got = pickle.loads(blob)
    assert got.spec.profile == "p.toml" and got.spec.model == "m.toml"  # labels only
    assert [t.center.tolist() for t in got.course.targets] == [
        t.center.tolist() for t in ep.course.targets
    ]
    assert np.array_equal(got.model.dcm_height, ep.model.dcm_height)
    assert got.planner().horizon == 4


@pytest.mark.closed_loop
def test_merge_keeps_the_planner_calls_of_pushed_episodes(tmp_path):
    """A pushed sweep keeps each episode's planner calls in ``calls/``: the merged folder
    has the same files, with the same content, as the unsharded sweep's."""
    args = ["sweep", "--profile", "II", "--seeds", "0:3", "--steps", "3", "--backend",
            "sqp-osqp", "--pushes", "random:1:20:40"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "full")]) == 0
    for i in range(2):
        assert main([*args, "--shard", f"{i}/2", "--out", str(tmp_path / f"s{i}")]) == 0
    assert main(["merge", str(tmp_path / "s0"), str(tmp_path / "s1"),
                 "--out", str(tmp_path / "m")]) == 0  # fmt: skip

    def calls(d: Path) -> dict[str, str]:
        return {p.name: p.read_text() for p in sorted((d / "calls").glob("*.csv"))}

    full = calls(tmp_path / "full")
    assert len(full) == 3
    assert calls(tmp_path / "m") == full
