"""What the MuJoCo loop's model residual is made of (the part of it that remains above the
1 cm bound: bias, spread, and what the gait explains).

For each ``steps.csv`` given (``footstep-opt run --sim mujoco ...``), per axis:

* the RMS of ``model_res_x`` / ``model_res_y`` (the loop's ``model_residual_rms_m``),
* its mean (a bias: the same error on every step) and the RMS about the mean,
* the part that a linear function of the step's gait explains (least squares, in sample,
  so an upper bound of what a gait-dependent step-to-step map could remove): features
  1, the previous step's duration T, its length u_x, width |u_y| and their changes from
  the step before; the y residual is taken with the swing side's sign.

Descriptive only: nothing here is fitted into the shipped model.

Usage: ``python -m footstep_studies.residual_floor STEPS.csv [STEPS.csv ...] [--pool]
[--cross]``; ``--pool`` also fits all steps together, ``--cross`` fits each file's
regression on the other files' steps (out of sample). Feeds docs/loops.md (the model
residual).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def load(path: str | Path) -> dict[str, np.ndarray]:
    """Per step k >= 3 of one episode: residuals, the step k-1 gait and its change.

    The residual of step k is predicted from step k-1: its duration ``T[k-1]`` and its
    step ``u[k-1] = touchdown[k-1] - touchdown[k-2]`` (step k-1's stance is step k-2's
    touchdown).
    """
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    val = {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}
    td = np.column_stack([val["touchdown_x"], val["touchdown_y"]])
    T, failed = val["actual_T"], val["failed"]
    cols: dict[str, list[float]] = {k: [] for k in ("rx", "ry", "T", "ux", "uy", "dT", "dux",
                                                    "duy")}  # fmt: skip
    for k in range(3, len(rows)):
        if failed[k] or not np.isfinite(val["model_res_x"][k]):
            continue
        u1, u2 = td[k - 1] - td[k - 2], td[k - 2] - td[k - 3]
        side = np.sign(u1[1]) or 1.0
        cols["rx"].append(val["model_res_x"][k])
        cols["ry"].append(val["model_res_y"][k] * side)
        cols["T"].append(T[k - 1])
        cols["ux"].append(u1[0])
        cols["uy"].append(abs(u1[1]))
        cols["dT"].append(T[k - 1] - T[k - 2])
        cols["dux"].append(u1[0] - u2[0])
        cols["duy"].append(abs(u1[1]) - abs(u2[1]))
    return {k: np.asarray(v) for k, v in cols.items()}


def features(d: dict[str, np.ndarray]) -> np.ndarray:
    """The gait regressors of every step (columns: 1, T, u_x, |u_y| and their changes)."""
    return np.column_stack([np.ones_like(d["T"]), d["T"], d["ux"], d["uy"], d["dT"], d["dux"],
                            d["duy"]])  # fmt: skip


def describe(
    d: dict[str, np.ndarray], fit: dict[str, np.ndarray] | None = None
) -> dict[str, list[float]]:
    """RMS, mean, RMS about the mean, RMS left by the gait regression, per axis (m).

    ``fit``: the steps the regression is fitted on (default ``d`` itself, in sample).
    """
    fit = d if fit is None else fit
    X, Xf = features(d), features(fit)
    res = {"rms": [], "mean": [], "about_mean": [], "left_by_gait_fit": []}
    for key in ("rx", "ry"):
        y, yf = d[key], fit[key]
        res["rms"].append(float(np.sqrt(np.mean(y**2))))
        res["mean"].append(float(np.mean(y)))
        res["about_mean"].append(float(np.std(y)))
        if len(yf) > Xf.shape[1] + 2:
            c, *_ = np.linalg.lstsq(Xf, yf, rcond=None)
            res["left_by_gait_fit"].append(float(np.sqrt(np.mean((y - X @ c) ** 2))))
        else:
            res["left_by_gait_fit"].append(float("nan"))
    return res


def _fmt(v: list[float]) -> str:
    return " / ".join(f"{1e3 * x:6.1f}" for x in v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("steps", nargs="+", help="steps.csv files of MuJoCo runs")
    ap.add_argument("--pool", action="store_true", help="also fit all steps together")
    ap.add_argument(
        "--cross",
        action="store_true",
        help="fit the gait regression of each file on the other files' steps (out of sample)",
    )
    a = ap.parse_args()
    print("x / y, mm: rms | mean | about the mean | left by a gait fit | steps")
    data = [load(p) for p in a.steps]
    for i, (p, d) in enumerate(zip(a.steps, data, strict=True)):
        others = [o for j, o in enumerate(data) if j != i]
        fit = {k: np.concatenate([o[k] for o in others]) for k in d} if a.cross else None
        r = describe(d, fit)
        print(f"{p}: {_fmt(r['rms'])} | {_fmt(r['mean'])} | {_fmt(r['about_mean'])} | "
              f"{_fmt(r['left_by_gait_fit'])} | {len(d['rx'])}")  # fmt: skip
    if a.pool and len(data) > 1:
        pooled = {k: np.concatenate([d[k] for d in data]) for k in data[0]}
        r = describe(pooled)
        print(f"pooled: {_fmt(r['rms'])} | {_fmt(r['mean'])} | {_fmt(r['about_mean'])} | "
              f"{_fmt(r['left_by_gait_fit'])} | {len(pooled['rx'])}")  # fmt: skip


if __name__ == "__main__":
    main()
