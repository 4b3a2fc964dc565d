"""MuJoCo loop hardening: blow-ups end the episode, WBC fallbacks, self-collision."""

import numpy as np
import pytest

import footstep_opt.sim.loop as loop
from footstep_opt.sim.standin import CourseCapturePlanner
from footstep_opt.terrain import build_course


def _short_flat():
    return build_course("flat", [0.3], [0.0], approach_steps=2, flat=True)


class _Injector(CourseCapturePlanner):
    """On its ``at``-th call, writes ``value`` into the MuJoCo state (mid-episode)."""

    def __init__(self, box, at, value, field="qvel", index=7):
        super().__init__()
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
