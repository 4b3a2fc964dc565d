"""The stone-field footprint figure and its plan switches."""

from __future__ import annotations

from pathlib import Path

import pytest

from footstep_opt.analysis.field_figures import PlanRecorder, plan_switches, plot_field_plans
from footstep_opt.planner import make_planner
from footstep_opt.rom.simulator import ROMSimulator
from footstep_opt.stone_field import random_field
from footstep_opt.terrain import make_course


def test_plan_switches_compare_the_same_planned_step() -> None:
    calls = [
        (6, 0.0, [3, 4, 5, 6]),
        (6, 0.04, [3, 4, 7, 6]),  # step 8 switches from 5 to 7
        (7, 0.0, [4, 7, 6, 9]),  # same plan, shifted: no switch
        (7, 0.04, None),  # a plan without stones changes nothing
        (7, 0.08, [2, 7, 6, 9]),  # step 7 switches from 4 to 2
    ]
    assert plan_switches(calls) == [(6, 0.04, 8, 5, 7), (7, 0.08, 7, 4, 2)]


@pytest.mark.closed_loop
def test_the_figure_of_a_field_episode_is_written(tmp_path: Path) -> None:
    course = random_field(2)
    rec = PlanRecorder(make_planner("mpc", "ipopt", approach="self"))
    res = ROMSimulator().run(course, rec, seed=2)
    assert rec.choices and all(c[2] is not None for c in rec.choices if c[0] >= 6)
    paths = plot_field_plans(course, [res], tmp_path / "f", [rec.choices], ["greedy"])
    assert [p.suffix for p in paths] == [".png", ".pdf"] and all(p.stat().st_size for p in paths)
    with pytest.raises(TypeError):
        plot_field_plans(make_course("II"), [res], tmp_path / "g")
    with pytest.raises(ValueError):
        plot_field_plans(course, [], tmp_path / "h")
