"""Every script of examples/ runs: each in a fresh interpreter, on this checkout's package."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, env: dict | None = None) -> str:
    """Run ``examples/NAME.py ARGS`` with this checkout first on the path; its stdout."""
    e = {**os.environ, **(env or {})}
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), *e.get("PYTHONPATH", "").split(os.pathsep)])
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), *args],
        capture_output=True, text=True, env=e, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    return done.stdout


def test_every_example_is_tested_and_documented():
    names = sorted(p.stem for p in EXAMPLES.glob("*.py"))
    tested = {n.removeprefix("test_") for n in globals() if n.startswith("test_")}
    assert names and all(any(n in t for t in tested) for n in names), names
    docs = (ROOT / "docs" / "api.md").read_text()
    for n in names:
        assert f"examples/{n}.py" in docs, n
        assert (EXAMPLES / f"{n}.py").read_text().startswith('"""'), n


@pytest.mark.slow
def test_plan_one_step():
    out = run_example("plan_one_step")
    assert "ipopt: touchdown" in out and "sqp-osqp: touchdown" in out
    gap = float(out.split("largest touchdown difference: ")[1].split(" m")[0])
    assert gap < 1e-5  # the same NLP on both backends


@pytest.mark.slow
@pytest.mark.closed_loop
def test_own_course(tmp_path):
    out = run_example("own_course", str(tmp_path))
    assert out.count("stone 5:") == 2 and "mine (1 push)" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["profile"] == "mine" and summary["steps_total"] == 5
    assert (tmp_path / "mine.toml").exists()


@pytest.mark.slow
@pytest.mark.closed_loop
def test_own_backend():
    out = run_example("own_backend")
    lines = [ln for ln in out.splitlines() if "completed=" in ln]
    assert [ln.split(":")[0].strip() for ln in lines] == ["ipopt", "ipopt-loose"]


@pytest.mark.slow
@pytest.mark.closed_loop
@pytest.mark.parametrize("reader", ["pandas", "csv"])
def test_small_sweep(tmp_path, reader):
    env = {}
    if reader == "pandas":
        pytest.importorskip("pandas")
    else:  # an interpreter where pandas does not import: the csv reader
        hide = tmp_path / "hide"
        hide.mkdir()
        (hide / "pandas.py").write_text("raise ImportError('pandas hidden for this test')\n")
        env["PYTHONPATH"] = str(hide)
    out = run_example("small_sweep", str(tmp_path / "sweep"), env=env)
    assert "8 episodes" in out and "fixed-timing-osqp" in out and "sqp-osqp" in out
    assert ("rmse_m (median)" in out) == (reader == "csv")  # the reader that ran
    with (tmp_path / "sweep" / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted({r["backend"] for r in rows}) == ["fixed-timing-osqp", "sqp-osqp"]
    assert len(rows) == 8


def _gl_available() -> bool:
    """Whether offscreen GL (``MUJOCO_GL``, default EGL, or OSMesa) works here."""
    probe = "from footstep_opt.sim.video import gl_context; gl_context(32, 32)"
    e = {**os.environ, "PYTHONPATH": str(ROOT)}
    e.setdefault("MUJOCO_GL", "egl")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, env=e, timeout=120)
    return r.returncode == 0


@pytest.mark.slow
@pytest.mark.closed_loop
def test_mujoco_video(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    if not _gl_available():
        pytest.skip("no offscreen GL (EGL or OSMesa) on this machine")
    out = run_example("mujoco_video", str(tmp_path), "1", env={"MUJOCO_GL": os.environ.get(
        "MUJOCO_GL", "egl")})  # fmt: skip
    assert "1/1 stones" in out or "0/1 stones" in out
    import imageio.v2 as imageio
    import numpy as np

    frames = imageio.mimread(tmp_path / "episode.mp4", memtest=False)
    assert len(frames) > 10
    assert float(np.std(frames[len(frames) // 2])) > 5.0  # a picture, not a blank frame
    assert json.loads((tmp_path / "summary.json").read_text())["sim"] == "mujoco"
