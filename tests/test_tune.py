"""The ALIP-QP tuning protocol and its shipped output (the default ``--planner qp``)."""

import json
from importlib import resources

import pytest

from footstep_opt.experiments import tune
from footstep_opt.planner import QP_ALPHA, load_tuned, qp_alpha


def _shipped() -> dict:
    return json.loads((resources.files("footstep_opt") / "data" / "alip_qp_tuned.json").read_text())


def test_shipped_selection_is_well_formed_and_is_the_default():
    doc = _shipped()
    sel = load_tuned()
    assert qp_alpha("tuned") == sel["alpha"] == tuple(doc["selected"]["alpha"])
    assert sel["qp_target"] in ("stone", "gait")
    proto = doc["protocol"]
    assert proto["weights_order"] == ["z_x", "z_y", "sigma", "u_x", "u_y"]
    for key in ("sigma", "position", "lateral", "target", "offset_weight"):
        assert key in proto["grid"]
    # The selection is a grid point, scored on the whole ROM tuning set ...
    labels = {c["label"]: c for c in doc["rom_scores"]}
    assert doc["selected"]["label"] in labels
    assert all(c["episodes"] == len(tune.tuning_set()) for c in doc["rom_scores"])
    # ... and the MuJoCo stage's best grid candidate.
    mj = [c for c in doc["mujoco_scores"] if "qp_weights" not in c]
    assert mj and mj[0]["label"] == doc["selected"]["label"]


def test_tuned_weights_beat_khadiv_on_the_tuning_set():
    doc = _shipped()
    rom = {c["label"]: c for c in doc["rom_scores"]}
    best = rom[doc["selected"]["label"]]
    for target in ("stone", "gait"):
        kh = rom[f"khadiv/{target}"]
        assert tuple(kh["alpha"]) == QP_ALPHA
        assert tune.rank_key(best) < tune.rank_key(kh)


def test_candidates_span_the_declared_grid():
    c = tune.candidates({"sigma": [0.1, 1.0], "position": [10.0], "lateral": [1.0, 2.0]})
    assert len(c) == 2 * 1 * 2 * 2
    a = next(x for x in c if x["alpha"][2] == 1.0 and x["alpha"][1] == 2000.0)
    assert a["alpha"] == (1000.0, 2000.0, 1.0, 10.0, 20.0)
    assert qp_alpha(tune.weights_label(a["alpha"])) == a["alpha"]
    with pytest.raises(ValueError):
        qp_alpha("1:2:3")


@pytest.mark.closed_loop
@pytest.mark.slow
def test_protocol_selects_the_shipped_weights_on_a_reduced_grid(tmp_path):
    """The protocol (ROM stages) on a reduced grid, the shipped selection and the same with
    the grid's stiffest timing weight (5), selects the shipped weights and target rule."""
    sel = _shipped()["selected"]
    a = sel["alpha"]
    grid = {
        "sigma": sorted({a[2], 5.0}),
        "position": [a[3]],
        "lateral": [a[1] / tune.OFFSET_WEIGHT],
        "target": [sel["qp_target"]],
    }
    got = tune.run_tune(tmp_path, grid=grid, mujoco=False, progress=False)
    assert got["selected"]["alpha"] == sel["alpha"]
    assert got["selected"]["qp_target"] == sel["qp_target"]


@pytest.mark.closed_loop
@pytest.mark.slow
def test_tuned_weights_beat_khadiv_on_the_tuning_set_at_this_code(tmp_path):
    """Live: the packaged weights against the Khadiv-ratio ones on the ROM tuning set."""
    sel = load_tuned()
    cands = [
        {"alpha": sel["alpha"], "qp_target": sel["qp_target"], "label": "tuned"},
        tune.khadiv_candidate("stone"),
    ]
    got = {c["label"]: c for c in tune._evaluate(cands, tune.tuning_set("rom"), tmp_path, 1, False)}
    assert tune.rank_key(got["tuned"]) < tune.rank_key(got["khadiv/stone"])
    assert got["tuned"]["completed"] >= got["khadiv/stone"]["completed"]


def test_the_recorded_command_names_no_path_of_the_machine(tmp_path, monkeypatch):
    """``tune`` records its command with the output directory relative to where it ran."""
    import os

    from footstep_opt.cli.tune import _relative_out

    monkeypatch.chdir(tmp_path)
    out = str(tmp_path / "runs" / "tune")
    assert _relative_out(["tune", "--out", out, "--workers", "2"]) == [
        "tune", "--out", os.path.join("runs", "tune"), "--workers", "2",
    ]  # fmt: skip
    assert _relative_out(["tune", f"--out={out}"]) == [
        "tune",
        "--out=" + os.path.join("runs", "tune"),
    ]
    shipped = json.loads(
        (resources.files("footstep_opt") / "data" / "alip_qp_tuned.json").read_text()
    )
    assert not os.path.isabs(shipped["protocol"]["command"].split("--out ")[1].split()[0])
