"""Tidy output files: ``episodes.csv`` with one value per cell and the spec on every row
(errored episodes too), files of the layout before read with the same values, booleans
written 0/1 everywhere, ``bench``'s per-instance rows, and every column documented.

``tests/data/episodes_v1.csv`` is a sweep's file of the layout before the flattened one
(``--sim rom --profile I,push --planner mpc,qp --backend ipopt --seeds 0:1 --ankle
off,on``, 28 episodes, two of them failed) and ``tests/data/aggregate_v1.json`` the
``aggregate.json`` that the code of that layout made of it.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from footstep_opt.cli import main
from footstep_opt.episode import csv_cells, read_bool
from footstep_opt.experiments import episode_table as T
from footstep_opt.experiments import sweep
from footstep_opt.experiments.spec import EpisodeSpec, prepare_all
from footstep_opt.experiments.sweep import (
    BACKUP_NAME,
    ROW_FIELDS,
    SweepFolderError,
    _row_key,
    aggregate,
    expand,
    read_rows,
    run_sweep,
)

DATA = Path(__file__).parent / "data"
OLD = DATA / "episodes_v1.csv"
DOCS = Path(__file__).resolve().parent.parent / "docs" / "outputs.md"


def _old_specs() -> list[EpisodeSpec]:
    """The episodes of ``episodes_v1.csv``."""
    return expand(
        EpisodeSpec(sim="rom"),
        [0],
        profile=["I", "push"],
        planner=["mpc", "qp"],
        backend=["ipopt"],
        ankle=[False, True],
    )


def _raw(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _is_nested(text: str) -> bool:
    """Does a cell hold JSON of a list or an object?"""
    t = text.strip()
    if not t.startswith(("{", "[")):
        return False
    try:
        return isinstance(json.loads(t), dict | list)
    except json.JSONDecodeError:
        return False


# --- a sweep with an errored episode, read with pandas -----------------------------------


@pytest.fixture(scope="module")
def errored_sweep(tmp_path_factory) -> tuple[Path, list[EpisodeSpec]]:
    """A tiny ROM sweep (2 planners x 2 seeds, 3 stones) whose MPC episode of seed 1
    raises."""
    out = tmp_path_factory.mktemp("sweep")
    specs = expand(
        EpisodeSpec(steps=3), [0, 1], planner=["mpc", "qp"], backend=["sqp-osqp"], profile=["II"]
    )
    real = sweep.run_episode

    def flaky(episode):
        if episode.spec.planner == "mpc" and episode.spec.seed == 1:
            raise RuntimeError("injected failure")
        return real(episode)

    mp = pytest.MonkeyPatch()
    mp.setattr(sweep, "run_episode", flaky)
    try:
        run_sweep(prepare_all(specs), out, progress=False)
    finally:
        mp.undo()
    return out, specs


@pytest.mark.closed_loop
def test_episodes_csv_has_one_scalar_per_cell_and_the_spec_on_an_error_row(errored_sweep):
    out, specs = errored_sweep
    rows = _raw(out / "episodes.csv")
    assert list(rows[0]) == ROW_FIELDS and len(rows) == len(specs)
    assert not [(r["seed"], k) for r in rows for k, v in r.items() if _is_nested(v)]
    (bad,) = [r for r in rows if r["error"]]
    assert bad["error"] == "RuntimeError: injected failure"
    for col in ("sim", "profile", "planner", "backend", "horizon", "seed", "trial", "options"):
        assert bad[col] != "", col
    assert (bad["planner"], bad["seed"], bad["completed"]) == ("mpc", "1", "0")
    for r in rows:  # booleans one way: 0/1
        assert {r[c] for c in T.BOOL_COLUMNS} <= {"0", "1", ""}
        assert r["completed"] in ("0", "1") and r["ankle"] == "0"


@pytest.mark.closed_loop
def test_pandas_groups_count_every_episode_errors_included(errored_sweep):
    pd = pytest.importorskip("pandas")
    out, specs = errored_sweep
    df = pd.read_csv(out / "episodes.csv")
    assert len(df) == len(specs)
    for col in df.columns:  # one value per cell: no JSON text in any column
        assert not df[col].map(lambda v: _is_nested(str(v))).any(), col
    sizes = df.groupby(["planner", "backend", "profile"]).size()
    assert int(sizes.sum()) == len(specs)
    assert int(df.groupby("backend").size().sum()) == len(specs)
    assert df["completed"].dtype.kind == "i" and set(df["completed"]) <= {0, 1}
    assert df["solve_ms_median"].dtype.kind == "f"
    # the aggregate counts the same episodes and errors
    doc = json.loads((out / "aggregate.json").read_text())
    assert sum(g["episodes"] for g in doc["groups"]) == len(specs)
    assert sum(g["errors"] for g in doc["groups"]) == int(df["error"].notna().sum()) == 1


@pytest.mark.closed_loop
def test_parquet_holds_the_same_rows_typed(errored_sweep):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    out, _ = errored_sweep
    pq = pd.read_parquet(out / "episodes.parquet")
    df = pd.read_csv(out / "episodes.csv")
    assert list(pq.columns) == ROW_FIELDS and len(pq) == len(df)
    assert pq["completed"].dtype == bool and pq["ankle"].dtype == bool
    assert list(pq["completed"]) == [bool(v) for v in df["completed"]]
    assert list(pq["seed"]) == list(df["seed"])
    a, b = pq["rmse_m"].to_numpy(float), df["rmse_m"].to_numpy(float)
    assert ((a == b) | (pd.isna(a) & pd.isna(b))).all()


@pytest.mark.closed_loop
def test_a_resumed_error_is_run_again_and_the_file_keeps_one_row_per_episode(
    errored_sweep, tmp_path
):
    src, specs = errored_sweep
    out = tmp_path / "again"
    shutil.copytree(src, out)
    doc = run_sweep(prepare_all(specs), out, progress=False)
    rows = _raw(out / "episodes.csv")
    assert len(rows) == len(specs) and not any(r["error"] for r in rows)
    assert len({_row_key(r) for r in rows}) == len(specs)
    assert sum(g["errors"] for g in doc["groups"]) == 0


def test_parquet_asked_for_without_pyarrow_is_refused_before_any_episode(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep, "parquet_available", lambda: False)
    with pytest.raises(RuntimeError, match="pyarrow"):
        run_sweep([], tmp_path / "x", parquet=True, progress=False)
    assert not (tmp_path / "x").exists()


def test_recover_reads_the_spec_of_a_row_back():
    from footstep_opt.experiments.recover import spec_from_row

    spec = EpisodeSpec(profile="I", L=0.35, W=-0.05, steps=4, ankle=True, pushes="random:1:5:9")
    row = {k: str(v) for k, v in T.episode_row(spec.normalized(), None, "x").items()}
    assert spec_from_row(row).key() == spec.key()


# --- files of the layout before ---------------------------------------------------------


def test_an_old_file_reads_converted_with_the_same_values():
    old, new = _raw(OLD), read_rows(OLD)
    assert len(old) == len(new) == 28
    for o, r in zip(old, new, strict=True):
        assert list(r) == ROW_FIELDS
        assert not [k for k, v in r.items() if _is_nested(v)]
        assert _row_key(o) == _row_key(r)
        assert r["profile"] == o["spec_profile"] and r["course"] == o["profile"]
        assert read_bool(r["completed"]) == (o["completed"] == "True")
        assert read_bool(r["ankle"]) == (o["spec_ankle"] == "True")
        for k in ("rmse_m", "max_err_m", "tracking_rmse_m", "steps_completed", "wall_s"):
            assert r[k] == o[k], k  # the same text
        fail = json.loads(o["failure"] or "null")  # the old layout wrote null as empty
        assert r["failure_step"] == ("" if fail is None else str(fail["step"]))
        assert r["failure_reason"] == ("" if fail is None else fail["reason"])
        solve = json.loads(o["solve_ms"])
        assert [float(r[f"solve_ms_{k}"]) for k in ("median", "p99", "max")] == [
            solve[k] for k in ("median", "p99", "max")
        ]
        res = json.loads(o["model_residual_rms_m"])
        assert [float(r["model_residual_rms_x_m"]), float(r["model_residual_rms_y_m"])] == res
        model = json.loads(o["planner_model"])
        assert float(r["planner_lambda_y_per_s"]) == model["lambda"][1]
        assert float(r["planner_mass_kg"]) == model["mass_kg"]
        ex = json.loads(o["exit"])
        assert (int(r["exit_steps"]), int(r["exit_reached"])) == (ex["steps"], ex["reached"])
        assert read_bool(r["exit_ok"]) == ex["ok"]
        assert T.row_provenance(r) == json.loads(o["provenance"])
    assert sum(1 for r in new if r["failure_step"]) == 2


def test_an_old_file_aggregates_as_the_code_that_wrote_it_did():
    ref = json.loads((DATA / "aggregate_v1.json").read_text())
    assert aggregate(read_rows(OLD))["groups"] == ref["groups"]
    assert aggregate(_raw(OLD))["groups"] == ref["groups"]  # unconverted rows too


def test_a_resumed_old_file_runs_nothing_is_kept_and_rewritten(tmp_path, monkeypatch, capsys):
    shutil.copyfile(OLD, tmp_path / "episodes.csv")

    def refuse(episode):
        raise AssertionError(f"ran {episode.spec}")

    monkeypatch.setattr(sweep, "run_episode", refuse)
    doc = run_sweep(prepare_all(_old_specs()), tmp_path, progress=False, parquet=False)
    assert "rewritten in the current layout" in capsys.readouterr().err
    assert (tmp_path / BACKUP_NAME).read_bytes() == OLD.read_bytes()
    rows = _raw(tmp_path / "episodes.csv")
    assert list(rows[0]) == ROW_FIELDS and not any(r["error"] for r in rows)
    assert rows == read_rows(OLD)
    ref = json.loads((DATA / "aggregate_v1.json").read_text())
    assert doc["groups"] == ref["groups"]
    # and once more: the file is in the current layout, nothing to rewrite or run
    run_sweep(prepare_all(_old_specs()), tmp_path, progress=False, parquet=False)
    assert "rewritten" not in capsys.readouterr().err
    assert not (tmp_path / "episodes_v1.2.csv").exists()


def test_a_file_that_is_not_a_sweeps_is_refused_and_left_untouched(tmp_path, capsys):
    for text in ("a,b\n1,2\n", "a,b\n1,2"):
        f = tmp_path / "episodes.csv"
        f.write_text(text)
        with pytest.raises(SweepFolderError, match="not an episodes.csv"):
            run_sweep(prepare_all(_old_specs()[:1]), tmp_path, progress=False)
        assert f.read_text() == text
        assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.csv"]
    out = tmp_path / "cli"
    out.mkdir()
    (out / "episodes.csv").write_text("a,b\n1,2\n")
    argv = ["sweep", "--sim", "rom", "--profile", "II", "--seeds", "0:1", "--steps", "2"]
    capsys.readouterr()
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # the command line's own check of the folder refuses it before the sweep starts
    assert err[-1].startswith("error: --out") and "episodes.csv" in err[-1]
    assert "did not write" in err[-1]
    assert (out / "episodes.csv").read_text() == "a,b\n1,2\n"


# --- booleans ---------------------------------------------------------------------------


def test_booleans_read_back_either_way_and_are_written_0_1():
    for text, value in [("1", True), ("0", False), ("True", True), ("false", False), ("", None)]:
        assert read_bool(text) is value
    with pytest.raises(ValueError):
        read_bool("yes")
    assert csv_cells({"a": True, "b": False, "c": 2, "d": "x"}) == {
        "a": 1,
        "b": 0,
        "c": 2,
        "d": "x",
    }


def test_certify_instances_csv_writes_0_1_and_its_table_reads_either(tmp_path, monkeypatch):
    import footstep_opt.experiments.certify as certify
    from footstep_opt.experiments.report_kinds import _certify_counts

    rows = [
        {"instance": 0, "bnb_status": "optimal", "certified": True},
        {"instance": 1, "bnb_status": "optimal", "certified": False},
    ]
    doc = {"instances": 2, "global": {"certified": 0.5}}
    monkeypatch.setattr(certify, "format_report", lambda d: "")  # the text needs a full run
    certify.write_certify(doc, rows, tmp_path)
    written = _raw(tmp_path / "instances.csv")
    assert [r["certified"] for r in written] == ["1", "0"]
    old = [{**r, "certified": str(r["certified"])} for r in rows]  # True/False, as before
    assert _certify_counts(doc, written) == _certify_counts(doc, old)
    assert "certifies 1 of them" in _certify_counts(doc, written)


# --- bench ------------------------------------------------------------------------------


@pytest.mark.closed_loop
def test_bench_writes_per_instance_rows_and_provenance(tmp_path):
    import numpy as np

    from footstep_opt.experiments.bench import INSTANCE_COLUMNS

    argv = ["bench", "--instances", "3", "--seed", "2", "--no-scaling", "--out", str(tmp_path)]
    assert main(argv) == 0
    doc = json.loads((tmp_path / "bench.json").read_text())
    assert {"instances", "seed", "horizon", "z_bounds", "machine", "backends"} <= set(doc)
    assert doc["provenance"]["footstep_opt"] and "instance_rows" not in doc
    assert doc["instances_csv"] == "bench_instances.csv"
    rows = _raw(tmp_path / "bench_instances.csv")
    assert list(rows[0]) == list(INSTANCE_COLUMNS)
    assert len(rows) == 3 * len(doc["backends"])
    for name, e in doc["backends"].items():
        mine = [r for r in rows if r["backend"] == name]
        assert sorted(int(r["instance"]) for r in mine) == [0, 1, 2]
        assert float(np.median([float(r["solve_ms"]) for r in mine])) == e["median_ms"]
        assert np.mean([r["solved"] == "1" for r in mine]) == e["solved"]
        assert sum(r["status"] == "optimal" for r in mine) == e["statuses"]["optimal"]
        gaps = [float(r["cost_gap_vs_ipopt"]) for r in mine if r["cost_gap_vs_ipopt"]]
        assert (max(gaps) if gaps else None) == e["cost_gap_vs_ipopt"]["max"]
    assert {r["cost_gap_vs_ipopt"] for r in rows if r["backend"] == "ipopt"} <= {"0.0", ""}


# --- the outputs reference --------------------------------------------------------------


def test_every_column_is_documented():
    from footstep_opt.experiments.bench import INSTANCE_COLUMNS

    text = DOCS.read_text()
    missing = [c for c in [*ROW_FIELDS, *INSTANCE_COLUMNS] if f"`{c}`" not in text]
    assert missing == []
