"""MuJoCo loop hardening: blow-ups end the episode, WBC fallbacks, self-collision."""

import numpy as np
import pytest

import footstep_opt.sim.loop as loop
from footstep_opt.planner import PlannerOptions
from footstep_opt.terrain import build_course
from tests.helpers import COURSE_T_RANGE, CapturePointPlanner


def _short_flat():
    return build_course("flat", [0.3], [0.0], approach_steps=2, flat=True)


class _Injector(CapturePointPlanner):
    """On its ``at``-th call, writes ``value`` into the MuJoCo state (mid-episode)."""

    def __init__(self, box, at, value, field="qvel", index=7):
        super().__init__(T_range=COURSE_T_RANGE)
        self.box, self.at, self.value, self.field, self.index = box, at, value, field, index
        self.n = 0
        self.tick = None

    def plan(self, inp):
        self.n += 1
        if self.n == self.at:
            d = self.box["dm"].data
            getattr(d, self.field)[self.index] = self.value
            self.tick = round(d.time / self.box["dm"].dt) + 1  # the tick in progress
        return super().plan(inp)


@pytest.fixture()
def capture_dm(monkeypatch):
    box = {}

    class DM(loop.DigitModel):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            box["dm"] = self

    monkeypatch.setattr(loop, "DigitModel", DM)
    return box


@pytest.mark.closed_loop
@pytest.mark.parametrize("value", [np.nan, 1e12])
def test_injected_blowup_is_simulation_unstable_at_that_tick(capture_dm, value):
    """A NaN or a huge joint velocity mid-episode ends it as 'simulation unstable' at the
    tick of the injection (or the next one, when MuJoCo's check of the new state fires);
    with MuJoCo's auto-reset on, the huge value reset the robot to qpos0 and the episode
    went on to fail as 'fell: non-foot contact'."""
    pl = _Injector(capture_dm, at=5, value=value)
    res = loop.run_mujoco_episode(_short_flat(), pl)
    s = res.summary
    assert s["failure"] is not None
    assert s["failure"]["reason"].startswith("simulation unstable"), s["failure"]
    assert s["unstable_tick"] in (pl.tick, pl.tick + 1)
    assert s["ticks"] == s["unstable_tick"]  # the episode ended there
    assert not s["completed"]
    m = capture_dm["dm"].model
    assert m.opt.disableflags & loop.mujoco.mjtDisableBit.mjDSBL_AUTORESET


# --------------------------------------------------------------------------------------
# WBC double failure: a defined safe command; ankle-limit ticks
# --------------------------------------------------------------------------------------


