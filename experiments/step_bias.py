"""Where the touchdowns and plans of MuJoCo runs land against their stones (docs/mujoco.md).

Usage: ``python experiments/step_bias.py STEPS.csv [STEPS.csv ...]`` (``steps.csv`` of
``footstep-opt run --sim mujoco ...`` or of ``compare``). Per file, over the steps from the
fourth on (the gait settled; mm and s): the mean and RMS touchdown error against the
stone centre per axis (world x, y), the mean planned position against it in x, the mean
actual duration and the mean initial DCM ``z0_x``. Descriptive only.
"""

from __future__ import annotations

import csv
import sys

import numpy as np

FIRST = 3


def bias(path: str) -> str:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))[FIRST:]
    if not rows:
        raise SystemExit(f"{path}: fewer than {FIRST + 1} steps")

    def col(k: str) -> np.ndarray:
        return np.array([float(r[k]) for r in rows])

    ex, ey = col("touchdown_x") - col("stone_x"), col("touchdown_y") - col("stone_y")
    px = col("planned_x") - col("stone_x")
    rx, ry = (1e3 * np.sqrt(np.mean(e**2)) for e in (ex, ey))
    return (
        f"{path}: touchdown - stone x mean {1e3 * ex.mean():+.1f} rms {rx:.1f}"
        f", y mean {1e3 * ey.mean():+.1f} rms {ry:.1f} mm; "
        f"plan - stone x mean {1e3 * px.mean():+.1f} mm; T {col('actual_T').mean():.3f} s; "
        f"z0_x {col('z0_x').mean():.4f} m ({len(rows)} steps)"
    )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for p in sys.argv[1:]:
        print(bias(p))
