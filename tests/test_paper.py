"""The paper command on a small config (ROM loop): tables and figures are written."""

import csv

import pytest

from footstep_opt.cli import main
from footstep_opt.experiments.paper import ConfigError, default_config, load_config


def test_packaged_config_lists_the_paper_experiments():
    exps = load_config(default_config(), "rom")
    names = {e.name for e in exps}
    assert {"II", "III", "IV", "push"} <= names
    cases = [e for e in exps if e.spec.profile == "I" and not e.name.endswith("_khadiv")]
    assert len(cases) == 12  # six cases x two planners
    assert {(e.spec.L, e.spec.W) for e in cases} == {
        (L, W) for L in (0.2, 0.4, 0.55) for W in (-0.15, 0.15)
    }
    # the Khadiv-ratio sensitivity rows run the old QP weights, beside the tuned default
    khadiv = [e for e in exps if e.name.endswith("_khadiv")]
    assert khadiv and all(e.spec.planner == "qp" and e.spec.qp_weights == "khadiv" for e in khadiv)
    assert all(
        e.spec.qp_weights == "tuned" for e in exps if e.spec.planner == "qp" and e not in khadiv
    )
    ankle = {e.name for e in exps if e.spec.ankle}
    assert ankle == {"III_ankle", "push_ankle"}  # the rest is the paper's zero-ankle setting
    assert [e.figure for e in exps if e.spec.profile == "push"] == ["", "", "fig8", "fig8"]


def test_ankle_key_must_be_a_boolean(tmp_path):
    cfg = tmp_path / "bad_ankle.toml"
    cfg.write_text("[[experiment]]\nname = 'x'\nprofile = 'II'\nankle = 'yes'\n")
    with pytest.raises(ConfigError, match="ankle"):
        load_config(cfg, "rom")


@pytest.mark.closed_loop
def test_paper_command_on_a_small_config(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(
        'planners = ["mpc", "qp"]\nbackend = "sqp-osqp"\n'
        '[[experiment]]\nname = "I_L0.20_W-0.15"\nprofile = "I"\nL = 0.2\nW = -0.15\n'
        'steps = 4\nfigure = "fig4"\npaper = { mpc = "completed", qp = "completed" }\n'
        '[[experiment]]\nname = "II"\nprofile = "II"\nsteps = 4\nfigure = "fig5"\n'
    )
    out = tmp_path / "paper"
    assert (
        main(["paper", "--sim", "rom", "--config", str(cfg), "--workers", "2", "--out", str(out)])
        == 0
    )
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 4 and {r["planner"] for r in rows} == {"ALIP-MPC", "ALIP-QP (tuned)"}
    for name in ("fig4_rmse", "fig5_footprints_II", "fig6_timing_II"):
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / f"{name}.pdf").exists()


def test_bad_config_is_an_error(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[[experiment]]\nprofile = 'II'\n")
    with pytest.raises(ConfigError, match="needs 'name'"):
        load_config(cfg, "rom")
