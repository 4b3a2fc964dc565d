"""One's own course, from arrays and from a TOML file, walked in the reduced-order loop.

Run: ``python examples/own_course.py [OUT_DIR]``. Writes ``OUT_DIR/mine.toml`` (the
course as a profile file, docs/courses.md) and ``OUT_DIR/run`` (``summary.json`` and
``steps.csv`` of the episode); prints the outcome and each stone's touchdown error.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from footstep_opt import api

L = [0.30, 0.25, 0.35, 0.30, 0.30]
"""Forward distance of each stone from the previous one, m."""
W = [0.00, 0.05, -0.05, 0.08, 0.00]
"""Lateral offset of each stone from the nominal step width, m."""


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    # the same course twice: from arrays, and from a profile file with a push on stone 3
    course = api.course_from_arrays(L, W, name="mine")
    toml = out / "mine.toml"
    toml.write_text(
        'name = "mine"\n'
        f"L = {L}\nW = {W}\n"
        "[[push]]\nstep = 3\nforce = [0.0, 40.0]\nt_start = 0.1\nt_end = 0.2\n"
    )
    pushed = api.load_course(str(toml))
    for c in (course, pushed):
        res = api.run_episode(c, "sqp-osqp")
        s = res.summary
        print(f"{c.name} ({len(c.pushes)} push): completed={s['completed']} "
              f"{s['steps_completed']}/{s['steps_total']} stones, "
              f"RMSE {s['rmse_m']:.4f} m")  # fmt: skip
        for r in api.step_rows(res, stones_only=True):
            print(f"  stone {r['stone']}: touchdown ({r['touchdown_x']:.3f}, "
                  f"{r['touchdown_y']:.3f}) m, error {1000 * r['err_m']:.1f} mm")  # fmt: skip
    res.write(out / "run")
    print(f"-> {out / 'run' / 'summary.json'}, {out / 'run' / 'steps.csv'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()))
