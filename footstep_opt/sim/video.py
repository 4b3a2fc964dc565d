"""MP4 videos of MuJoCo episodes, rendered off the loop's core.

Without a GPU, MuJoCo's offscreen rendering (Mesa's software rasterizer) takes tens of
milliseconds a frame: as long as about a hundred ticks of the loop. :class:`VideoRecorder`
therefore hands each kept frame's joint positions to a child process, which sets them on
its own copy of the model, renders the frame and encodes it, while the loop runs on. The
loop only copies ``qpos`` once per kept frame (one every ``round(1 / (fps dt))`` ticks).

:meth:`VideoRecorder.close` ends the input; with ``wait=False`` it returns at once and
:func:`wait_for_videos` later waits until every such video is written (and raises if one
failed). A process that cannot start children (a daemonic one) renders in-process, as does
``FOOTSTEP_OPT_VIDEO=inline`` in the environment.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import traceback
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

_PENDING: list[VideoRecorder] = []
"""Videos closed without waiting, not yet finished."""

_GL_CHECKED: set[tuple[int, int]] = set()
"""Frame sizes for which an offscreen GL context was opened in this process."""


def gl_context(width: int, height: int) -> Any:
    """An offscreen GL context: ``MUJOCO_GL`` if set, else EGL, then OSMesa."""
    tried: list[str] = []
    first = os.environ.get("MUJOCO_GL", "egl").lower().strip() or "egl"
    for backend in dict.fromkeys([first, "egl", "osmesa"]):
        try:
            if backend == "egl":
                os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
                from mujoco.egl import GLContext
            elif backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
                from mujoco.osmesa import GLContext
            elif backend == "glfw":
                from mujoco.glfw import GLContext
            else:
                tried.append(f"{backend}: unknown backend")
                continue
            ctx = GLContext(width, height)
            ctx.make_current()
            return ctx
        except Exception as e:  # noqa: BLE001 - report every backend's error below
            tried.append(f"{backend}: {type(e).__name__}: {e}")
    raise RuntimeError(
        "offscreen rendering is unavailable (tried " + "; ".join(tried) + "). Install EGL "
        "(libegl1) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or MUJOCO_GL=osmesa."
    )


class FrameRenderer:
    """Renders frames of ``model`` from a camera tracking the pelvis and encodes them to an
    MP4 (imageio-ffmpeg, H.264), in the calling process: no shadows, reflections or
    multisampling (without a GPU each of them makes a frame several times dearer)."""

    def __init__(
        self, model: mujoco.MjModel, path: str | Path, fps: float, width: int, height: int
    ) -> None:
        import imageio.v2 as imageio

        self.model = model
        self.width, self.height = int(width), int(height)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        model.vis.quality.offsamples = 0
        self.ctx = gl_context(self.width, self.height)
        self.scene = mujoco.MjvScene(model, maxgeom=2000)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.opt = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.cam.trackbodyid = model.body("pelvis").id
        self.cam.distance, self.cam.azimuth, self.cam.elevation = 3.2, 120.0, -15.0
        self.mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.mjr)
        self.viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self.rgb = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        # x264's "veryfast" preset: half the encoder's CPU time of its default, for these
        # flat-shaded frames at a similar size
        self.writer = imageio.get_writer(
            str(p), fps=fps, codec="libx264", quality=6, macro_block_size=8,
            ffmpeg_params=["-preset", "veryfast"],
        )  # fmt: skip
        self.frames = 0

    def frame(self, data: mujoco.MjData) -> None:
        """Render and append one frame of ``data`` (its current kinematics)."""
        mujoco.mjv_updateScene(
            self.model, data, self.opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        mujoco.mjr_render(self.viewport, self.scene, self.mjr)
        mujoco.mjr_readPixels(self.rgb, None, self.viewport, self.mjr)
        self.writer.append_data(self.rgb[::-1])
        self.frames += 1

    def close(self) -> None:
        """Finish the file and release the GL context."""
        self.writer.close()
        self.mjr.free()
        try:
            self.ctx.free()
        except Exception:  # noqa: BLE001 - best effort
            pass


def _render_worker(model: mujoco.MjModel, path: str, fps: float, width: int, height: int,
                   frames: Any, done: Any) -> None:  # fmt: skip
    """The child process: joint positions from ``frames`` (None ends), one frame each;
    ``done`` gets ``("ok", n_frames)`` or ``("error", text)``."""
    try:
        data = mujoco.MjData(model)
        r = FrameRenderer(model, path, fps, width, height)
        while (qpos := frames.get()) is not None:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            r.frame(data)
        r.close()
        done.put(("ok", r.frames))
    except BaseException:  # noqa: BLE001 - the parent reports it
        done.put(("error", traceback.format_exc(limit=4)))


def _inline() -> bool:
    return os.environ.get("FOOTSTEP_OPT_VIDEO", "").lower() == "inline" or bool(
        mp.current_process().daemon
    )


class VideoRecorder:
    """MP4 of the episode from a camera tracking the pelvis (module docstring).

    Parameters
    ----------
    model : mujoco.MjModel
    path : path
        Output ``.mp4`` file (its directory is created).
    fps : float
        Frame rate, 1/s (one frame every ``round(1 / (fps dt))`` ticks).
    width, height : int
        Pixels.

    Raises
    ------
    RuntimeError
        When this machine has no offscreen GL (checked here, before the episode).
    """

    def __init__(
        self, model: mujoco.MjModel, path: str | Path, fps: float, width: int, height: int
    ) -> None:
        self.path = Path(path)
        self.every = max(1, round(1.0 / (fps * model.opt.timestep)))
        self.frames = 0
        self._inline: FrameRenderer | None = None
        self._proc: Any = None
        self._ended = False
        if _inline():
            self._inline = FrameRenderer(model, path, fps, width, height)
            return
        key = (int(width), int(height))
        if key not in _GL_CHECKED:  # fail here, not after the walk, without offscreen GL
            gl_context(*key).free()
            _GL_CHECKED.add(key)
        ctx = mp.get_context("spawn")  # a fresh process: no state of the loop's libraries
        self._frames, self._done = ctx.Queue(), ctx.Queue()
        self._proc = ctx.Process(
            target=_render_worker,
            args=(model, str(self.path), fps, width, height, self._frames, self._done),
            name="footstep-opt-video",
        )
        self._proc.start()

    def frame(self, data: mujoco.MjData) -> None:
        """Append one frame of ``data`` (its joint positions, rendered by the child)."""
        if self._inline is not None:
            self._inline.frame(data)
        else:
            self._frames.put(data.qpos.copy())
        self.frames += 1

    def close(self, wait: bool = True) -> None:
        """End the video; with ``wait``, until the file is written (RuntimeError if the
        renderer failed). Without, :func:`wait_for_videos` waits for it."""
        if self._inline is not None:
            self._inline.close()
            self._inline = None
            return
        if self._proc is None:
            return
        if not self._ended:
            self._frames.put(None)
            self._ended = True
        if not wait:
            if self not in _PENDING:
                _PENDING.append(self)
            return
        self._finish()

    def _finish(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            status, info = self._done.get(timeout=max(60.0, 1.0 * self.frames))
        except queue.Empty:
            status, info = "error", "the renderer gave no answer"
        proc.join(timeout=30)
        if proc.is_alive():
            proc.kill()
        if self in _PENDING:
            _PENDING.remove(self)
        if status != "ok":
            raise RuntimeError(f"video {self.path} failed: {info}")


def wait_for_videos() -> None:
    """Wait until every video closed with ``wait=False`` is written; RuntimeError naming
    the ones that failed."""
    errors = []
    for v in list(_PENDING):
        try:
            v._finish()
        except RuntimeError as exc:
            errors.append(str(exc))
    if errors:
        raise RuntimeError("; ".join(errors))
