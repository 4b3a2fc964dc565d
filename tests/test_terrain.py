"""Stepping-stone courses: geometry, profile statistics, reproducibility, profile files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from footstep_opt.terrain import (
    APPROACH_HALF_SIZE,
    STEP_WIDTH,
    STONE_HALF_SIZE,
    Course,
    ProfileError,
    Push,
    build_course,
    list_profile_files,
    load_profile,
    make_course,
    profile_I_cases,
)

W_STEP = STEP_WIDTH


def _check_layout(c: Course) -> None:
    """Every target follows p^k = p^(k-1) + [L, side w + W] with alternating sides."""
    prev = c.initial_stance
    for i, t in enumerate(c.targets):
        assert t.index == i
        assert t.side == (1 if i % 2 == 0 else -1)
        n_in = c.approach_steps + c.n_stones
        assert t.is_stone == (c.approach_steps <= i < n_in)
        assert t.is_exit == (i >= n_in)
        np.testing.assert_allclose(t.center, prev + [t.L, t.side * W_STEP + t.W], atol=1e-12)
        prev = t.center


def test_initial_stance_and_approach() -> None:
    c = make_course("II", seed=0)
    np.testing.assert_allclose(c.initial_stance, [0.0, -0.14])
    np.testing.assert_allclose(c.initial_swing_foot, [0.0, 0.14])
    assert c.first_swing_side == 1
    assert c.approach_steps == 6
    ap = c.targets[:6]
    np.testing.assert_allclose([t.L for t in ap], [0.1, 0.2, 0.3, 0.3, 0.3, 0.3])
    np.testing.assert_allclose([t.center[0] for t in ap], [0.1, 0.3, 0.6, 0.9, 1.2, 1.5])
    np.testing.assert_allclose([t.center[1] for t in ap], [0.14, -0.14] * 3)
    for t in ap:
        assert not t.is_stone
        np.testing.assert_allclose(t.half_size, APPROACH_HALF_SIZE)
    for t in c.stones:
        np.testing.assert_allclose(t.half_size, STONE_HALF_SIZE)
    _check_layout(c)
    # first stone is a left-foot stone placed from the last approach target
    s1 = c.stones[0]
    assert s1.side == 1
    np.testing.assert_allclose(s1.center, ap[-1].center + [c.L[0], W_STEP + c.W[0]])


def test_exit_steps_follow_the_last_stone() -> None:
    """Two exit steps onto approach-size boxes: 0.2 m, then the feet side by side."""
    c = make_course("II", seed=3)
    assert c.exit_steps == 2 and c.n_steps == c.approach_steps + c.n_stones + 2
    last, e1, e2 = c.targets[-3], c.targets[-2], c.targets[-1]
    assert last.is_stone and e1.is_exit and e2.is_exit
    np.testing.assert_allclose(e1.center, last.center + [0.2, e1.side * W_STEP])
    np.testing.assert_allclose(e2.center, e1.center + [0.0, e2.side * W_STEP])
    for t in (e1, e2):
        np.testing.assert_allclose(t.half_size, APPROACH_HALF_SIZE)
    assert [c.failure_step(i) for i in (0, 5, 6, 37, 38, 39, 40)] == [0, 0, 1, 32, 33, 34, 34]
    assert c.exit_index(37) is None and c.exit_index(38) == 1 and c.exit_index(39) == 2
    # truncation lays the exit out after the new last stone
    t = c.truncated(3)
    assert t.n_steps == 6 + 3 + 2 and t.targets[-2].is_exit
    e = t.targets[-2]
    np.testing.assert_allclose(e.center, t.targets[-3].center + [0.2, e.side * W_STEP])
    # a profile may turn the exit off
    n = build_course("x", [0.3], [0.0], exit_steps=0)
    assert n.n_steps == 7 and not n.exit_targets
    with pytest.raises(ProfileError, match="exit_steps"):
        build_course("x", [0.3], [0.0], exit_steps=-1)


@pytest.mark.parametrize("name", ["I", "II", "III", "IV", "push", "flat"])
def test_every_profile_lays_out(name: str) -> None:
    c = make_course(name, seed=5)
    _check_layout(c)
    n = {"push": 24, "flat": 20}.get(name, 32)
    assert c.n_stones == n == len(c.stones) == len(c.W)
    assert c.n_steps == n + 6 + 2  # approach, stones, exit
    assert c.flat == (name == "flat")


def test_stone_index_mapping() -> None:
    c = make_course("I")
    assert [c.stone_index(i) for i in range(8)] == [None] * 6 + [1, 2]
    assert c.stone_index(37) == 32 and c.stone_index(38) is None
    assert c.course_step(1) == 6 and c.course_step(32) == 37
    for k in (1, 17, 32):
        assert c.stone_index(c.course_step(k)) == k
    with pytest.raises(IndexError):
        c.course_step(33)


def test_profile_II_statistics_and_seed() -> None:
    a, b, d = make_course("II", 3), make_course("II", 3), make_course("II", 4)
    np.testing.assert_array_equal(a.L, b.L)
    np.testing.assert_array_equal(a.W, b.W)
    assert not np.array_equal(a.L, d.L)
    Ls = np.concatenate([make_course("II", s).L for s in range(50)])
    Ws = np.concatenate([make_course("II", s).W for s in range(50)])
    assert Ls.min() >= 0.2 and Ls.max() <= 0.5
    assert Ws.min() >= -0.15 and Ws.max() <= 0.15
    # uniform: mean and std of U[a, b] (1600 samples)
    assert abs(Ls.mean() - 0.35) < 0.01
    assert abs(Ls.std() - 0.3 / np.sqrt(12)) < 0.01
    assert abs(Ws.mean()) < 0.01
    # documented draw order: L then W from default_rng(seed)
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(a.L, rng.uniform(0.2, 0.5, 32))
    np.testing.assert_array_equal(a.W, rng.uniform(-0.15, 0.15, 32))


def test_profile_III_and_IV_patterns() -> None:
    c3 = make_course("III", seed=1)
    np.testing.assert_array_equal(c3.L, [0.2] * 8 + [0.5] * 8 + [0.2] * 8 + [0.5] * 8)
    assert np.all(np.abs(c3.W) <= 0.15) and np.std(c3.W) > 0.03
    c4 = make_course("IV", seed=1)
    np.testing.assert_array_equal(c4.W, [-0.1] * 8 + [0.1] * 8 + [-0.1] * 8 + [0.1] * 8)
    assert np.all((c4.L >= 0.2) & (c4.L <= 0.5)) and np.std(c4.L) > 0.03
    assert not np.array_equal(make_course("IV", 2).L, c4.L)
    np.testing.assert_array_equal(make_course("III", 7).W, make_course("III", 7).W)


def test_profile_I() -> None:
    cases = profile_I_cases()
    assert len(cases) == 6 and len(set(cases)) == 6
    assert {L for L, _ in cases} == {0.2, 0.4, 0.55}
    assert {W for _, W in cases} == {-0.15, 0.15}
    for L, W in cases:
        c = make_course("I", L=L, W=W)
        assert c.n_stones == 32
        np.testing.assert_array_equal(c.L, L)
        np.testing.assert_array_equal(c.W, W)
        _check_layout(c)
    d = make_course("I")
    assert d.L[0] == 0.4 and d.W[0] == 0.15
    assert make_course("I", seed=1).L.tolist() == d.L.tolist()  # seed ignored


def test_push_profile() -> None:
    c = make_course("push")
    assert c.n_stones == 24
    np.testing.assert_array_equal(c.L, 0.4)
    np.testing.assert_array_equal(c.W, 0.0)
    table = [(p.step, p.force, p.t_start, p.t_end) for p in c.pushes]
    assert table == [
        (5, (150.0, 0.0), 0.1, 0.2),
        (10, (-150.0, 0.0), 0.1, 0.2),
        (15, (0.0, 75.0), 0.1, 0.2),
        (20, (0.0, -75.0), 0.1, 0.2),
    ]
    # the push of stone 5 acts during course step 6 + 5 - 1 = 10
    assert c.pushes_at(10) == [c.pushes[0]]
    assert c.pushes_at(9) == [] and c.pushes_at(4) == []


def test_flat_profile() -> None:
    c = make_course("flat")
    assert c.flat and c.n_stones == 20
    np.testing.assert_array_equal(c.L, 0.3)
    np.testing.assert_array_equal(c.W, 0.0)
    c2 = make_course("flat", L=0.2, W=0.05)
    np.testing.assert_array_equal(c2.L, 0.2)
    np.testing.assert_array_equal(c2.W, 0.05)


def test_truncated() -> None:
    c = make_course("push").truncated(12)
    assert c.n_stones == 12 and c.n_steps == 18 + 2  # and the exit
    assert [p.step for p in c.pushes] == [5, 10]
    with pytest.raises(ProfileError, match="steps"):
        c.truncated(13)


def test_unknown_and_misused_names() -> None:
    with pytest.raises(ProfileError, match="unknown profile 'V'"):
        make_course("V")
    with pytest.raises(ProfileError, match="L/W"):
        make_course("II", L=0.3)
    assert issubclass(ProfileError, ValueError)
    assert make_course("ii", 2).name == "II"


def test_crossing_legs_rejected() -> None:
    with pytest.raises(ProfileError, match=r"W\[0\].*cross"):
        make_course("I", L=0.3, W=-0.2)  # first stone is a left stone: 0.28 - 0.2 < 0.1
    with pytest.raises(ProfileError, match=r"W\[1\].*cross"):
        build_course("x", [0.3, 0.3], [0.0, 0.2])  # right stone: -0.28 + 0.2
    build_course("ok", [0.3, 0.3], [-0.18, 0.18])  # exactly at the limit


def test_bad_pushes_rejected() -> None:
    with pytest.raises(ProfileError, match=r"push\[0\]\.step.*does not exist"):
        build_course("x", [0.3] * 3, [0.0] * 3, pushes=[Push(4, (1.0, 0.0))])
    with pytest.raises(ProfileError, match=r"push\[0\]\.t_end"):
        build_course("x", [0.3] * 3, [0.0] * 3, pushes=[Push(1, (1.0, 0.0), 0.2, 0.2)])


# ---------------------------------------------------------------------------------------
# Profile files
# ---------------------------------------------------------------------------------------


def test_shipped_profiles_load() -> None:
    names = list_profile_files()
    assert {"zigzag", "push_example"} <= set(names)
    for n in names:
        c = make_course(n)
        _check_layout(c)
    pe = make_course("push_example")
    assert [p.step for p in pe.pushes] == [4, 8]


def test_profile_file_roundtrip(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(
        'name = "mine"\nL = [0.3, 0.35, 0.25]\nW = [0.05, -0.05, 0]\napproach_steps = 4\n'
        "[[push]]\nstep = 2\nforce = [100, -20.5]\nt_start = 0.05\nt_end = 0.15\n"
    )
    c = make_course(str(f))
    assert c.name == "mine" and c.approach_steps == 4 and c.n_steps == 7 + 2
    f.write_text(f.read_text().replace("approach_steps = 4", "approach_steps = 4\nexit_steps = 0"))
    assert make_course(str(f)).n_steps == 7
    np.testing.assert_allclose(c.L, [0.3, 0.35, 0.25])
    assert c.pushes == [Push(2, (100.0, -20.5), 0.05, 0.15)]
    assert load_profile(f).name == "mine"
    _check_layout(c)


BAD_FILES = {
    "missing name": ("L = [0.3]\nW = [0.0]\n", "name"),
    "missing L": ('name = "x"\nW = [0.0]\n', "L: missing"),
    "missing W": ('name = "x"\nL = [0.3]\n', "W: missing"),
    "unequal": ('name = "x"\nL = [0.3, 0.3]\nW = [0.0]\n', "unequal lengths"),
    "non-numeric": ('name = "x"\nL = [0.3, "a"]\nW = [0.0, 0.0]\n', r"L\[1\]"),
    "bool": ('name = "x"\nL = [0.3]\nW = [true]\n', r"W\[0\]"),
    "scalar L": ('name = "x"\nL = 0.3\nW = [0.0]\n', "L: must be an array"),
    "crossing": ('name = "x"\nL = [0.3]\nW = [-0.25]\n', r"W\[0\].*cross"),
    "push step": (
        'name = "x"\nL = [0.3]\nW = [0.0]\n[[push]]\nstep = 2\nforce = [1, 0]\n',
        r"push\[0\]\.step",
    ),
    "push times": (
        'name = "x"\nL = [0.3]\nW = [0.0]\n[[push]]\nstep = 1\nforce = [1, 0]\n'
        "t_start = 0.2\nt_end = 0.1\n",
        r"push\[0\]\.t_end",
    ),
    "push force": (
        'name = "x"\nL = [0.3]\nW = [0.0]\n[[push]]\nstep = 1\nforce = [1]\n',
        r"push\[0\]\.force",
    ),
    "approach": ('name = "x"\nL = [0.3]\nW = [0.0]\napproach_steps = -1\n', "approach_steps"),
    "unknown": ('name = "x"\nL = [0.3]\nW = [0.0]\nLL = 1\n', "LL: unknown field"),
    "syntax": ('name = "x"\nL = [0.3,\n', "TOML syntax error"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_profile_files_name_the_field(tmp_path: Path, case: str) -> None:
    text, pattern = BAD_FILES[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ProfileError, match=pattern) as ei:
        make_course(str(f))
    msg = str(ei.value)
    assert str(f) in msg and "\n" not in msg.split(": TOML syntax error")[0]
    assert ei.value.__cause__ is None  # one clear message, no chained traceback


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match="cannot read"):
        make_course(str(tmp_path / "nope.toml"))
