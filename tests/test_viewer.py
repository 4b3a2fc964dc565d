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
