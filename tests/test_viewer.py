"""``run --viewer``: MuJoCo's live viewer, or one error line where no display can show it."""

from __future__ import annotations

import pytest

from footstep_opt.cli import main
from footstep_opt.sim.viewer import ViewerError, check_display

RUN = ["run", "--sim", "mujoco", "--viewer", "--backend", "sqp-osqp", "--steps", "1"]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_no_display_is_one_error_line_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewerError, match="no display"):
        check_display()
    assert main([*RUN, "--out", str(tmp_path / "out")]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("error: --viewer: no display") and "--render" in line
    assert not (tmp_path / "out").exists()


def test_a_display_that_cannot_be_opened_is_one_error_line(tmp_path, monkeypatch, capsys):
    """MuJoCo's viewer would end the process on such a display; the check says why first."""
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":97")
    assert main([*RUN, "--out", str(tmp_path / "out")]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("error: --viewer: ") and ":97" in line
    assert not (tmp_path / "out").exists()


def test_the_viewer_needs_the_mujoco_loop(tmp_path, capsys):
    assert main(["run", "--sim", "rom", "--viewer", "--out", str(tmp_path / "out")]) == 2
    assert _one_error_line(capsys) == "error: --viewer needs --sim mujoco"


class _Handle:
    """A stand-in for the passive viewer's handle."""

    def __init__(self):
        self.syncs, self.running, self.closed = 0, True, False

    def sync(self):
        self.syncs += 1

    def is_running(self):
        return self.running

    def close(self):
        self.closed = True


def test_the_live_viewer_syncs_at_its_rate_and_stops_with_its_window(monkeypatch):
    """Where a display exists: one window sync every 1/fps s of simulated time (not paced
    here), none after the window was closed, and a viewer that fails to start is a
    ViewerError, not a crash."""
    import glfw
    import mujoco
    import mujoco.viewer

    from footstep_opt.sim import viewer

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(glfw, "init", lambda: True)
    handle = _Handle()
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda m, d, **kw: handle)
    xml = "<mujoco><worldbody><geom size='1'/></worldbody></mujoco>"
    model = mujoco.MjModel.from_xml_string(xml)
    model.opt.timestep = 0.001
    v = viewer.LiveViewer(model, mujoco.MjData(model), fps=50.0, realtime=False)
    assert v.every == 20
    for n in range(1, 101):
        v.tick(n)
    assert handle.syncs == 5
    handle.running = False
    for n in range(101, 201):
        v.tick(n)
    assert handle.syncs == 5
    v.close()
    assert handle.closed

    def broken(m, d, **kw):
        raise RuntimeError("no GL")

    monkeypatch.setattr(mujoco.viewer, "launch_passive", broken)
    with pytest.raises(ViewerError, match="did not start: RuntimeError: no GL"):
        viewer.LiveViewer(model, mujoco.MjData(model))
