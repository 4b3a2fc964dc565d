"""Stone fields: the random generator, the TOML format, landing and goal rules."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from footstep_opt.stone_field import (
    FIELD_EXIT_STEPS,
    FieldCourse,
    field_course,
    field_to_toml,
    random_field,
)
from footstep_opt.terrain import ProfileError, load_profile, make_course

SIMPLE = """
name = "two_stones"
kind = "field"
goal_x = 2.5

[[stone]]
center = [1.8, 0.14]
half = [0.1, 0.05]

[[stone]]
center = [2.1, -0.14]
half = [0.1, 0.05]
"""


def test_the_random_field_is_a_function_of_its_seed() -> None:
    a, b, c = random_field(5), random_field(5), random_field(6)
    ca = np.array([s.center for s in a.stones_field])
    assert np.array_equal(ca, np.array([s.center for s in b.stones_field]))
    assert not np.array_equal(ca[: len(c.stones_field)], [s.center for s in c.stones_field])


@pytest.mark.parametrize("seed", range(6))
def test_random_stones_lie_between_the_strips_and_do_not_overlap(seed: int) -> None:
    f = random_field(seed)
    assert isinstance(f, FieldCourse) and f.seed == seed
    lo = np.array([s.lower for s in f.stones_field])
    hi = np.array([s.upper for s in f.stones_field])
    assert np.all(lo[:, 0] >= f.start_strip.upper[0]) and np.all(hi[:, 0] <= f.goal_x)
    for i in range(len(lo)):
        for j in range(i):
            apart = (lo[i] >= hi[j]) | (lo[j] >= hi[i])
            assert np.any(apart), (i, j)
    # the gait: approach, field steps, exits; every exit foothold beyond the goal
    assert f.n_steps == f.approach_steps + f.n_stones + FIELD_EXIT_STEPS
    assert all(t.center[0] >= f.goal_x for t in f.exit_targets)


def test_the_profile_name_field_is_the_random_field() -> None:
    f = make_course("field", seed=3)
    assert [s.center.tolist() for s in f.stones_field] == [
        s.center.tolist() for s in random_field(3).stones_field
    ]
    with pytest.raises(ProfileError, match="L/W"):
        make_course("field", seed=3, L=0.3)
    with pytest.raises(ProfileError, match="seed"):
        make_course("field", seed=-1)


def test_a_field_file_loads_and_round_trips(tmp_path: Path) -> None:
    p = tmp_path / "f.toml"
    p.write_text(SIMPLE)
    f = load_profile(p)
    assert isinstance(f, FieldCourse) and f.name == "two_stones" and f.goal_x == 2.5
    assert [s.id for s in f.regions] == [0, 1, 2, 3]
    g = random_field(2)
    q = tmp_path / "g.toml"
    q.write_text(field_to_toml(g))
    h = make_course(str(q))
    assert np.allclose([s.center for s in h.stones_field], [s.center for s in g.stones_field])
    assert h.goal_x == g.goal_x and h.n_steps == g.n_steps


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda t: t.replace('goal_x = 2.5\n', ""), "goal_x: missing"),
        (lambda t: t.replace("half = [0.1, 0.05]", "half = [-0.1, 0.05]", 1), r"stone\[0\].half"),
        (lambda t: t.replace("center = [2.1, -0.14]", "center = [2.6, -0.14]"), r"stone\[1\]"),
        (lambda t: t + "\nwidth = 3\n", "width: unknown field"),
        (lambda t: t.replace('kind = "field"', 'kind = "maze"'), "kind"),
        (lambda t: t.replace("center = [1.8, 0.14]", 'center = "x"'), r"stone\[0\].center"),
        (lambda t: t + "\n[[push]]\nstep = 99\nforce = [1.0, 0.0]\n", r"push\[0\].step"),
    ],
)
def test_a_malformed_field_file_names_its_field(tmp_path: Path, edit, match: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(edit(SIMPLE))
    with pytest.raises(ProfileError, match=match):
        load_profile(p)


def test_landing_on_a_stone_a_strip_or_a_gap() -> None:
    f = field_course("t", [((1.8, 0.14), (0.1, 0.05))], 2.5)
    step = f.approach_steps  # the first field step
    ref, failed = f.landing(step, np.array([1.85, 0.16]), 1e-3)
    assert not failed and np.allclose(ref, [1.8, 0.14])
    ref, failed = f.landing(step, np.array([2.0, 0.16]), 1e-3)
    assert failed  # between the stone and the exit strip
    ref, failed = f.landing(step, np.array([2.6, -0.1]), 1e-3)
    assert not failed and np.allclose(ref, [2.6, -0.1])  # on the exit strip: no error
    ref, failed = f.landing(0, np.array([9.0, 9.0]), 1e-3)
    assert not failed  # approach steps are not checked


def test_the_goal_needs_both_feet_beyond_it() -> None:
    f = field_course("t", [((1.8, 0.14), (0.1, 0.05))], 2.5)
    assert f.goal_failure([np.array([2.6, 0.1]), np.array([2.7, -0.1])]) is None
    assert f.goal_failure([np.array([2.4, 0.1]), np.array([2.7, -0.1])]) == "goal not reached"
    assert f.goal_failure([np.array([2.7, -0.1])]) == "goal not reached"


def test_a_field_is_crossed_whole() -> None:
    with pytest.raises(ProfileError, match="crossed whole"):
        random_field(1).truncated(3)


def test_a_touchdown_beyond_the_legs_reach_fails() -> None:
    f = field_course("t", [((1.8, 0.14), (0.1, 0.05)), ((1.8, -0.14), (0.1, 0.05))], 2.5)
    step = f.approach_steps  # a left step
    assert f.swing_side(step) == 1
    stance = np.array([1.5, -0.14])
    assert f.landing(step, np.array([1.8, 0.14]), 1e-3, stance)[1] is None
    # onto the right lane: the legs would cross
    assert f.landing(step, np.array([1.8, -0.12]), 1e-3, stance)[1] == "beyond reach"
    # 0.6 m forward
    assert f.landing(step, np.array([1.8, 0.14]), 1e-3, stance - [0.3, 0.0])[1] == "beyond reach"
