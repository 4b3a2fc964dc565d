"""A MuJoCo episode of the Digit with a video.

Run: ``python examples/mujoco_video.py [OUT_DIR] [STONES]`` (default: a temporary folder,
2 stones). Writes ``OUT_DIR/episode.mp4`` and the episode's ``summary.json`` and
``steps.csv``. The video is rendered offscreen: ``MUJOCO_GL=egl`` (set here when unset) or
``osmesa``; it needs the ``video`` extra (imageio, imageio-ffmpeg). A live window instead:
``footstep-opt run --sim mujoco --viewer ...`` on a machine with a display.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco creates a GL context

from footstep_opt import api  # noqa: E402


def main(out: Path, stones: int) -> None:
    res = api.run_episode("II", "sqp-osqp", sim="mujoco", seed=0, steps=stones,
                          render=out / "episode.mp4")  # fmt: skip
    res.write(out)
    s = res.summary
    print(f"mujoco II: completed={s['completed']} {s['steps_completed']}/{s['steps_total']} "
          f"stones, {s['sim_s']:.1f} s simulated in {s['wall_s']:.1f} s")  # fmt: skip
    print(f"-> {out / 'episode.mp4'} ({(out / 'episode.mp4').stat().st_size} bytes)")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    main(out, int(sys.argv[2]) if len(sys.argv) > 2 else 2)
