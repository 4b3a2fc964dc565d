"""The Python API (footstep_opt.api) and the registration of backends and QP solvers."""

from __future__ import annotations

import importlib.metadata
import math

import numpy as np
import pytest

from footstep_opt import api
from footstep_opt.instance import ProblemInstance  # noqa: F401 - the model layer imports
from footstep_opt.planner import MPCPlanner, ReferenceApproach
from footstep_opt.solvers import engines, make_backend, names
from footstep_opt.solvers.ipopt import IpoptBackend


@pytest.fixture
def clean_registry(monkeypatch):
    """The backend and QP solver registries as they are, restored after the test; the entry
    points read again on first use."""
    saved = dict(names.REGISTRY), dict(engines._REGISTERED)
    monkeypatch.setattr(names, "_ENTRY_POINTS_READ", False)
    monkeypatch.setattr(engines, "_ENTRY_POINTS_READ", False)
    from footstep_opt import planner

    monkeypatch.setattr(planner, "_BACKEND_CACHE", {})
    yield
    for live, old in zip((names.REGISTRY, engines._REGISTERED), saved, strict=True):
        live.clear()
        live.update(old)


class LooseIpopt(IpoptBackend):
    """IPOPT at a looser tolerance: a user's own backend."""

    name = "ipopt-loose"

    def __init__(self, horizon, z_bounds="hard", stones="paper", **options):
        super().__init__(horizon, z_bounds, stones, tol=1e-6, **options)


def test_the_natural_guess_builds_a_planner_and_a_wrong_field_says_where_to_look():
    p = MPCPlanner(backend="sqp-osqp", horizon=3, z_bounds="hard")
    assert p.horizon == 3 and p.options.z_bounds == "hard" and p.backend_name == "sqp-osqp"
    with pytest.raises(ValueError, match="make_planner"):
        MPCPlanner(backend="sqp-osqp", preset="paper")
    with pytest.raises(ValueError, match="not both"):
        MPCPlanner("sqp-osqp", api.PlannerOptions(), horizon=3)


def test_courses_from_a_name_a_file_and_arrays(tmp_path):
    c = api.load_course("II", seed=3, steps=4)
    assert c.n_stones == 4
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\nL = [0.3, 0.25, 0.3]\nW = [0.0, 0.05, -0.05]\n')
    from_file = api.load_course(str(f))
    from_arrays = api.course_from_arrays([0.3, 0.25, 0.3], [0.0, 0.05, -0.05], name="mine")
    assert from_file.name == from_arrays.name == "mine"
    for a, b in zip(from_file.targets, from_arrays.targets, strict=True):
        assert np.array_equal(a.center, b.center)
    from footstep_opt.terrain import ProfileError

    with pytest.raises(ProfileError):
        api.course_from_arrays([0.3, 0.3], [0.0])


def test_plan_step_from_the_standing_start_and_from_a_given_state():
    course = api.load_course("II", seed=0, steps=4)
    planner = api.make_planner("sqp-osqp", horizon=4)
    assert isinstance(planner, ReferenceApproach)  # the command line's approach, hidden
    inp = api.start_input(course)
    # the loops' standing start: at rest, the CoM toward the swing side by w / (sigma + 1)
    assert inp.step == 0 and inp.swing_side == course.first_swing_side
    assert np.allclose(inp.stance_world, course.initial_stance)
    assert inp.xi[0] == 0.0 and inp.xi[1] > 0.0
    plan = api.plan_step(planner, course)
    assert plan.ok and plan.T > 0 and plan.durations.shape == (4,)
    # the first stone step, by two backends from the same state: the same optimum
    k = course.approach_steps
    a = api.plan_step(api.make_planner("ipopt", approach="self"), course, step=k)
    b = api.plan_step(api.make_planner("sqp-osqp", approach="self"), course, step=k)
    assert a.ok and b.ok
    assert np.allclose(a.touchdown_world, b.touchdown_world, atol=1e-5)
    assert math.isclose(a.T, b.T, abs_tol=1e-5)
    tgt = course.targets[k]
    assert np.all(np.abs(a.touchdown_world - tgt.center) <= tgt.half_size + 1e-6)
    with pytest.raises(ValueError, match="step"):
        api.start_input(course, step=course.n_steps)


def test_make_planner_refuses_unknown_names_in_one_message():
    with pytest.raises(ValueError, match="unknown backend 'nope'"):
        api.make_planner("nope")
    with pytest.raises(TypeError, match="unknown planner option"):
        api.make_planner("ipopt", horizn=3)


