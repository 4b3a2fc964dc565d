"""The live viewer of a MuJoCo episode (``footstep-opt run --sim mujoco --viewer``).

MuJoCo's passive viewer (:func:`mujoco.viewer.launch_passive`) shows the episode while it
runs: a window on the local display, synced every ``1 / fps`` s of simulated time and paced
to real time (the loop waits when it runs faster than the clock; a slower loop plays
slower). Closing the window stops the display, not the episode.

The viewer needs a display: ``DISPLAY`` (X11) or ``WAYLAND_DISPLAY`` set, and GLFW able to
open it. :func:`check_display` tests both before anything runs and raises
:class:`ViewerError` (one line) otherwise; MuJoCo's own failure to open a window would end
the process.
"""

from __future__ import annotations

import os
import time
import warnings
from typing import Any


class ViewerError(RuntimeError):
    """The live viewer cannot start (no display, or GLFW cannot open it)."""


def check_display() -> None:
    """Raise :class:`ViewerError` unless a display exists that GLFW can open.

    Checked: ``DISPLAY`` or ``WAYLAND_DISPLAY`` is set, the ``glfw`` module imports and
    ``glfw.init()`` succeeds (it returns False, where MuJoCo's viewer would abort, when the
    display cannot be opened).
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerError(
            "no display (DISPLAY and WAYLAND_DISPLAY are unset): the live viewer needs one; "
            "use --render for a video instead"
        )
    try:
        import glfw
    except Exception as exc:  # noqa: BLE001 - any import failure means no viewer
        raise ViewerError(f"the viewer needs GLFW: {type(exc).__name__}: {exc}") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ok = glfw.init()
    if not ok:
        why = "; ".join(str(w.message) for w in caught) or "glfw.init() failed"
        where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        raise ViewerError(f"cannot open the display {where}: {why}")


class LiveViewer:
    """A passive MuJoCo viewer on ``model`` / ``data``, synced from the loop's ticks.

    Parameters
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
        The simulation's data (read when the window syncs).
    fps : float
        Window updates per second of simulated time.
    realtime : bool
        Wait so that simulated time does not run ahead of wall time.

    Raises
    ------
    ViewerError
        No display (:func:`check_display`) or the viewer failed to start.
    """

    def __init__(self, model: Any, data: Any, fps: float = 60.0, realtime: bool = True):
        check_display()
        try:
            import mujoco.viewer

            self.handle = mujoco.viewer.launch_passive(
                model, data, show_left_ui=False, show_right_ui=False
            )
        except Exception as exc:  # noqa: BLE001 - one error line at the user
            why = f"{type(exc).__name__}: {exc}"
            raise ViewerError(f"the MuJoCo viewer did not start: {why}") from None
        self.dt = float(model.opt.timestep)
        self.every = max(1, round(1.0 / (fps * self.dt)))
        self.realtime = realtime
        self.t0 = time.perf_counter()

    def tick(self, n: int) -> None:
        """Tick ``n`` of the episode (1-based): sync the window every ``every`` ticks."""
        if n % self.every or not self.handle.is_running():
            return
        self.handle.sync()
        if self.realtime:
            ahead = n * self.dt - (time.perf_counter() - self.t0)
            if ahead > 0:
                time.sleep(ahead)

    def close(self) -> None:
        """Close the window."""
        try:
            self.handle.close()
        except Exception:  # noqa: BLE001 - best effort
            pass
