"""The MPC's step weights ``beta^k = base^(4-k)`` (``--beta-base``; docs/results.md)."""

import numpy as np
import pytest

from footstep_opt.experiments.spec import EpisodeSpec, run_spec
from footstep_opt.planner import MPCPlanner, PlannerOptions
from footstep_opt.terrain import make_course
from footstep_opt.types import PlannerInput


def _instance_beta(base: float, horizon: int = 4) -> np.ndarray:
    course = make_course("II", 1000)
    pl = MPCPlanner("ipopt", PlannerOptions(horizon=horizon, beta_base=base))
    pl.reset(course)
    inp = PlannerInput(8, 0.0, course.targets[7].center, np.array([0.09, 0.045]), 1)
    return np.asarray(pl.build_instance(inp).beta, dtype=float)


@pytest.mark.parametrize("base", [10.0, 0.5])
def test_the_planner_weighs_step_k_by_base_to_the_4_minus_k(base):
    beta = _instance_beta(base, horizon=4)
    np.testing.assert_allclose(beta, base ** (4.0 - np.arange(1, 5)))
    # the paper's base puts the first step first; a base below 1 the last
    assert (np.diff(beta) < 0).all() if base > 1 else (np.diff(beta) > 0).all()


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_base_that_is_not_a_positive_number_is_refused(bad):
    with pytest.raises(ValueError, match="beta-base"):
        PlannerOptions(beta_base=bad)


@pytest.mark.closed_loop
def test_a_lower_base_survives_a_push_that_the_papers_base_loses():
    """Tuning course of footstep_studies/planner_beta.py ("straight", seed 1000: Profile I at
    L = 0.4, W = 0 with two random 50-100 N pushes). With the paper's base the MPC lets the
    step times alternate between their bounds after the push and leaves the viability
    bounds; with the base the study chose it crosses."""
    spec = dict(
        sim="rom", profile="I", L=0.4, W=0.0, seed=1000, pushes="random:2:50:100",
        planner="mpc", backend="ipopt",
    )  # fmt: skip
    paper = run_spec(EpisodeSpec(beta_base=10.0, **spec)).summary
    tuned = run_spec(EpisodeSpec(beta_base=0.5, **spec)).summary
    assert not paper["completed"] and "viability" in paper["failure"]["reason"]
    assert tuned["completed"] and tuned["rmse_m"] < 0.05


def test_the_default_is_the_tuned_base_and_the_paper_preset_keeps_ten():
    from footstep_opt.planner import BEST_BETA_BASE, PAPER_BETA_BASE

    assert PlannerOptions().beta_base == BEST_BETA_BASE == 0.5
    assert PlannerOptions.preset("paper").beta_base == PAPER_BETA_BASE == 10.0
    # an explicit base still wins over the preset's
    assert PlannerOptions.preset("paper", beta_base=0.5).beta_base == 0.5


def test_the_approach_and_the_one_step_qp_keep_the_papers_base():
    """The reference approach is part of the course (every planner meets the first stone
    from the same state, whatever the planner defaults), and at N = 1 the base only scales
    the QP's cost: both keep the paper's 10, so neither moves with the MPC's default."""
    from footstep_opt.planner import PAPER_BETA_BASE, make_planner

    mpc = make_planner("mpc", "ipopt", 4)
    assert mpc.planner.options.beta_base == 0.5
    assert mpc.reference.options.beta_base == PAPER_BETA_BASE
    qp = make_planner("qp", horizon=1, beta_base=0.5)
    assert qp.planner.options.beta_base == PAPER_BETA_BASE
    np.testing.assert_allclose(qp.planner._beta, [1000.0])


def test_the_calibration_planners_keep_the_shipped_models_base():
    """The shipped model was calibrated with the paper's base; calibrate's planners keep it
    unless asked (calibrate --beta-base), so a planner default does not move the model."""
    import inspect

    from footstep_opt.experiments import calibrate as cal

    assert cal.CAL_BETA_BASE == 10.0
    for fn in (cal.calibrate, cal.collect, cal.track):
        assert inspect.signature(fn).parameters["beta_base"].default == cal.CAL_BETA_BASE


@pytest.mark.parametrize("bad", ["0", "-2", "nan"])
def test_calibrate_refuses_a_bad_base(bad, tmp_path, capsys):
    from footstep_opt.cli import main

    assert main(["calibrate", "--beta-base", bad, "--out", str(tmp_path / "m.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --beta-base")
    assert not (tmp_path / "m.toml").exists()
