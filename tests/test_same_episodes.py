"""``footstep_studies.same_episodes``: which field differences make two episodes differ."""

from footstep_studies.same_episodes import _field_diffs


def test_a_missing_trial_is_trial_zero_and_other_trials_differ() -> None:
    old = {"rmse_m": 0.012, "wall_s": 3.0}  # written before the trial field
    assert _field_diffs(old, {**old, "trial": 0, "wall_s": 9.0}, "") == []
    assert _field_diffs({**old, "trial": ""}, {**old, "trial": "0"}, "") == []
    assert _field_diffs(old, {**old, "trial": 1}, "") == ["trial: None != 1"]


def test_a_simulation_field_differs_and_a_machine_field_does_not() -> None:
    a = {"rmse_m": 0.012, "solve_ms": {"median": 1.0}, "realtime_factor": 1.0}
    b = {"rmse_m": 0.013, "solve_ms": {"median": 2.0}, "realtime_factor": 2.0}
    assert _field_diffs(a, b, "summary.") == ["summary.rmse_m: 0.012 != 0.013"]