@pytest.mark.closed_loop
def test_an_api_episode_is_the_command_line_episode(tmp_path):
    """The same arguments give the same touchdowns as ``footstep-opt run``."""
    import csv

    from footstep_opt.cli import main

    res = api.run_episode("II", "sqp-osqp", seed=2, steps=3)
    assert res.summary["profile"] == "II" and res.summary["backend"] == "sqp-osqp"
    rows = api.step_rows(res, stones_only=True)
    assert [r["stone"] for r in rows] == [1, 2, 3]
    assert main(["run", "--profile", "II", "--seed", "2", "--steps", "3", "--backend",
                 "sqp-osqp", "--out", str(tmp_path)]) == 0  # fmt: skip
    with (tmp_path / "steps.csv").open() as fh:
        cli_rows = [r for r in csv.DictReader(fh)]
    for col in ("touchdown_x", "touchdown_y", "planned_T"):
        assert [float(r[col]) for r in cli_rows] == pytest.approx([r[col] for r in rows], abs=1e-9)
    # a course object and a planner object
    course = api.course_from_arrays([0.3, 0.3], [0.0, 0.05], name="two")
    res2 = api.run_episode(course, planner=api.make_planner("sqp-osqp"))
    assert res2.summary["profile"] == "two" and res2.summary["steps_total"] == 2
    with pytest.raises(ValueError, match="MuJoCo"):
        api.run_episode("II", "sqp-osqp", steps=1, viewer=True)


def test_register_backend_then_make_backend_and_the_cli_know_it(
    clean_registry, instances, capsys
):
    with pytest.raises(ValueError, match="unknown backend"):
        make_backend("ipopt-loose", 4)
    api.register_backend("ipopt-loose", LooseIpopt)
    assert "ipopt-loose" in api.backend_names()
    b = make_backend("ipopt-loose", 4, "soft", "exact")
    ref = make_backend("ipopt", 4, "soft", "exact")
    sol, want = b.solve(instances[0]), ref.solve(instances[0])
    assert sol.ok and abs(sol.cost - want.cost) <= 1e-4 * max(1.0, abs(want.cost))
    from footstep_opt.cli import main
    from footstep_opt.experiments.spec import EpisodeSpec, prepare

    prepare(EpisodeSpec(backend="ipopt-loose", steps=2))  # the spec check accepts it
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    assert "ipopt-loose" in "".join(capsys.readouterr().out.split())  # wrapped anywhere
    with pytest.raises(ValueError, match="already registered"):
        api.register_backend("ipopt-loose", LooseIpopt)


IPOPT = "footstep_opt.solvers.ipopt:IpoptBackend"


class _EP:
    """A stand-in for an importlib.metadata.EntryPoint."""

    def __init__(self, name: str, value: str):
        self.name, self.value = name, value
        self.module, _, self.attr = value.partition(":")


def _entry_points(group_map):
    def entry_points(*, group=None, **_):
        return [_EP(n, v) for n, v in group_map.get(group, [])]

    return entry_points


def test_a_backend_entry_point_is_read_lazily_and_used(clean_registry, monkeypatch):
    monkeypatch.setattr(
        importlib.metadata,
        "entry_points",
        _entry_points({"footstep_opt.backends": [("ipopt-ep", IPOPT), ("bad name", "x:y")]}),
    )
    assert "ipopt-ep" not in names.REGISTRY  # nothing read before a name is looked up
    with pytest.warns(UserWarning, match="bad name"):
        assert names.is_backend_name("ipopt-ep")
    spec = names.REGISTRY["ipopt-ep"]
    assert spec.cls == IPOPT  # a string: imported only when a backend is built
    assert isinstance(make_backend("ipopt-ep", 2), IpoptBackend)
    # the command line's episode check accepts the name
    from footstep_opt.experiments.spec import check_backend

    check_backend("ipopt-ep")


def test_a_registered_qp_solver_names_every_qp_backend(clean_registry, instances):
    from footstep_opt.solvers.engines.daqp import DAQPEngine

    calls = []

    def factory(tpl, **settings):
        calls.append(tpl)
        return DAQPEngine(tpl, **settings)

    api.register_qp_solver("mydaqp", factory)
    assert "mydaqp" in api.qp_solver_names()
    b = make_backend("sqp-mydaqp", 4, "soft", "exact")
    ref = make_backend("sqp-daqp", 4, "soft", "exact")
    sol, want = b.solve(instances[1]), ref.solve(instances[1])
    assert calls and sol.ok and np.allclose(sol.u, want.u, atol=1e-6)
    assert names.on_qp_solver("mccormick-osqp", "mydaqp") == "mccormick-mydaqp"
    for bad in ("my-daqp", "osqp", "mydaqp"):
        with pytest.raises(ValueError):
            api.register_qp_solver(bad, factory)


DAQP = "footstep_opt.solvers.engines.daqp:DAQPEngine"


def test_a_qp_solver_entry_point(clean_registry, monkeypatch):
    monkeypatch.setattr(
        importlib.metadata,
        "entry_points",
        _entry_points({"footstep_opt.qp_solvers": [("epdaqp", DAQP)]}),
    )
    assert "epdaqp" in engines.qp_solver_names()
    assert names.is_backend_name("sqp-epdaqp-rti")
    assert make_backend("sqp-epdaqp", 2).engine.__class__.__name__ == "DAQPEngine"
