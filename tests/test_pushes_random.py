"""``--pushes random:K:FMIN:FMAX``: seeded random pushes on both simulators."""

import math

import numpy as np
import pytest

from footstep_opt.cli import main
from footstep_opt.experiments.spec import EpisodeSpec, course_for
from footstep_opt.terrain import ProfileError, make_course, parse_pushes, random_pushes


def test_pushes_follow_the_spec_and_the_seed():
    ps = random_pushes("random:3:25:100", 32, seed=4)
    assert len(ps) == 3
    steps = [p.step for p in ps]
    assert steps == sorted(set(steps)) and 2 <= steps[0] and steps[-1] <= 31
    for p in ps:
        assert 25 - 1e-9 <= math.hypot(*p.force) <= 100 + 1e-9
        assert (p.t_start, p.t_end) == pytest.approx((0.1, 0.2))
    again = random_pushes("random:3:25:100", 32, seed=4)
    assert [(p.step, p.force) for p in again] == [(p.step, p.force) for p in ps]
    other = random_pushes("random:3:25:100", 32, seed=5)
    assert [(p.step, p.force) for p in other] != [(p.step, p.force) for p in ps]


def test_directions_and_magnitudes_cover_their_ranges():
    ps = [p for s in range(200) for p in random_pushes("random:2:25:100", 32, s)]
    ang = np.array([math.atan2(p.force[1], p.force[0]) for p in ps])
    mag = np.array([math.hypot(*p.force) for p in ps])
    assert np.histogram(ang, bins=4, range=(-math.pi, math.pi))[0].min() > 60
    assert mag.min() < 30 and mag.max() > 95


def test_spec_adds_the_same_pushes_for_both_simulators():
    a = course_for(EpisodeSpec(sim="rom", profile="II", seed=3, pushes="random:2:25:100"))
    b = course_for(EpisodeSpec(sim="mujoco", profile="II", seed=3, pushes="random:2:25:100"))
    assert a.pushes == b.pushes and len(a.pushes) == 2
    assert not make_course("II", 3).pushes
    key = EpisodeSpec(profile="II", seed=3).key()
    assert EpisodeSpec(profile="II", seed=3, pushes="random:2:25:100").key() != key


@pytest.mark.parametrize(
    "text", ["random:2:25", "random:x:1:2", "random:2:100:25", "random:0:1:2", "fixed:1:2:3"]
)
def test_malformed_specs_are_one_line_errors(text, capsys, tmp_path):
    with pytest.raises(ProfileError):
        parse_pushes(text)
    assert main(["run", "--pushes", text, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --pushes:") and "\n" not in err


def test_too_many_pushes_for_the_course():
    with pytest.raises(ProfileError, match="distinct stones"):
        random_pushes("random:5:1:2", 4, 0)


@pytest.mark.closed_loop
def test_rom_episode_meets_its_pushes():
    from footstep_opt.experiments.spec import run_spec

    spec = EpisodeSpec(sim="rom", profile="flat", seed=1, pushes="random:2:60:60")
    res = run_spec(spec)
    course = course_for(spec)
    pushed = {p.step for p in course.pushes}
    res_by_stone = {r.stone: r for r in res.stone_steps}
    # the pushed steps' initial DCM of the next step departs from the ALIP map
    for k in pushed:
        if k + 1 in res_by_stone:
            r = res_by_stone[k + 1]
            assert math.hypot(r.model_res_x, r.model_res_y) > 1e-3
    quiet = [r for r in res.stone_steps[2:] if r.stone - 1 not in pushed]
    assert max(math.hypot(r.model_res_x, r.model_res_y) for r in quiet) < 1e-9