def test_wbc_double_failure_gives_the_safe_command_not_the_previous_torque():
    import mujoco

    from footstep_opt.sim.model import DigitModel
    from footstep_opt.sim.wbc import WBCCommand, WholeBodyController

    dm = DigitModel()
    dm.reset_standing()
    m, d = dm.model, dm.data
    wbc = WholeBodyController(dm, q_nominal=d.qpos.copy())
    mujoco.mj_forward(m, d)
    ds = WBCCommand(
        contact=np.array([True, True]),
        zero_ankle=np.array([False, False]),
        pelvis_height=float(d.qpos[2]) + 0.05,  # a task that needs ankle torque
        torso_R=np.eye(3),
        com_xy=d.subtree_com[dm.pelvis_body][:2] + np.array([0.03, 0.0]),
    )
    tau0 = wbc.compute(ds).copy()
    left_ankle = dm.legs["left"].act[4:6]
    assert np.any(np.abs(tau0[left_ankle]) > 0.1)  # double support: the ankles work
    # next tick: left stance, zero ankle; both QP solves fail
    d.qvel[dm.act_dof] = np.linspace(-1.0, 1.0, dm.nu)
    mujoco.mj_forward(m, d)
    wbc.warm_active_set = False  # the last tick's active set would solve it: DAQP must
    wbc._daqp = lambda qp, rows: (np.full(qp.n, np.nan), -1, np.zeros(0))  # ... and fails
    ss = WBCCommand(
        contact=np.array([True, False]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(d.qpos[2]),
        torso_R=np.eye(3),
    )
    tau = wbc.compute(ss)
    assert wbc.safe_count == 1 and wbc.fail_count == 1
    assert np.all(tau[left_ankle] == 0.0)  # zero stance-ankle torque
    others = np.setdiff1d(np.arange(dm.nu), left_ankle)
    want = np.clip(-wbc.safe_damping * d.qvel[dm.act_dof], -dm.torque_limit, dm.torque_limit)
    np.testing.assert_allclose(tau[others], want[others])  # damping, not tau0
    assert not np.allclose(tau, tau0)


def test_wbc_non_finite_state_gives_the_safe_command():
    import mujoco

    from footstep_opt.sim.model import DigitModel
    from footstep_opt.sim.wbc import WBCCommand, WholeBodyController

    dm = DigitModel()
    dm.reset_standing()
    wbc = WholeBodyController(dm)
    mujoco.mj_forward(dm.model, dm.data)
    dm.data.qvel[8] = np.nan
    cmd = WBCCommand(
        contact=np.array([False, True]),
        zero_ankle=np.array([True, True]),
        pelvis_height=1.0,
        torso_R=np.eye(3),
    )
    tau = wbc.compute(cmd)
    assert np.all(np.isfinite(tau)) and wbc.safe_count == 1
    assert np.all(tau[dm.legs["right"].act[4:6]] == 0.0)


def test_ankle_limit_moment_is_detected():
    import mujoco

    from footstep_opt.sim.model import DigitModel

    dm = DigitModel()
    dm.reset_standing()
    m, d = dm.model, dm.data
    d.qpos[2] += 0.5  # feet in the air
    d.qpos[dm.legs["left"].qpos[4]] = m.jnt_range[dm.ankle_joints["left"][0], 1] + 0.005
    mujoco.mj_forward(m, d)
    d.ctrl[dm.legs["left"].act[4]] = 80.0  # pushes the ankle into its upper limit
    mujoco.mj_step(m, d)
    assert dm.ankle_limit_active("left") and not dm.ankle_limit_active("right")
    d.ctrl[:] = 0.0
    d.ctrl[dm.legs["left"].act[4]] = -80.0  # away from it
    mujoco.mj_step(m, d)
    assert not dm.ankle_limit_active("left")


@pytest.mark.closed_loop
def test_summary_reports_safe_and_ankle_limit_ticks():
    res = loop.run_mujoco_episode(_short_flat(), CapturePointPlanner(T_range=COURSE_T_RANGE))
    s = res.summary
    assert s["completed"], s["failure"]
    assert s["wbc_safe_ticks"] == s["wbc_failures"] == 0
    # the ALIP stance ankle on flat ground never leans on its joint limit
    assert s["ankle_limit_ticks"] == 0
    assert s["unstable_tick"] is None


# --------------------------------------------------------------------------------------
# Self-collision
# --------------------------------------------------------------------------------------


class _Crossing(CapturePointPlanner):
    """Commands the swing foot of course step 2 to the far side of the stance foot."""

    def plan(self, inp):
        p = super().plan(inp)
        if inp.step == 2:
            cross = np.array([0.15, -inp.swing_side * 0.12])
            p.touchdown_world = np.asarray(inp.stance_world, float) + cross
        return p


@pytest.mark.closed_loop
def test_commanded_leg_crossing_is_a_self_collision_fall():
    course = build_course("flat", [0.3], [0.0], approach_steps=4, flat=True)
    res = loop.run_mujoco_episode(course, _Crossing(T_range=COURSE_T_RANGE))
    s = res.summary
    assert s["failure"] == {"step": 0, "reason": "fell: self-collision"}
    assert len(res.steps) == 2  # it fell during the crossing step (course step 2)
    # the same course without the crossing completes: the pairs do not fire while walking
    ok = loop.run_mujoco_episode(course, CapturePointPlanner(T_range=COURSE_T_RANGE)).summary
    assert ok["completed"], ok["failure"]


def test_leg_pairs_are_in_the_model_and_idle_when_standing():
    import mujoco

    from footstep_opt.sim.model import DigitModel

    dm = DigitModel()
    m = dm.model
    names = {
        frozenset((m.geom(int(a)).name, m.geom(int(b)).name))
        for a, b in zip(m.pair_geom1, m.pair_geom2, strict=True)
    }
    for a in ("foot", "shin", "thigh"):
        for b in ("foot", "shin", "thigh"):
            assert frozenset((f"left_{a}", f"right_{b}")) in names
    assert m.npair == 9
    dm.reset_standing()
    d = dm.data
    for _ in range(20):
        mujoco.mj_step(m, d)
    assert d.ncon > 0  # the feet on the floor
    robot_pairs = [g for g in d.contact.geom[: d.ncon] if not dm.env_geom[g].any()]
    assert robot_pairs == []


# --------------------------------------------------------------------------------------
# The exit strip
# --------------------------------------------------------------------------------------


def _stones():
    return build_course("t", [0.3, 0.3], [0.0, 0.0], approach_steps=2)


@pytest.mark.closed_loop
def test_exit_strip_is_in_the_scene_and_the_robot_stands_after_it():
    course = _stones()
    model, h = loop.build_scene(course)
    g = model.geom("exit_strip")
    lo, hi = g.pos[:2] - g.size[:2], g.pos[:2] + g.size[:2]
    # every exit foothold a planner may choose (its box about the exit target: the
    # planners' non-stone box, wider than the course's), grown by the foot, is on the strip
    # (backwards only the course's exit box: the strip does not reach under the stones)
    eh = np.asarray(PlannerOptions().approach_half_size)
    for t in course.exit_targets:
        assert np.all(eh >= t.half_size)
        back = t.center - np.array([t.half_size[0], eh[1]]) - loop.FOOT_HALF
        assert np.all(back >= lo - 1e-9)
        assert np.all(t.center + eh + loop.FOOT_HALF <= hi + 1e-9)
    assert lo[0] == pytest.approx(
        min(t.center[0] - t.half_size[0] for t in course.exit_targets) - loop.FOOT_HALF[0]
    )
    assert g.pos[2] + g.size[2] == pytest.approx(h)
    res = loop.run_mujoco_episode(course, CapturePointPlanner(T_range=COURSE_T_RANGE))
    s = res.summary
    assert s["completed"], s["failure"]
    assert s["exit"] == {"steps": 2, "reached": 2, "stand_s": 1.0, "ok": True}
    assert len(res.steps) == course.n_steps  # the exit touchdowns are recorded
    assert len(res.stone_steps) == 2  # ... but they are not stones (steps.csv)
    assert s["sim_s"] >= res.steps[-1].t_start + res.steps[-1].actual_T + 1.0 - 1e-6


class _OffTheExit(CapturePointPlanner):
    """Walks the stones, then sends the first exit step 0.7 m sideways, off the strip."""

    def plan(self, inp):
        p = super().plan(inp)
        c = self.course
        if c.exit_index(inp.step) == 1:
            p.touchdown_world = c.targets[inp.step].center + np.array([0.0, 0.7 * inp.swing_side])
        return p


@pytest.mark.closed_loop
def test_missing_the_exit_strip_is_not_completed():
    """Every stone is reached, then the robot steps off the exit strip and falls: the
    episode is not completed: reaching the last stone is not enough."""
    course = _stones()
    s = loop.run_mujoco_episode(course, _OffTheExit(T_range=COURSE_T_RANGE)).summary
    assert s["steps_completed"] == s["steps_total"] == 2
    assert not s["completed"]
    assert s["failure"]["step"] == course.n_stones + 1  # exit step 1
    assert s["failure"]["reason"].startswith(("fell", "step too long", "DCM"))
    assert s["exit"]["ok"] is False


# --------------------------------------------------------------------------------------
# Zero stance-ankle torque on the run_spec path, through the controller's fallbacks
# --------------------------------------------------------------------------------------


@pytest.mark.closed_loop
@pytest.mark.slow
def test_zero_stance_ankle_torque_through_run_spec_and_fallbacks(monkeypatch):
    """ALIP-MPC through ``run_spec`` on stones: every tick with a stance foot whose ankle is
    meant to be free gets exactly zero ankle torque, also on the ticks right after each
    contact switch, where both QP solves are made to fail (the safe command; before it,
    the previous tick's torque was replayed: the old swing ankle's torque on the new stance
    ankle) and on ticks where only the first solve fails (the relaxed re-solve)."""
    from footstep_opt.experiments.spec import EpisodeSpec, run_spec
    from footstep_opt.sim import wbc as W
    from footstep_opt.sim.model import SIDES
    from footstep_opt.sim.walker import load_kernels

    load_kernels()  # its own controller's ticks are not the episode's
    seen = {"stance_ticks": 0, "max_ankle": 0.0, "forced": 0, "relaxed": 0, "calls": 0}
    real_init, real_compute = W.WholeBodyController.__init__, W.WholeBodyController.compute

    def init(self, *a, **k):
        real_init(self, *a, **k)
        solve = self._daqp
        self._mode = None

        def flaky(qp, rows):
            # "first": the core and whole solves fail, the relaxed re-solve succeeds
            if self._mode == "both" or (
                self._mode == "first" and self.relaxed_count == self._relaxed0
            ):
                return np.full(qp.n, np.nan), -1, np.zeros(0)
            return solve(qp, rows)

        self._daqp = flaky
        self._relaxed0 = 0

    def compute(self, cmd):
        seen["calls"] += 1
        pattern = tuple(bool(c) for c in cmd.contact)
        switched = getattr(self, "_prev", None) not in (None, pattern)
        self._prev = pattern
        if switched:
            self._mode = "both"
            seen["forced"] += 1
        elif seen["calls"] % 97 == 0:
            self._mode = "first"
            self._relaxed0 = self.relaxed_count
            seen["relaxed"] += 1
        self.warm_active_set = self._mode is None  # a forced failure reaches DAQP
        tau = real_compute(self, cmd)
        self.warm_active_set = True
        self._mode = None
        for i, s in enumerate(SIDES):
            if cmd.contact[i] and cmd.zero_ankle[i] and not cmd.cop_active[i]:
                seen["stance_ticks"] += 1
                seen["max_ankle"] = max(
                    seen["max_ankle"], float(np.abs(tau[self.dm.legs[s].act[4:6]]).max())
                )
        return tau

    monkeypatch.setattr(W.WholeBodyController, "__init__", init)
    monkeypatch.setattr(W.WholeBodyController, "compute", compute)
    res = run_spec(EpisodeSpec(sim="mujoco", profile="II", seed=0, steps=2))
    s = res.summary
    assert seen["forced"] >= 8 and seen["relaxed"] >= 5  # the fallbacks were exercised
    assert s["wbc_safe_ticks"] == seen["forced"]
    assert s["wbc_relaxed"] >= seen["relaxed"]
    assert seen["stance_ticks"] > 3000
    assert seen["max_ankle"] == 0.0
