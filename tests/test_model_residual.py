"""Model residual (docs/outputs.md): per step in steps.csv, per episode in summary.json."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from footstep_opt.alip import ALIPParams
from footstep_opt.episode import StepRecord, model_residuals
from footstep_opt.planner import make_planner
from footstep_opt.rom import run_episode
from footstep_opt.terrain import make_course
from tests.helpers import CapturePointPlanner


def recompute_from_csv(path, lam) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(stone, residual in the file, residual recomputed from the file's other columns) for
    every row whose two predecessors are in the file (the stance of step k-1 is the
    touchdown of step k-2)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    lam = np.asarray(lam, dtype=float)
    for a, b, c in zip(rows, rows[1:], rows[2:], strict=False):
        f = {k: float(v) for k, v in b.items() if v != ""}
        u = np.array(
            [f["touchdown_x"] - float(a["touchdown_x"]), f["touchdown_y"] - float(a["touchdown_y"])]
        )
        pred = np.exp(lam * f["actual_T"]) * np.array([f["z0_x"], f["z0_y"]]) - u
        got = np.array([float(c["z0_x"]), float(c["z0_y"])]) - pred
        out.append(
            (int(c["step"]), np.array([float(c["model_res_x"]), float(c["model_res_y"])]), got)
        )
    return out


@pytest.mark.closed_loop
def test_rom_residual_is_zero_and_recomputable(tmp_path) -> None:
    # the ROM *is* the planner's ALIP: the residual is rounding error
    course = make_course("II", seed=3)
    res = run_episode(course, make_planner("mpc", "sqp-osqp"), seed=3)
    s = res.summary
    assert s["completed"]
    assert s["planner_model"]["lambda"] == pytest.approx([ALIPParams().lam] * 2)
    rms = s["model_residual_rms_m"]
    assert len(rms) == 2 and max(rms) < 1e-12
    assert math.isnan(res.steps[0].model_res_x)  # no previous step
    res.write(tmp_path)
    d = json.loads((tmp_path / "summary.json").read_text())
    lam = d["planner_model"]["lambda"]
    rows = recompute_from_csv(tmp_path / "steps.csv", lam)
    assert len(rows) == course.n_stones - 2
    for _, stored, again in rows:
        np.testing.assert_allclose(stored, again, atol=1e-12)


@pytest.mark.closed_loop
def test_rom_residual_sees_a_model_mismatch(tmp_path) -> None:
    # a planner model of another height: the residual is the known growth error
    course = make_course("flat")
    res = run_episode(course, CapturePointPlanner(), seed=0)
    lam_wrong = ALIPParams(height=1.0).lam
    r = model_residuals(res.steps, [lam_wrong, lam_wrong])
    lam = ALIPParams().lam
    for a, v in zip(res.steps, r[1:], strict=False):
        z = np.array([a.z0_x, a.z0_y])
        np.testing.assert_allclose(
            v, (np.exp(lam * a.actual_T) - np.exp(lam_wrong * a.actual_T)) * z, atol=1e-12
        )
    assert np.nanmax(np.abs(r[:, 0])) > 0.01


def test_residual_per_axis_lambda_and_gaps() -> None:
    def rec(i, z, T, td, st):
        return StepRecord(i, i, 1, 0, 0, td[0], td[1], 0, 0, T, T, z[0], z[1], 0.0,
                          stance_x=st[0], stance_y=st[1])  # fmt: skip

    a = rec(0, (0.1, 0.2), 0.5, (0.3, 0.1), (0.0, 0.0))
    b = rec(1, (0.05, -0.1), 0.4, (0.6, -0.1), (0.3, 0.1))
    c = rec(3, (0.0, 0.0), 0.4, (0.9, 0.1), (0.6, -0.1))  # step 2 missing
    r = model_residuals([a, b, c], [2.0, 3.0])
    want = np.array([0.05, -0.1]) - (np.exp(np.array([2.0, 3.0]) * 0.5) * [0.1, 0.2] - [0.3, 0.1])
    np.testing.assert_allclose(r[1], want)
    assert np.isnan(r[0]).all() and np.isnan(r[2]).all()
