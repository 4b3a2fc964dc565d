"""Sweeps: product expansion, aggregate contract, resume without redoing, Dask path."""

import csv
import json

import pytest

from footstep_opt.experiments.spec import EpisodeSpec, prepare_all
from footstep_opt.experiments.sweep import (
    aggregate,
    expand,
    parse_seeds,
    run_sweep,
    wilson_interval,
)
from footstep_opt.provenance import provenance
from tests.helpers import old_layout_row


def test_wilson_interval():
    lo, hi = wilson_interval(9, 10)
    assert 0.55 < lo < 0.6 and 0.98 < hi <= 1.0
    assert wilson_interval(0, 5)[0] == 0.0


def test_parse_seeds():
    assert parse_seeds("0:3") == [0, 1, 2]
    assert parse_seeds("4,7") == [4, 7]
    with pytest.raises(ValueError):
        parse_seeds("a:b")
    with pytest.raises(ValueError):
        parse_seeds("5:5")


def test_expand_product_and_profile_I_cases():
    base = EpisodeSpec(steps=3)
    specs = expand(
        base, [0, 1], planner=["mpc", "qp"], backend=["ipopt", "sqp-osqp"], profile=["II"]
    )
    # 2 backends x 2 seeds for mpc, and the QP once per seed.
    assert len(specs) == 6
    assert {s.backend for s in specs if s.planner == "qp"} == {"alip-qp"}
    specs = expand(base, [0, 1, 2], profile=["I"])
    assert len(specs) == 6 and len({(s.L, s.W) for s in specs}) == 6


def test_a_course_that_ignores_the_seed_is_named_when_swept_over_seeds():
    """``sweep`` notes (without changing the episode list) the courses whose seeds would all
    run the same episode: flat ground and a constant course, not a random profile and not a
    course with random pushes; a single seed gives no note."""
    from footstep_opt.cli.episodes import seed_free_notes

    base = EpisodeSpec(sim="rom")
    specs = expand(base, [0, 1, 2], profile=["flat", "II"])
    specs += expand(EpisodeSpec(sim="rom", L=0.3, W=0.05), [0, 1], profile=["I"])
    specs += expand(EpisodeSpec(sim="rom", pushes="random:2:25:100"), [0, 1], profile=["push"])
    notes = seed_free_notes(prepare_all(specs))
    assert len(notes) == 2
    assert any(n.startswith("note: flat ") and "3 seeds" in n for n in notes)
    assert any("I (L=0.3, W=0.05)" in n and "2 seeds" in n for n in notes)
    assert seed_free_notes(prepare_all(expand(base, [0], profile=["flat"]))) == []


def _small_specs():
    base = EpisodeSpec(steps=4)
    return expand(base, [0, 1], planner=["mpc"], backend=["sqp-osqp"], profile=["II"])


@pytest.mark.closed_loop
def test_sweep_resumes_without_redoing(tmp_path):
    specs = _small_specs()
    doc = run_sweep(prepare_all(specs[:1]), tmp_path, progress=False)
    assert doc["groups"][0]["episodes"] == 1
    doc = run_sweep(prepare_all(specs), tmp_path, progress=False)
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert len(rows) == 2  # the first episode was not run twice
    g = doc["groups"][0]
    for key in (
        "planner",
        "backend",
        "profile",
        "horizon",
        "episodes",
        "success_rate",
        "success_ci95",
        "rmse_median_m",
        "solve_ms_median",
        "solve_ms_p99",
    ):
        assert key in g
    assert g["episodes"] == 2 and g["success_rate"] == 1.0
    assert json.loads((tmp_path / "aggregate.json").read_text()) == doc
    # the file is the aggregate of the rows plus the stack that aggregated them
    assert {**aggregate(rows), "provenance": provenance()} == doc


@pytest.mark.closed_loop
def test_sweep_on_a_local_dask_cluster(tmp_path):
    pytest.importorskip("dask.distributed")
    doc = run_sweep(
        prepare_all(_small_specs()),
        tmp_path,
        workers=2,
        engine="dask",
        address="local-cluster",
        progress=False,
    )
    assert doc["groups"][0]["episodes"] == 2


@pytest.mark.closed_loop
def test_sweep_resumes_a_file_written_before_the_ankle_column(tmp_path):
    """An ``episodes.csv`` without ``spec_ankle`` is upgraded; its rows still count as done,
    and an ankle variant of the same episode is a different episode."""
    specs = _small_specs()[:1]
    run_sweep(prepare_all(specs), tmp_path, progress=False)
    path = tmp_path / "episodes.csv"
    rows = [old_layout_row(r) for r in csv.DictReader(path.open())]
    old_fields = [f for f in rows[0] if f != "spec_ankle"]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=old_fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    on = [EpisodeSpec(**{**specs[0].__dict__, "ankle": True})]
    doc = run_sweep(prepare_all(specs + on), tmp_path, progress=False)
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 2
    assert sorted(r["ankle"] for r in rows) == ["0", "1"]
    assert sorted(g["options"] for g in doc["groups"]) == ["ankle", "default"]


@pytest.mark.closed_loop
def test_sweep_resumes_mpc_rows_written_before_the_qp_columns(tmp_path):
    """A file without ``spec_qp_weights``/``spec_qp_target``: its MPC rows still count as
    done; QP variants are distinct episodes with their weights in the group label."""
    specs = _small_specs()[:1]
    run_sweep(prepare_all(specs), tmp_path, progress=False)
    path = tmp_path / "episodes.csv"
    rows = [old_layout_row(r) for r in csv.DictReader(path.open())]
    old_fields = [f for f in rows[0] if f not in ("spec_qp_weights", "spec_qp_target")]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=old_fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    qp = expand(
        EpisodeSpec(steps=4),
        [0],
        planner=["qp", "mpc"],
        backend=["sqp-osqp"],
        qp_weights=["tuned", "khadiv"],
        qp_target=["stone"],
    )
    assert len(qp) == 3  # the MPC once, whatever the QP options
    doc = run_sweep(prepare_all(specs + qp), tmp_path, progress=False)
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 3
    labels = sorted(g["options"] for g in doc["groups"])
    assert labels == [
        "default",
        "qp_weights=khadiv,qp_target=stone",
        "qp_weights=tuned,qp_target=stone",
    ]
