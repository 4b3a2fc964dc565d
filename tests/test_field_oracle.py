"""Field oracle: a crossable hand-made field (its plan checked against the ROM rules and
replayed in the ROM loop), a gap beyond the legs' reach (certified not crossable), a seeded
random field, budgets, errors, the viability command on fields."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from footstep_opt.alip import ALIPParams, step_map
from footstep_opt.analysis import field_oracle as F
from footstep_opt.analysis import viability as V
from footstep_opt.cli import main
from footstep_opt.field_instance import MAX_LATERAL
from footstep_opt.rom import ROMOptions, ROMSimulator
from footstep_opt.stone_field import FieldCourse, field_course, field_to_toml, random_field
from footstep_opt.terrain import MIN_LATERAL, REACH_L, make_course
from footstep_opt.types import PlannerInput, StepPlan

P = ALIPParams()
HALF = (0.1, 0.05)


def _lanes(xs: list[float], skip: tuple[int, ...] = ()) -> list:
    """Stones on both lanes (y = +/- 0.14 m) at the rows ``xs`` (row indices ``skip`` left
    out of the left lane)."""
    out = []
    for j, x in enumerate(xs):
        if j not in skip:
            out.append(((x, 0.14), HALF))
        out.append(((x + 0.02, -0.14), HALF))
    return out


@pytest.fixture(scope="module")
def hand_field() -> FieldCourse:
    # rows every 0.3 m after the start strip (ends at 1.65 m), one left stone missing
    return field_course("hand", _lanes([1.8 + 0.3 * k for k in range(6)], skip=(3,)), 3.6)


@pytest.fixture(scope="module")
def hand_result(hand_field: FieldCourse) -> F.FieldViability:
    return F.field_viability(hand_field)


def _check_rom_rules(course: FieldCourse, r: F.FieldViability) -> None:
    """The plan under the ROM's rules: every field touchdown on the region it names (the
    stones by their boxes), the step map (10), every initial DCM and the final one inside
    the widened bounds, the last two touchdowns beyond goal_x, the legs' reach."""
    n = course.n_steps
    assert len(r.regions) == n and r.T.shape == (n,) and r.touchdowns.shape == (n, 2)
    assert r.z.shape == (n + 1, 2)
    assert np.all(r.T >= P.T_min - 1e-9) and np.all(r.T <= P.T_max + 1e-9)
    np.testing.assert_allclose(r.z[0], ROMSimulator().dcm(ROMSimulator().initial_state(course)))
    regions = course.regions
    prev = np.asarray(course.initial_stance, float)
    for i in range(n):
        td = r.touchdowns[i]
        reg = regions[r.regions[i]]
        assert reg.id == r.regions[i]
        assert reg.contains(td, tol=1e-6), (i, reg.id, td)
        if i < course.approach_steps:
            assert reg.id == 0
        else:
            _, reason = course.landing(i, td, ROMOptions().box_tol, prev)
            assert reason is None, (i, td, reason)
        u = td - prev
        side = course.swing_side(i)
        assert REACH_L[0] - 1e-6 <= u[0] <= REACH_L[1] + 1e-6
        assert MIN_LATERAL - 1e-6 <= side * u[1] <= MAX_LATERAL + 1e-6
        np.testing.assert_allclose(r.z[i + 1], step_map(r.z[i], P.sigma(r.T[i]), u), atol=1e-9)
        prev = td
    for i in range(n + 1):
        lo, hi = V._z_box(P, course.swing_side(i), 3.0)
        assert np.all(r.z[i] >= lo - 1e-6) and np.all(r.z[i] <= hi + 1e-6), (i, r.z[i])
    assert course.goal_failure(list(r.touchdowns)) is None
    # the stones it names are the field steps up to the goal, ending on the exit strip twice
    a = course.approach_steps
    assert r.stones == r.regions[a : a + r.steps]
    assert r.stones[-2:] == [course.exit_strip.id] * 2
    assert all(s != course.exit_strip.id for s in r.stones[:-2])


