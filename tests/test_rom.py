"""Reduced-order closed loop: exact integration, DCM growth, reset, pushes, episodes, files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from footstep_opt.alip import ALIPParams, alip_matrix, nominal_dcm_x
from footstep_opt.episode import STEPS_COLUMNS, SUMMARY_FIELDS
from footstep_opt.rom import (
    ROMOptions,
    ROMSimulator,
    force_matrix,
    run_episode,
    touchdown_reset,
    transition_matrices,
)
from footstep_opt.terrain import Course, Push, build_course, make_course
from footstep_opt.types import PlannerInput, StepPlan
from tests.helpers import CapturePointPlanner

P = ALIPParams()


# ---------------------------------------------------------------------------------------
# Test planners
# ---------------------------------------------------------------------------------------


class OpenLoopPlanner:
    """Lands on every target centre after a fixed duration T, ignoring the state."""

    name = "open-loop"

    def __init__(self, T: float = 0.5):
        self.T = T

    def reset(self, course: Course) -> None:
        self.course = course

    def plan(self, inp: PlannerInput) -> StepPlan:
        c = self.course.targets[inp.step].center
        return StepPlan(c.copy(), self.T, np.zeros((1, 2)), np.array([self.T]), np.zeros((1, 2)))


# ---------------------------------------------------------------------------------------
# Exact integration, DCM, reset, push
# ---------------------------------------------------------------------------------------


def _rk4(s: np.ndarray, F: np.ndarray, t: float, n: int) -> np.ndarray:
    A, B = alip_matrix(P), force_matrix(P)
    h = t / n

    def f(x: np.ndarray) -> np.ndarray:
        return A @ x + B @ F

    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize("F", [(0.0, 0.0), (150.0, 0.0), (0.0, -75.0), (40.0, 90.0)])
def test_exact_transition_matches_rk4(F: tuple[float, float]) -> None:
    Phi, Gam = transition_matrices(P, 1e-3, 40)
    s0 = np.array([0.03, -0.05, 2.0, 5.0])
    Fv = np.asarray(F)
    for k in (1, 7, 40):
        exact = Phi[k] @ s0 + Gam[k] @ Fv
        ref = _rk4(s0, Fv, k * 1e-3, 20 * k)
        np.testing.assert_allclose(exact, ref, rtol=1e-9, atol=1e-10)
    # composition: 40 ticks = 40 single ticks
    s = s0.copy()
    for _ in range(40):
        s = Phi[1] @ s + Gam[1] @ Fv
    np.testing.assert_allclose(s, Phi[40] @ s0 + Gam[40] @ Fv, rtol=1e-11, atol=1e-12)


def test_free_dcm_grows_exponentially() -> None:
    sim = ROMSimulator()
    s0 = np.array([0.02, 0.04, -1.5, 3.0])
    xi0 = sim.dcm(s0)
    for k in (1, 13, 40):
        xi = sim.dcm(sim._Phi[k] @ s0)
        np.testing.assert_allclose(xi, xi0 * np.exp(P.lam * k * 1e-3), rtol=1e-12)


@pytest.mark.closed_loop
def test_dcm_grows_exponentially_within_episode_steps() -> None:
    """Trace samples of a push-free step follow xi(t) = xi0 exp(lambda t) (4)."""
    res = run_episode(make_course("flat"), CapturePointPlanner())
    tr = res.trace
    assert tr is not None
    for rec in res.steps[3:8]:
        sel = tr["step"] == rec.course_step
        t = tr["t"][sel] - rec.t_start
        xi = tr["dcm"][sel] - tr["stance"][sel]
        expect = np.outer(np.exp(P.lam * t), [rec.z0_x, rec.z0_y])
        np.testing.assert_allclose(xi, expect, rtol=1e-9, atol=1e-12)
        assert len(t) == 50  # 0, 10, ..., 490 ms


def test_touchdown_reset_keeps_angular_momentum_and_shifts_dcm() -> None:
    sim = ROMSimulator()
    s = np.array([0.1, 0.02, -3.0, 12.0])
    old, new = np.array([1.0, -0.14]), np.array([1.35, 0.2])
    r = touchdown_reset(s, old, new)
    np.testing.assert_array_equal(r[2:], s[2:])
    np.testing.assert_allclose(old + s[:2], new + r[:2])  # CoM continuous in world
    np.testing.assert_allclose(sim.dcm(r), sim.dcm(s) - (new - old))
    # angular momentum about a contact point: L = m (c - p) x v, c at height z0
    m, z0 = P.mass, P.height
    v = np.array([s[3], -s[2], 0.0]) / (m * z0)  # (1): xdot = L_y/(m z0), ydot = -L_x/(m z0)
    for p, st in ((old, s), (new, r)):
        rel = np.array([*(old + s[:2] - p), z0])
        np.testing.assert_allclose(m * np.cross(rel, v)[:2], st[2:], rtol=1e-12)


@pytest.mark.closed_loop
def test_reset_map_between_recorded_steps() -> None:
    """z0 of step k+1 = z0 of step k * exp(lambda T) - u (5) in an episode."""
    res = run_episode(make_course("flat"), CapturePointPlanner())
    recs = res.steps
    for a, b in zip(recs[:-1], recs[1:], strict=True):
        u = np.array([a.touchdown_x - a.stance_x, a.touchdown_y - a.stance_y])
        z_next = np.array([a.z0_x, a.z0_y]) * np.exp(P.lam * a.actual_T) - u
        np.testing.assert_allclose([b.z0_x, b.z0_y], z_next, atol=1e-12)
        assert b.stance_x == a.touchdown_x and b.stance_y == a.touchdown_y


def test_push_changes_angular_momentum_by_impulse_times_height() -> None:
    _, Gam = transition_matrices(P, 1e-3, 100)
    F = np.array([150.0, 75.0])
    # one tick: Delta L = z0 * (F dt) to first order, Delta CoM = F dt^2 / (2 m)
    d1 = Gam[1] @ F
    np.testing.assert_allclose(d1[3], P.height * F[0] * 1e-3, rtol=1e-5)
    np.testing.assert_allclose(d1[2], -P.height * F[1] * 1e-3, rtol=1e-5)
    np.testing.assert_allclose(d1[:2], F * 1e-6 / (2 * P.mass), rtol=1e-5)
    # 100 ms exactly: L part is z0 F sinh(lambda t) / lambda
    t = 0.1
    d = Gam[100] @ F
    k = np.sinh(P.lam * t) / P.lam
    np.testing.assert_allclose(d[3], P.height * F[0] * k, rtol=1e-10)
    np.testing.assert_allclose(d[2], -P.height * F[1] * k, rtol=1e-10)


@pytest.mark.closed_loop
@pytest.mark.parametrize("force", [(150.0, 0.0), (0.0, -75.0)])
def test_push_in_episode_shifts_next_initial_dcm(force: tuple[float, float]) -> None:
    """With F on [t1, t2], xi_dot = lambda xi + F / (lambda m): the end-of-step DCM moves by
    F / (lambda^2 m) (exp(lambda (T - t1)) - exp(lambda (T - t2)))."""

    def course(pushes: list[Push]) -> Course:
        return build_course("t", [0.3, 0.3], [0.0, 0.0], pushes=pushes, approach_steps=0)

    ref = run_episode(course([]), OpenLoopPlanner())
    pushed = run_episode(course([Push(1, force, 0.1, 0.2)]), OpenLoopPlanner())
    a, b = pushed.steps[1], ref.steps[1]
    dz = np.array([a.z0_x - b.z0_x, a.z0_y - b.z0_y])
    T = 0.5
    expect = (
        np.asarray(force)
        / (P.lam**2 * P.mass)
        * (np.exp(P.lam * (T - 0.1)) - np.exp(P.lam * (T - 0.2)))
    )
    np.testing.assert_allclose(dz, expect, rtol=1e-9, atol=1e-13)
    # the first step's start is unaffected
    assert pushed.steps[0].z0_x == ref.steps[0].z0_x


# ---------------------------------------------------------------------------------------
# Closed-loop episodes
# ---------------------------------------------------------------------------------------


@pytest.mark.closed_loop
def test_initial_state_is_weight_shifted_rest() -> None:
    res = run_episode(make_course("flat"), CapturePointPlanner())
    r0 = res.steps[0]
    assert r0.z0_x == 0.0
    assert r0.z0_y == pytest.approx(0.28 / (P.sigma_des + 1.0))
    assert (r0.stance_x, r0.stance_y) == (0.0, -0.14)


@pytest.mark.closed_loop
def test_capture_point_planner_walks_flat() -> None:
    planner = CapturePointPlanner()
    res = run_episode(make_course("flat"), planner)
    s = res.summary
    assert s["completed"] and s["failure"] is None
    assert s["steps_total"] == 20 and s["steps_completed"] == 20
    assert len(res.stone_steps) == 20 and len(res.steps) == 26 + 2  # approach, stones, exit
    assert s["exit"] == {"steps": 2, "reached": 2, "ok": True}
    assert s["solver_failures"] == 0 and s["tracking_rmse_m"] == 0.0
    assert s["sim_s"] == pytest.approx(28 * 0.5)
    # planner every 40 ms including t = 0: ticks 0, 40, ..., 480 -> 13 calls per 0.5 s step
    assert planner.calls == 28 * 13
    # after the first step the gait is the nominal periodic gait (deadbeat rule)
    for r in res.stone_steps[:-1]:  # the last step plans a stop (next L = 0)
        assert r.actual_T == pytest.approx(0.5)
        assert r.z0_x == pytest.approx(nominal_dcm_x(0.3, P.sigma_des), abs=1e-9)
        assert abs(r.z0_y) == pytest.approx(0.28 / (P.sigma_des + 1.0), abs=1e-9)
        assert r.touchdown_x - r.stance_x == pytest.approx(0.3, abs=1e-9)
    # on flat ground stones are only targets for the error; no box check
    assert s["violations"] == 0 and s["rmse_m"] > 0


@pytest.mark.closed_loop
def test_off_stone_planner_fails_at_first_stone(tmp_path: Path) -> None:
    res = run_episode(make_course("I", L=0.4, W=0.0), CapturePointPlanner(offset=(0.0, 0.3)))
    s = res.summary
    assert not s["completed"]
    assert s["failure"] == {"step": 1, "reason": "outside stone"}
    assert s["steps_completed"] == 0 and s["violations"] == 1
    assert s["rmse_m"] is None
    assert res.stone_steps[-1].failed and len(res.stone_steps) == 1
    res.write(tmp_path)
    rows = list(csv.DictReader((tmp_path / "steps.csv").open()))
    assert len(rows) == 1 and rows[0]["failed"] == "1" and rows[0]["step"] == "1"


@pytest.mark.closed_loop
def test_box_tolerance_is_one_millimetre() -> None:
    course = build_course("t", [0.3] * 3, [0.0] * 3, approach_steps=0, exit_steps=0)

    class Edge(OpenLoopPlanner):
        def __init__(self, dx: float):
            super().__init__()
            self.dx = dx

        def plan(self, inp: PlannerInput) -> StepPlan:
            sp = super().plan(inp)
            sp.touchdown_world = sp.touchdown_world + [self.dx, 0.0]
            return sp

    # the open-loop gait does not balance: check only the first touchdown
    ok = run_episode(course.truncated(1), Edge(0.1 + 0.0009))
    bad = run_episode(course.truncated(1), Edge(0.1 + 0.0011))
    assert ok.summary["completed"] and not ok.steps[0].failed
    assert bad.summary["failure"] == {"step": 1, "reason": "outside stone"}


@pytest.mark.closed_loop
def test_touchdown_time_rounds_to_tick_and_follows_latest_plan() -> None:
    class Timed(OpenLoopPlanner):
        def plan(self, inp: PlannerInput) -> StepPlan:
            sp = super().plan(inp)
            sp.T = 0.4537 if inp.t < 0.2 else 0.4121  # latest plan wins
            return sp

    course = build_course("t", [0.3], [0.0], approach_steps=0, flat=True)
    res = run_episode(course, Timed())
    r = res.steps[0]
    assert r.actual_T == pytest.approx(0.412)
    assert r.planned_T == 0.4121
    assert res.summary["duration_err_max_s"] == pytest.approx(0.0001, abs=1e-9)


@pytest.mark.closed_loop
def test_solver_failures_are_counted_not_fatal() -> None:
    class Flaky(CapturePointPlanner):
        def plan(self, inp: PlannerInput) -> StepPlan:
            sp = super().plan(inp)
            n = self.calls
            if n % 7 == 3:
                raise RuntimeError("solver crashed")
            if n % 7 == 5:
                sp.ok = False  # planner kept (and returns) its previous plan
            if n % 7 == 6:
                sp.T = float("nan")  # garbage: loop keeps the last valid plan
            return sp

    res = run_episode(make_course("flat"), Flaky())
    s = res.summary
    assert s["completed"]
    calls = 28 * 13
    assert s["solver_failures"] == sum(1 for n in range(1, calls + 1) if n % 7 in (3, 5, 6))
    assert res.errors and "solver crashed" in res.errors[0]


@pytest.mark.closed_loop
@pytest.mark.parametrize(
    ("dx", "reason"),
    [(-0.9, "DCM outside viability bound"), (-0.6, "fell: CoM more than 1 m from stance foot")],
)
def test_viability_failure(dx: float, reason: str) -> None:
    """A step far backwards: the next initial DCM is z0_x = -dx (from rest). Beyond 3x the
    bound (24) (0.69 m) it fails at once; inside, the unchecked divergence ends in a fall."""

    class Wild(CapturePointPlanner):
        def plan(self, inp: PlannerInput) -> StepPlan:
            sp = super().plan(inp)
            sp.touchdown_world = inp.stance_world + [dx, 0.28 * inp.swing_side]
            return sp

    res = run_episode(make_course("flat"), Wild())
    s = res.summary
    assert not s["completed"]
    assert s["failure"] == {"step": 0, "reason": reason}  # 0: during the approach
    assert res.steps[0].touchdown_x == pytest.approx(dx)


@pytest.mark.closed_loop
def test_determinism_and_noise() -> None:
    opts = ROMOptions(touchdown_noise_std=0.004)
    course = make_course("push")
    a = run_episode(course, CapturePointPlanner(), seed=11, options=opts)
    b = run_episode(course, CapturePointPlanner(), seed=11, options=opts)
    c = run_episode(course, CapturePointPlanner(), seed=12, options=opts)
    assert repr([r.csv_row() for r in a.steps]) == repr([r.csv_row() for r in b.steps])
    for k in ("t", "com", "dcm", "stance"):
        np.testing.assert_array_equal(a.trace[k], b.trace[k])
    assert [r.csv_row() for r in a.steps] != [r.csv_row() for r in c.steps]
    assert a.summary["tracking_rmse_m"] > 0


@pytest.mark.closed_loop
def test_files_follow_the_contract(tmp_path: Path) -> None:
    res = run_episode(make_course("flat"), CapturePointPlanner(), seed=4)
    sp, cp = res.write(tmp_path / "out")
    summary = json.loads(sp.read_text())
    # the contract's fields in order, then the stack that produced them
    assert list(summary) == [*SUMMARY_FIELDS, "provenance"]
    assert summary["sim"] == "rom" and summary["profile"] == "flat"
    assert summary["planner"] == "capture-point" and summary["backend"] is None
    assert summary["seed"] == 4 and set(summary["solve_ms"]) == {"median", "p99", "max"}
    assert summary["solve_ms"]["median"] == pytest.approx(0.01)
    with cp.open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == STEPS_COLUMNS
    assert [int(r[0]) for r in rows[1:]] == list(range(1, 21))
    first = res.stone_steps[0]
    assert float(rows[1][3]) == first.touchdown_x  # full precision


@pytest.mark.closed_loop
def test_planner_identity_attributes() -> None:
    class Named(CapturePointPlanner):
        name = "mpc"
        backend_name = "ipopt"
        horizon = 4

    s = run_episode(make_course("flat").truncated(1), Named()).summary
    assert (s["planner"], s["backend"], s["horizon"]) == ("mpc", "ipopt", 4)


@pytest.mark.closed_loop
def test_one_simulator_runs_many_episodes() -> None:
    """One simulator (precomputation reused) runs 50 long episodes without a trace.

    Speed is measured by the sweeps (docs/results.md), not asserted here."""
    course = build_course("f32", np.full(32, 0.3), np.zeros(32), flat=True)
    sim = ROMSimulator(options=ROMOptions(trace_dt=None))
    for i in range(50):
        res = sim.run(course, CapturePointPlanner(), seed=i)
        assert res.summary["completed"] and not res.trace


@pytest.mark.closed_loop
def test_reaching_the_last_stone_in_a_doomed_state_is_not_completed() -> None:
    """The exit: a plan that lands on the last stone's centre with the longest duration
    leaves a DCM the two exit steps cannot bring back into its bounds: every stone is
    reached, yet the episode is not completed."""
    from footstep_opt.experiments.spec import EpisodeSpec, course_for, planner_for

    spec = EpisodeSpec(profile="II", seed=0, steps=5)
    course = course_for(spec)

    class Doomed:
        name = "doomed"

        def __init__(self) -> None:
            self.inner = planner_for(spec)

        def reset(self, c) -> None:
            self.inner.reset(c)

        def plan(self, inp: PlannerInput) -> StepPlan:
            sp = self.inner.plan(inp)
            if course.stone_index(inp.step) == course.n_stones:
                sp.touchdown_world = course.targets[inp.step].center.copy()
                sp.T = P.T_max
            return sp

    bad = run_episode(course, Doomed()).summary
    assert bad["steps_completed"] == bad["steps_total"] == 5  # every stone reached ...
    assert not bad["completed"]  # ... but not the exit
    assert bad["failure"]["reason"] == "DCM outside viability bound"
    assert bad["failure"]["step"] > 5 and bad["exit"]["ok"] is False
    good = run_episode(course, planner_for(spec)).summary
    assert good["completed"] and good["exit"] == {"steps": 2, "reached": 2, "ok": True}
