"""Full-preview viability oracle: verdicts, certificates, plan validity, ROM replay, files."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from footstep_opt.alip import ALIPParams, step_map, z_bounds_x, z_bounds_y
from footstep_opt.analysis import viability as V
from footstep_opt.rom import ROMOptions, ROMSimulator
from footstep_opt.terrain import Course, build_course, make_course
from footstep_opt.types import PlannerInput, StepPlan

P = ALIPParams()


def _check_plan(course: Course, T: np.ndarray, td: np.ndarray, z: np.ndarray, factor: float):
    """Step-by-step rollout of (10), boxes and z bounds of a returned plan."""
    n = course.n_steps
    assert T.shape == (n,) and td.shape == (n, 2) and z.shape == (n + 1, 2)
    assert np.all(T >= P.T_min - 1e-9) and np.all(T <= P.T_max + 1e-9)
    np.testing.assert_allclose(z[0], V.initial_dcm(course, P), atol=1e-15)
    np.testing.assert_allclose(
        z[0], ROMSimulator().dcm(ROMSimulator().initial_state(course)), atol=1e-15
    )
    prev = np.asarray(course.initial_stance, dtype=float)
    for i, tg in enumerate(course.targets):
        u = td[i] - prev
        np.testing.assert_allclose(z[i + 1], step_map(z[i], P.sigma(T[i]), u), atol=1e-9)
        if not (course.flat and tg.is_stone):
            assert tg.contains(td[i], tol=1e-6), (i, td[i], tg.center)
        f = factor if i < n else 1.0
        lo, hi = V._z_box(P, course.swing_side(i), f)
        assert np.all(z[i] >= lo - 1e-6) and np.all(z[i] <= hi + 1e-6), (i, z[i])
        prev = td[i]
    lo = np.array([z_bounds_x(P)[0], z_bounds_y(P, course.swing_side(n))[0]])
    hi = np.array([z_bounds_x(P)[1], z_bounds_y(P, course.swing_side(n))[1]])
    assert np.all(z[n] >= lo - 1e-6) and np.all(z[n] <= hi + 1e-6)
    # open-loop rollout over the first steps (further on, (10) amplifies rounding by sigma^k)
    zr = np.asarray(z[0])
    for i in range(8):
        u = td[i] - (course.initial_stance if i == 0 else td[i - 1])
        zr = step_map(zr, P.sigma(T[i]), u)
    np.testing.assert_allclose(zr, z[8], atol=1e-6)


@pytest.mark.parametrize(
    "course",
    [make_course("I", L=0.4, W=0.15), make_course("I", L=0.55, W=-0.15), make_course("flat")],
    ids=["I-0.4", "I-0.55", "flat"],
)
def test_constant_profiles_viable_with_small_rmse(course: Course) -> None:
    r = V.viability_for_course(course)
    assert r.viable and r.viable_strict and r.certified and r.certified_strict
    assert r.status == "viable"
    assert r.rmse_m < 1e-3 and r.rmse_strict_m < 1e-3
    _check_plan(course, r.T, r.touchdowns, r.z, 3.0)
    _check_plan(course, r.T_strict, r.touchdowns_strict, r.z_strict, 1.0)


def test_random_profile_plan_is_valid() -> None:
    c = make_course("III", seed=4)
    r = V.viability_for_course(c)
    assert r.viable
    _check_plan(c, r.T, r.touchdowns, r.z, 3.0)
    _check_plan(c, r.T_strict, r.touchdowns_strict, r.z_strict, 1.0)


class _Replay:
    """Plays an oracle plan in the ROM loop: at each step start it aims at the planned next
    initial DCM with the planned duration (rounded to the tick): ``u = e^(lambda T) z0 - z+``.
    """

    name = "replay"

    def __init__(self, res: V.ViabilityResult, dt: float):
        self.r, self.dt = res, dt

    def reset(self, course: Course) -> None:
        self.cache: dict[int, StepPlan] = {}

    def plan(self, inp: PlannerInput) -> StepPlan:
        k = inp.step
        if k not in self.cache:
            z0 = inp.xi * np.exp(-P.lam * inp.t)
            T = round(self.r.T[k] / self.dt) * self.dt
            u = np.exp(P.lam * T) * z0 - self.r.z[k + 1]
            self.cache[k] = StepPlan(inp.stance_world + u, T, u[None], np.array([T]), u[None])
        return self.cache[k]


@pytest.mark.closed_loop
@pytest.mark.parametrize(
    "course",
    [make_course("II", seed=3), make_course("IV", seed=11), make_course("I", L=0.55, W=0.15)],
    ids=["II-3", "IV-11", "I-0.55"],
)
def test_oracle_plan_crosses_course_in_rom_loop(course: Course) -> None:
    """The plan is a real crossing: replayed in the ROM loop (10 us tick so the rounding of
    T is negligible) it completes the episode under the loop's own failure rules."""
    r = V.viability_for_course(course)
    sim = ROMSimulator(options=ROMOptions(dt=1e-5, trace_dt=None))
    ep = sim.run(course, _Replay(r, 1e-5))
    assert ep.summary["completed"], ep.summary["failure"]
    assert ep.summary["max_err_m"] < r.rmse_m * np.sqrt(course.n_stones) + 1e-3


