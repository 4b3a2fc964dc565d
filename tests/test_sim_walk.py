"""Closed-loop MuJoCo tests: standing unassisted, stepping in place with the stand-in planner."""

import numpy as np
import pytest

from footstep_opt.alip import ALIPParams
from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.walker import Walker
from footstep_opt.types import PlannerInput
from tests.helpers import CapturePointPlanner

pytestmark = pytest.mark.closed_loop


@pytest.fixture(scope="module")
def dm():
    return DigitModel()


def test_stands_three_seconds(dm):
    forces = []

    def cb(walker, phase):
        forces.append(walker.est.foot_force.copy())

    w = Walker(dm, CapturePointPlanner(ALIPParams(mass=dm.mass)))
    res = w.run(0, stand_time=3.0, callback=cb)
    assert not res.fell, res.failure
    assert res.sim_time == pytest.approx(3.0, abs=2e-3)
    z = res.log["pelvis"][:, 2]
    z0 = z[0]
    assert np.ptp(z) < 0.01  # pelvis height band
    assert abs(z[-1] - z0) < 0.005
    assert res.log["tilt"].max() < 0.02  # rad
    drift = np.linalg.norm(res.log["pelvis"][-1, :2] - res.log["pelvis"][0, :2])
    assert drift < 0.01
    f = np.array(forces[100:])
    assert np.all(f > 0.3 * dm.mass * dm.g)  # both feet carry load throughout
    assert res.wbc_failures == 0


def test_ten_steps_in_place(dm):
    ankle_torque = []
    inputs = []

    class Recording(CapturePointPlanner):
        def plan(self, inp: PlannerInput):
            inputs.append(inp)
            return super().plan(inp)

    def cb(walker, phase):
        if phase == 2:
            stance = "right" if inputs[-1].swing_side > 0 else "left"
            act = dm.legs[stance].act[4:6]
            ankle_torque.append(np.abs(dm.data.ctrl[act]).max())

    w = Walker(dm, Recording(ALIPParams(mass=dm.mass), T=0.5))
    res = w.run(10, callback=cb)
    assert not res.fell, res.failure
    assert len(res.steps) == 10
    sides = [s.swing_side for s in res.steps]
    assert sides == [1, -1] * 5
    for s in res.steps:
        # touchdown detected close to the end of the phase (T = 0.5 s)
        assert 0.4 < s.actual_T < 0.6
        # the swing foot lands where it was told to
        assert np.linalg.norm(s.touchdown_world - s.planned_world) < 0.02
        # feet on the correct side of the stance foot, not crossing
        assert s.swing_side * (s.touchdown_world[1] - s.stance_world[1]) > 0.15
    # in place: small drift over the 10 steps
    assert abs(res.steps[-1].touchdown_world[0]) < 0.15
    # later steps settle near the nominal initial DCM of (7)
    for s in res.steps[2:]:
        assert abs(s.z0[1]) == pytest.approx(0.045, abs=0.02)
        assert abs(s.z0[0]) < 0.02
    # zero stance ankle torque while walking (ALIP assumption)
    assert max(ankle_torque) < 1e-9
    # planner called every 40 ms until the plan lock (80 ms before T = 0.5 s):
    # t = 0, 0.04, ..., 0.40, i.e. 11 calls per step, none inside the lock
    lock = w.cfg.plan_lock
    assert len(inputs) >= 10 * 11
    assert all(inp.t < 0.5 - lock + 1e-9 for inp in inputs)
    z = res.log["pelvis"][:, 2]
    assert np.ptp(z) < 0.05
    assert res.log["tilt"].max() < 0.1


def test_duration_update_mid_step_is_tracked(dm):
    """The planner shortens every step from 0.5 s to 0.45 s at t = 0.2 s: the phase (19)
    re-slopes and touchdown follows the last planned duration."""

    class Shorten(CapturePointPlanner):
        def plan(self, inp: PlannerInput):
            self.T = 0.5 if inp.t < 0.2 - 1e-9 else 0.45
            return super().plan(inp)

    res = Walker(dm, Shorten(ALIPParams(mass=dm.mass))).run(6)
    assert not res.fell, res.failure
    assert len(res.steps) == 6
    for s in res.steps:
        assert s.planned_T == pytest.approx(0.45)
        assert abs(s.actual_T - s.planned_T) < 0.02
        assert np.linalg.norm(s.touchdown_world - s.planned_world) < 0.02


def test_long_steps_T06_no_fall(dm):
    """T = 0.6 s with 0.3 m steps: ten steps without a fall or a QP failure, touchdowns on
    time (a swing target below the ground makes them 8-10 ms early and the walk fall)."""
    res = Walker(dm, CapturePointPlanner(ALIPParams(mass=dm.mass), T=0.6, L=0.3)).run(10)
    assert not res.fell, res.failure
    assert len(res.steps) == 10
    assert res.wbc_failures == 0
    for s in res.steps:
        assert abs(s.actual_T - s.planned_T) < 0.005
        assert np.linalg.norm(s.touchdown_world - s.planned_world) < 0.01
    # walked forward (1.97 m with the 80 ms plan lock, 2.0+ without)
    assert res.steps[-1].touchdown_world[0] > 1.5


class _RandomT(CapturePointPlanner):
    """Duration random walk of +/-0.01 s per call in [0.35, 0.65] s, never ending before
    the next planner call (T >= t + 40 ms, as the MPC guarantees)."""

    def __init__(self, params, L):
        super().__init__(params, T=0.5, L=L)
        self.rng = np.random.default_rng(0)
        self.Tw = 0.5

    def plan(self, inp: PlannerInput):
        self.Tw = float(np.clip(self.Tw + self.rng.uniform(-0.01, 0.01), 0.35, 0.65))
        self.T = max(self.Tw, inp.t + 0.04)
        return super().plan(inp)


def test_duration_changing_every_call_no_fall(dm):
    """T changes at every 40 ms call (and is pushed out by the T >= t + 40 ms rule late in
    the step): no planner call after the planned touchdown time, no fall."""
    res = Walker(dm, _RandomT(ALIPParams(mass=dm.mass), L=0.2)).run(12)
    assert not res.fell, res.failure
    assert len(res.steps) == 12
    dT = [s.actual_T - s.planned_T for s in res.steps]
    # late extensions of T (foot already ~5 mm above the ground) still land up to ~30 ms
    # early; see docs/loops.md
    assert max(abs(v) for v in dT) < 0.04
    assert np.median(np.abs(dT)) < 0.02
    for s in res.steps:
        assert np.linalg.norm(s.touchdown_world - s.planned_world) < 0.06