class _Replay:
    """Plays a field plan in the ROM loop: at each step start it aims at the planned next
    initial DCM with the planned duration (rounded to the tick)."""

    name = "replay"

    def __init__(self, res: F.FieldViability, dt: float):
        self.r, self.dt = res, dt

    def reset(self, course) -> None:
        self.cache: dict[int, StepPlan] = {}

    def plan(self, inp: PlannerInput) -> StepPlan:
        k = inp.step
        if k not in self.cache:
            z0 = inp.xi * np.exp(-P.lam * inp.t)
            T = round(self.r.T[k] / self.dt) * self.dt
            u = np.exp(P.lam * T) * z0 - self.r.z[k + 1]
            self.cache[k] = StepPlan(inp.stance_world + u, T, u[None], np.array([T]), u[None])
        return self.cache[k]


def test_hand_made_field_is_crossable_under_the_rom_rules(hand_field, hand_result) -> None:
    r = hand_result
    assert r.verdict == F.CROSSABLE and r.certified and r.viable
    assert r.status == "plan verified"
    _check_rom_rules(hand_field, r)
    # the missing left stone of row 4 (id 7 would be its place) is never named
    assert r.steps >= 8 and np.isfinite(r.rmse_m)


@pytest.mark.closed_loop
def test_hand_made_field_plan_completes_in_the_rom_loop(hand_field, hand_result) -> None:
    sim = ROMSimulator(options=ROMOptions(dt=1e-5, trace_dt=None))
    ep = sim.run(hand_field, _Replay(hand_result, 1e-5))
    assert ep.summary["completed"], ep.summary["failure"]
    a = hand_field.approach_steps
    for rec, rid in zip(ep.steps[a:], hand_result.regions[a:], strict=True):
        reg = hand_field.regions[rid]
        assert reg.contains(np.array([rec.touchdown_x, rec.touchdown_y]), tol=1e-3)


def test_gap_beyond_the_legs_reach_is_certified_not_crossable() -> None:
    # the start strip ends at 1.65 m; the first stones begin 0.75 m later (reach 0.5 m)
    c = field_course("gap", _lanes([2.5 + 0.3 * k for k in range(4)]), 3.6)
    r = F.field_viability(c)
    assert r.verdict == F.NOT_CROSSABLE and r.certified and not r.viable
    assert r.status == "every branch certified infeasible"
    assert r.uncertified == 0 and r.pruned.get("reach", 0) + r.pruned.get("steps", 0) > 0
    assert r.regions == [] and r.steps == 0 and r.T.size == 0
    row = dict(zip(F.FIELD_COLUMNS, r.csv_row(), strict=True))
    assert row["verdict"] == "not crossable" and row["viable"] == 0 and row["stones"] == ""


def test_gap_before_the_exit_is_certified_not_crossable() -> None:
    # the last stones end 0.65 m before goal_x: the exit strip is out of reach
    c = field_course("late gap", _lanes([1.8 + 0.3 * k for k in range(4)]), 3.6)
    r = F.field_viability(c)
    assert r.verdict == F.NOT_CROSSABLE and r.certified


def test_seeded_random_field_crossable_and_repeatable() -> None:
    c = random_field(3)
    r = F.field_viability(c)
    assert r.verdict == F.CROSSABLE and r.certified
    _check_rom_rules(c, r)
    again = F.field_viability(random_field(3))
    assert again.regions == r.regions and again.steps == r.steps
    np.testing.assert_allclose(again.T, r.T)


def test_budget_spent_is_unknown(hand_field) -> None:
    r = F.field_viability(hand_field, max_nodes=2)
    assert r.verdict == F.UNKNOWN and not r.certified
    assert r.status == "budget: 2 nodes spent"


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"budget_s": 0.0}, ValueError, "budget_s"),
        ({"budget_s": -1.0}, ValueError, "budget_s"),
        ({"budget_s": float("nan")}, ValueError, "budget_s"),
        ({"budget_s": "10"}, ValueError, "budget_s"),
        ({"max_nodes": 0}, ValueError, "max_nodes"),
        ({"max_nodes": 2.5}, ValueError, "max_nodes"),
        ({"viability_factor": -1.0}, ValueError, "viability_factor"),
    ],
)
def test_bad_arguments_are_refused(hand_field, kwargs, exc, match) -> None:
    with pytest.raises(exc, match=match):
        F.field_viability(hand_field, **kwargs)