@pytest.mark.parametrize("L", [6.0])
def test_impossible_forward_steps_certified_by_intervals(L: float) -> None:
    c = build_course("huge", np.full(10, L), np.zeros(10), reach_check=False)
    r = V.viability_for_course(c)
    assert not r.viable and not r.viable_strict
    assert r.certified and r.certified_strict
    assert r.status == "infeasible (certified: interval)"
    assert np.isnan(r.rmse_m) and np.all(np.isnan(r.T))


def test_strict_differs_from_rom_rule() -> None:
    """L = 2.5 m steps fit the widened (ROM) bounds but not the paper's (24)."""
    c = build_course("big", np.full(10, 2.5), np.zeros(10), reach_check=False)
    r = V.viability_for_course(c)
    assert r.viable and not r.viable_strict and r.certified_strict
    _check_plan(c, r.T, r.touchdowns, r.z, 3.0)


def test_lateral_jump_certified_by_relaxation() -> None:
    """One approach step then a stone 1.1 m ahead and 0.92 m to the right: intervals alone
    do not prove it, the McCormick LP's Farkas certificate does."""
    c = build_course("jump", [1.1], [-0.64], approach_steps=1, reach_check=False)
    prob = V._problem(c, P, 3.0)
    assert V._intervals(prob) is not None
    r = V.viability_for_course(c)
    assert not r.viable and r.certified
    assert r.status == "infeasible (certified: relaxation)"


def test_lateral_jump_too_wide_not_viable() -> None:
    c = build_course("wide", np.full(5, 0.3), [0.0, 0.0, 3.0, 0.0, 0.0], reach_check=False)
    r = V.viability_for_course(c)
    assert not r.viable and r.certified


@pytest.mark.parametrize("seed", range(4))
def test_relaxation_never_certifies_a_viable_course(seed: int) -> None:
    for course in (make_course("II", seed=seed), make_course("I", L=0.2, W=-0.15)):
        for fac in (3.0, 1.0):
            prob = V._problem(course, P, fac)
            iv = V._intervals(prob)
            assert iv is not None
            assert not V._relaxation_infeasible(prob, *iv)


def test_deterministic() -> None:
    c = make_course("IV", seed=5)
    a = V.viability_for_course(c)
    V._SOLVERS.clear()  # a freshly built solver gives the same answer
    b = V.viability_for_course(make_course("IV", seed=5))
    assert a.viable == b.viable and a.status == b.status
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.touchdowns, b.touchdowns)
    assert a.rmse_m == b.rmse_m


def test_run_viability_csv(tmp_path: Path) -> None:
    res = V.run_viability("II", range(0, 6), tmp_path, progress=False)
    with (tmp_path / "viability.csv").open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == V.VIABILITY_COLUMNS
    assert rows[0][:3] == ["seed", "viable", "rmse_m"]
    assert [int(r[0]) for r in rows[1:]] == list(range(6))
    assert [r[1] for r in rows[1:]] == [str(int(x.viable)) for x in res]
    back = V.read_viability_csv(tmp_path / "viability.csv")
    assert [b["viable"] for b in back] == [x.viable for x in res]


def test_run_viability_parallel_matches_serial(tmp_path: Path) -> None:
    a = V.run_viability("III", range(3), tmp_path / "a", workers=1, progress=False)
    b = V.run_viability("III", range(3), tmp_path / "b", workers=2, progress=False)
    assert [x.viable for x in a] == [x.viable for x in b]
    np.testing.assert_allclose([x.rmse_m for x in a], [x.rmse_m for x in b], atol=1e-12)
    assert (
        (tmp_path / "b" / "viability.csv")
        .read_text()
        .splitlines()[0]
        .startswith("seed,viable,rmse_m")
    )


def test_known_pushes_enter_the_oracle_and_reactive_recovery():
    """With the pushes known in advance the push test is crossable; reacting only once
    pushed, the Table II backward push (-150 N) is not recoverable from the nominal gait
    on L = 0.4 stones, while the forward one (+150 N) is."""
    from footstep_opt.analysis.viability import push_offsets, push_recoverable

    course = make_course("push")
    e = push_offsets(course, ALIPParams())
    assert np.count_nonzero(np.any(e != 0, axis=1)) == 4
    assert e[course.course_step(10), 0] < 0 < e[course.course_step(5), 0]
    assert V.viability_for_course(course).viable
    assert push_recoverable((150.0, 0.0), side=1).viable
    assert push_recoverable((-100.0, 0.0), side=-1).viable
    assert not push_recoverable((-150.0, 0.0), side=-1).viable
