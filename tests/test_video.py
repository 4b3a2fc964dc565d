"""Videos rendered in a child process: the frames of the in-process renderer, errors that
reach the caller, and a background video that the caller waits for."""

import mujoco
import numpy as np
import pytest

from footstep_opt.sim import video
from footstep_opt.sim.model import DigitModel


def _gl() -> bool:
    try:
        video.gl_context(32, 32).free()
    except RuntimeError:
        return False
    return True


pytestmark = pytest.mark.skipif(not _gl(), reason="no offscreen GL (EGL or OSMesa) here")


def _record(path, frames: int = 12, wait: bool = True) -> video.VideoRecorder:
    dm = DigitModel()
    dm.reset_standing()
    rec = video.VideoRecorder(dm.model, path, fps=30, width=160, height=96)
    for k in range(frames):
        dm.data.qpos[0] = 0.02 * k  # the robot walks out of the picture's centre
        mujoco.mj_forward(dm.model, dm.data)
        rec.frame(dm.data)
    rec.close(wait=wait)
    return rec


def _frames(path) -> list:
    import imageio.v2 as imageio

    return imageio.mimread(path, memtest=False)


def test_the_child_renders_the_frames_the_inline_renderer_does(tmp_path, monkeypatch):
    child = _record(tmp_path / "child.mp4")
    assert child._inline is None  # rendered by the child process
    monkeypatch.setenv("FOOTSTEP_OPT_VIDEO", "inline")
    inline = _record(tmp_path / "inline.mp4")
    a, b = _frames(tmp_path / "child.mp4"), _frames(tmp_path / "inline.mp4")
    assert len(a) == len(b) == 12 == child.frames == inline.frames
    assert float(np.std(a[6])) > 5.0  # a picture, not a blank frame
    # the same scene, frame by frame (up to the encoder's rounding)
    diff = np.abs(np.asarray(a[6], float) - np.asarray(b[6], float)).mean()
    assert diff < 3.0


def test_a_background_video_is_written_when_waited_for(tmp_path):
    rec = _record(tmp_path / "bg.mp4", wait=False)
    assert rec in video._PENDING
    video.wait_for_videos()
    assert rec not in video._PENDING
    assert len(_frames(tmp_path / "bg.mp4")) == 12


def test_a_renderer_that_fails_raises_with_the_path(tmp_path):
    target = tmp_path / "taken.mp4"
    target.mkdir()  # a folder where the file should go: the encoder cannot write it
    with pytest.raises(RuntimeError, match="taken.mp4"):
        _record(target, frames=3)