def test_a_course_of_stones_is_refused() -> None:
    with pytest.raises(TypeError, match="FieldCourse"):
        F.field_viability(make_course("I"))


def test_viability_command_on_a_field_file(tmp_path: Path, hand_field, capsys) -> None:
    path = tmp_path / "hand.toml"
    path.write_text(field_to_toml(hand_field))
    out = tmp_path / "out"
    assert main(["viability", "--profile", str(path), "--seeds", "0:1", "--out", str(out)]) == 0
    assert "1/1 crossable" in capsys.readouterr().out
    with (out / "viability.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == F.FIELD_COLUMNS
    row = rows[0]
    assert row["verdict"] == "crossable" and row["viable"] == "1" and row["certified"] == "1"
    stones = [int(s) for s in row["stones"].split()]
    assert len(stones) == int(row["steps"]) == len(row["T"].split())
    doc = json.loads((out / "viability.json").read_text())
    assert doc["kind"] == "field" and doc["crossable"] == 1 and doc["unknown"] == 0
    assert doc["fields"][0]["stones"] == stones
    assert len(doc["fields"][0]["regions"]) == hand_field.n_steps
    # read back by the stone oracle's reader (the contract columns come first)
    back = V.read_viability_csv(out / "viability.csv")
    assert back[0]["viable"] is True


def test_stone_courses_keep_their_columns(tmp_path: Path) -> None:
    V.run_viability("I", [0], tmp_path, progress=False)
    with (tmp_path / "viability.csv").open() as f:
        assert tuple(next(csv.reader(f))) == V.VIABILITY_COLUMNS
    with pytest.raises(ValueError, match="run_field_viability"):
        V.run_viability("field", [0], tmp_path, progress=False)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--profile", "II", "--budget", "5"], "--budget: applies to stone fields only"),
        (["--profile", "field", "--budget", "0"], "--budget: must be in"),
        (["--profile", "field", "--budget", "nan"], "--budget: must be in"),
    ],
)
def test_viability_command_refuses_bad_budgets(tmp_path: Path, capsys, argv, message) -> None:
    code = main(["viability", *argv, "--seeds", "0:1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err
    assert not (tmp_path / "o" / "viability.csv").exists()


def test_viability_command_refuses_a_bad_field_file(tmp_path: Path, capsys) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\nkind = "field"\ngoal_x = 3.0\n')
    code = main(["viability", "--profile", str(path), "--out", str(tmp_path / "o")])
    assert code == 2 and "stone" in capsys.readouterr().err


def test_dcm_certificates_prune_prefixes_no_plan_exists_for() -> None:
    """With the bounds narrowed (factor 0.4 instead of the ROM's 3) the DCM decides: the
    interval and relaxation proofs prune prefixes, and no IPOPT start finds a plan for them."""
    c = random_field(0)
    s = F._Search(c, P, 0.4, budget_s=600.0, max_nodes=120)
    s.proofs = []
    assert s.run() is None and s.out_of_budget == "nodes"
    proven = [(reg, st) for reg, st in s.proofs if st in ("pruned:interval", "pruned:relaxation")]
    assert {st for _, st in proven} == {"pruned:interval", "pruned:relaxation"}
    for regions, _ in proven[:6]:
        prob = s._problem(regions, s._boxes(regions))
        plan, _ = V._solve_nlp(prob, P)
        assert not plan.ok


def test_an_uncertified_branch_makes_a_negative_verdict_unknown(monkeypatch) -> None:
    c = field_course("late gap", _lanes([1.8 + 0.3 * k for k in range(4)]), 3.6)
    assert F.field_viability(c).verdict == F.NOT_CROSSABLE
    original = F._Search.evaluate
    calls = []

    def evaluate(self, regions, parent):
        calls.append(regions)
        if len(calls) == 1:  # the approach: neither shown feasible nor proven infeasible
            return "uncertified", None
        return original(self, regions, parent)

    monkeypatch.setattr(F._Search, "evaluate", evaluate)
    r = F.field_viability(c)
    assert r.verdict == F.UNKNOWN and not r.certified
    assert r.uncertified == 1 and r.status == "uncertified branches: 1"
