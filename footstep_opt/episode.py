"""Simulator-agnostic episode results: per-step records, summary, ``summary.json``/``steps.csv``.

Both closed loops (the reduced-order ALIP loop in :mod:`footstep_opt.rom` and the MuJoCo
loop) fill :class:`StepRecord` objects, call :func:`build_summary` and return an
:class:`EpisodeResult`; :meth:`EpisodeResult.write` produces the files documented in
docs/outputs.md.

Definitions
-----------
* Step position error ``err_m``: distance between the touchdown foot centre and its stone
  centre (world frame, m). ``rmse_m`` and ``max_err_m`` are over the stones *reached*:
  the stone touchdowns that did not fail (a failed touchdown is not a reached stone).
* ``violations``: stone touchdowns outside their 0.2 x 0.1 box beyond 1 mm (not checked on
  continuous ground, i.e. profile ``flat``).
* ``tracking_rmse_m`` / ``duration_err_max_s``: every stone touchdown (failed one included)
  against the last plan before it (position; duration).
* ``failure``: ``null`` or ``{"step": k, "reason": text}`` with ``k`` the stone number
  (1-based) of the step in progress when the episode failed, ``0`` when it failed during
  the approach steps, ``n_stones + j`` on exit step ``j`` (and after the exit).
* ``completed``: every stone reached without a failed step, and the exit after them
  walked (``exit``: two steps onto the exit strip, then MuJoCo 1 s standing, ROM the DCM
  inside its bounds).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.provenance import provenance

STEPS_COLUMNS: tuple[str, ...] = (
    "step",
    "stone_x",
    "stone_y",
    "touchdown_x",
    "touchdown_y",
    "planned_x",
    "planned_y",
    "planned_T",
    "actual_T",
    "z0_x",
    "z0_y",
    "err_m",
    "failed",
    "model_res_x",
    "model_res_y",
)
"""Columns of ``steps.csv`` (world frame, m and s; one row per stone reached or failed;
``model_res_*``: :func:`model_residuals`, stance frame, m, empty when undefined)."""

SUMMARY_FIELDS: tuple[str, ...] = (
    "sim",
    "profile",
    "planner",
    "backend",
    "horizon",
    "seed",
    "trial",
    "completed",
    "steps_total",
    "steps_completed",
    "failure",
    "rmse_m",
    "max_err_m",
    "violations",
    "tracking_rmse_m",
    "duration_err_max_s",
    "solve_ms",
    "solver_failures",
    "sim_s",
    "wall_s",
    "realtime_factor",
    "model_residual_rms_m",
    "planner_model",
    "exit",
)
"""Fields of ``summary.json``, in order."""


@dataclass
class StepRecord:
    """One completed (or failed) touchdown.

    Attributes
    ----------
    course_step : int
        0-based course step (approach included), as in ``PlannerInput.step``.
    stone : int or None
        Stone number (1-based), None for approach steps.
    side : int
        Swing side (+1: left foot landed).
    stone_x, stone_y : float
        Target (stone or approach box) centre, world, m.
    touchdown_x, touchdown_y : float
        Actual touchdown foot centre, world, m.
    planned_x, planned_y, planned_T : float
        Last plan before touchdown: world position (m) and step duration (s).
    actual_T : float
        Actual step duration, s.
    z0_x, z0_y : float
        Initial DCM of this step (at its start, in its contact frame: relative to the
        stance foot), m.
    err_m : float
        ``|touchdown - stone centre|``, m.
    failed : bool
        This touchdown failed the episode (outside its stone box beyond 1 mm).
    stance_x, stance_y : float
        Stance foot centre during the step, world, m.
    t_start : float
        Episode time at the start of the step, s.
    model_res_x, model_res_y : float
        Model residual of this step's initial DCM (:func:`model_residuals`), stance frame,
        m; NaN for the first step of an episode.
    """

    course_step: int
    stone: int | None
    side: int
    stone_x: float
    stone_y: float
    touchdown_x: float
    touchdown_y: float
    planned_x: float
    planned_y: float
    planned_T: float
    actual_T: float
    z0_x: float
    z0_y: float
    err_m: float
    failed: bool = False
    stance_x: float = math.nan
    stance_y: float = math.nan
    t_start: float = math.nan
    model_res_x: float = math.nan
    model_res_y: float = math.nan

    @property
    def is_stone(self) -> bool:
        """True for stone steps (approach steps excluded)."""
        return self.stone is not None

    def csv_row(self) -> list[Any]:
        """The ``steps.csv`` row (``step`` = stone number)."""
        vals: list[Any] = [self.stone]
        for c in STEPS_COLUMNS[1:]:
            if c == "failed":
                vals.append(int(bool(self.failed)))
            else:
                vals.append(float(getattr(self, c)))
        return vals


@dataclass
class EpisodeResult:
    """Outcome of one episode.

    Attributes
    ----------
    summary : dict
        The ``summary.json`` fields (:data:`SUMMARY_FIELDS`).
    steps : list[StepRecord]
        Every touchdown, approach steps included (``steps.csv`` keeps the stones).
    trace : dict[str, numpy.ndarray] or None
        Decimated time trace for figures (keys depend on the simulator; the ROM gives
        ``t``, ``com`` (n, 2), ``dcm`` (n, 2), ``stance`` (n, 2), ``step`` (n,), world, m).
    errors : list[str]
        Messages of planner exceptions caught in the loop (counted as solver failures).
    calls : list[tuple]
        Every planner call, rows of :data:`footstep_opt.closed_loop.CALL_COLUMNS`
        (``calls.csv``).
    planner_calls : int or None
        Counted planner calls of the episode (the denominator of ``solver_failures``;
        None when the loop did not count them).
    """

    summary: dict[str, Any]
    steps: list[StepRecord] = field(default_factory=list)
    trace: dict[str, np.ndarray] | None = None
    errors: list[str] = field(default_factory=list)
    calls: list[tuple] = field(default_factory=list)
    planner_calls: int | None = None

    @property
    def stone_steps(self) -> list[StepRecord]:
        """Records of the stone steps only."""
        return [s for s in self.steps if s.is_stone]

    @property
    def completed(self) -> bool:
        """True when every stone was reached without a failed step."""
        return bool(self.summary["completed"])

    def write(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write ``summary.json`` and ``steps.csv`` into ``out_dir`` (created if needed),
        and the time trace (if any) as ``trace.npz`` for the figures (with
        ``stone_t_start``: the start time of each ``steps.csv`` row, s).

        Returns
        -------
        (summary_path, steps_path)
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        sp = out / "summary.json"
        cp = out / "steps.csv"
        buf = io.StringIO()
        wr = csv.writer(buf)
        wr.writerow(STEPS_COLUMNS)
        for s in self.stone_steps:
            wr.writerow([_fmt(v) for v in s.csv_row()])
        write_atomic(cp, buf.getvalue())
        if self.calls:
            write_calls_csv(self.calls, out / "calls.csv")
        # summary.json last: its presence means the run directory is complete
        doc = {**json_safe(self.summary), "provenance": provenance()}
        write_atomic(sp, json.dumps(doc, indent=2, allow_nan=False) + "\n")
        if self.trace:
            arrays = {k: np.asarray(v) for k, v in self.trace.items()}
            # start times of the steps.csv rows (not a steps.csv column: that file's columns
            # are a contract), so that figures from disk can mark the push windows
            arrays["stone_t_start"] = np.array([s.t_start for s in self.stone_steps], float)
            np.savez_compressed(out / "trace.npz", **arrays)
        return sp, cp


def write_calls_csv(calls: list[tuple], path: str | Path) -> Path:
    """Write the planner calls (:data:`footstep_opt.closed_loop.CALL_COLUMNS`) as CSV."""
    from footstep_opt.closed_loop import CALL_COLUMNS

    buf = io.StringIO()
    wr = csv.writer(buf)
    wr.writerow(CALL_COLUMNS)
    for row in calls:
        wr.writerow([_fmt(v) for v in row])
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, buf.getvalue())


def read_calls_csv(path: str | Path) -> list[tuple]:
    """Read a ``calls.csv`` back: tuples of (step, t, stance_x, stance_y, xi_x, xi_y,
    swing_side, ok) with ints and floats."""
    rows = []
    with Path(path).open(encoding="utf-8", newline="") as f:
        for r in csv.DictReader(f):
            rows.append(
                (
                    int(r["step"]),
                    float(r["t"]),
                    float(r["stance_x"]),
                    float(r["stance_y"]),
                    float(r["xi_x"]),
                    float(r["xi_y"]),
                    int(r["swing_side"]),
                    int(r["ok"]),
                )
            )
    return rows


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same directory and a
    rename, so that a reader (or a resumed run after a crash) sees the old file or the new
    one, never half of it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def planner_identity(planner: Any) -> tuple[str, str | None, int | None]:
    """``(name, backend, horizon)`` from ``planner.name``, ``.backend_name``, ``.horizon``.

    Missing attributes give the class name, None and None.
    """
    name = getattr(planner, "name", None) or type(planner).__name__
    backend = getattr(planner, "backend_name", None)
    horizon = getattr(planner, "horizon", None)
    return (
        str(name),
        None if backend is None else str(backend),
        None if horizon is None else int(horizon),
    )


def build_summary(
    *,
    sim: str,
    profile: str,
    planner: Any,
    seed: int,
    records: Sequence[StepRecord],
    steps_total: int,
    failure: dict[str, Any] | None,
    solve_ms: Sequence[float],
    solver_failures: int,
    sim_s: float,
    wall_s: float,
    violations: int | None = None,
    model: dict[str, Any] | None = None,
    exit_info: dict[str, Any] | None = None,
    trial: int = 0,
) -> dict[str, Any]:
    """Assemble the ``summary.json`` dict (field order of :data:`SUMMARY_FIELDS`).

    Parameters
    ----------
    sim : str
        ``"rom"`` or ``"mujoco"``.
    profile : str
        Course name.
    planner : object
        The planner; identity via :func:`planner_identity`.
    seed : int
        Episode seed.
    records : sequence of StepRecord
        All touchdowns of the episode (approach included; only stones count).
    steps_total : int
        Number of stones of the course.
    failure : dict or None
        ``{"step": stone number or 0, "reason": str}``.
    solve_ms : sequence of float
        Wall time of every planner call, ms.
    solver_failures : int
        Planner calls that returned no solution.
    sim_s, wall_s : float
        Simulated and wall time of the episode, s.
    violations : int, optional
        Stone touchdowns outside their box; default: the failed stone records.
    model : dict, optional
        The planner's model (:func:`planner_model`; default: from ``planner``). Its
        ``lambda`` gives the model residuals (:func:`model_residuals`, written into
        ``records``).
    exit_info : dict, optional
        The exit after the last stone: ``steps`` (exit steps of the course), ``reached``
        (exit touchdowns), ``ok`` (exit walked and stood), MuJoCo also
        ``stand_s`` (time stood in double support after it, s). A failed exit is a
        ``failure`` (step ``n_stones + j``), so ``completed`` needs it.
    trial : int
        The episode's trial (0: unperturbed; :class:`footstep_opt.closed_loop.Perturbation`).
    """
    if model is None:
        model = planner_model(planner)
    if model.get("lambda") is not None:
        model_residuals(records, model["lambda"])
    stones = [r for r in records if r.is_stone]
    reached = [r for r in stones if not r.failed]
    errs = np.array([r.err_m for r in reached], dtype=float)
    track = np.array(
        [math.hypot(r.touchdown_x - r.planned_x, r.touchdown_y - r.planned_y) for r in stones],
        dtype=float,
    )
    dT = np.array([abs(r.actual_T - r.planned_T) for r in stones], dtype=float)
    sm = np.asarray(solve_ms, dtype=float)
    name, backend, horizon = planner_identity(planner)
    completed = failure is None and len(reached) == steps_total
    if violations is None:
        violations = sum(1 for r in stones if r.failed)
    return {
        "sim": sim,
        "profile": profile,
        "planner": name,
        "backend": backend,
        "horizon": horizon,
        "seed": int(seed),
        "trial": int(trial),
        "completed": bool(completed),
        "steps_total": int(steps_total),
        "steps_completed": len(reached),
        "failure": failure,
        "rmse_m": _f(np.sqrt(np.mean(errs**2))) if errs.size else None,
        "max_err_m": _f(errs.max()) if errs.size else None,
        "violations": int(violations),
        "tracking_rmse_m": _f(np.sqrt(np.mean(track**2))) if track.size else None,
        "duration_err_max_s": _f(dT.max()) if dT.size else None,
        "solve_ms": {
            "median": _f(np.median(sm)) if sm.size else None,
            "p99": _f(np.percentile(sm, 99)) if sm.size else None,
            "max": _f(sm.max()) if sm.size else None,
        },
        "solver_failures": int(solver_failures),
        "sim_s": _f(sim_s),
        "wall_s": _f(wall_s),
        "realtime_factor": _f(sim_s / wall_s) if wall_s > 0 else None,
        "model_residual_rms_m": residual_rms(records),
        "planner_model": model,
        "exit": exit_info,
    }


MODEL_MAP = "z0[k] = exp(lambda * actual_T[k-1]) * z0[k-1] - (touchdown[k-1] - stance[k-1])"
"""The step-to-step map (10) the residual tests, per axis (``stance[k-1]`` is the touchdown
of step k-2: the stance foot of step k-1)."""


def planner_model(planner: Any, default: Any = None) -> dict[str, Any]:
    """``summary.json`` ``planner_model``: the ALIP the planner plans with.

    The parameters come from ``planner.params`` (or ``planner.planner.params`` for a
    wrapper such as :class:`~footstep_opt.planner.ReferenceApproach`), else ``default``
    (an :class:`~footstep_opt.alip.ALIPParams`, the loop's). Fields: ``map`` (the map the
    model residual tests), ``lambda`` ``[lx, ly]`` (1/s), ``height_m`` ``[Hx, Hy]`` (the
    ALIP heights ``g / lambda^2``), ``mass_kg``, ``g``; with an identified step model
    (``planner.step_model``) also its ``describe()`` fields (the estimator's DCM heights and
    the in-step offset profile of the first step's map, which is 0 at ``t = 0``).
    """
    inner = planner if hasattr(planner, "params") else getattr(planner, "planner", None)
    p = getattr(inner, "params", None)
    if p is None:
        p = default
    if p is None:
        return {"map": MODEL_MAP, "lambda": None}
    lam = model_lambda(p)
    out = {
        "map": MODEL_MAP,
        "lambda": [float(lam[0]), float(lam[1])],
        "height_m": [float(p.g / lam[0] ** 2), float(p.g / lam[1] ** 2)],
        "mass_kg": float(p.mass),
        "g": float(p.g),
    }
    sm = getattr(inner, "step_model", None)
    if sm is not None and hasattr(sm, "describe"):
        out.update(sm.describe())
    return out


def model_lambda(params: Any) -> np.ndarray:
    """Per-axis lambda (x, y) of an :class:`~footstep_opt.alip.ALIPParams`, 1/s."""
    lam = getattr(params, "lam_xy", None)
    if lam is None:
        lam = (params.lam, params.lam)
    return np.asarray(lam, dtype=float)


def model_residuals(records: Sequence[StepRecord], lam: Sequence[float]) -> np.ndarray:
    """Model residual of every step (docs/outputs.md), stance frame, m; fills the records.

    For record k (consecutive course steps of one episode) the prediction of its initial
    DCM from step k-1 is ``exp(lambda_a actual_T[k-1]) z0[k-1] - u[k-1]`` per axis ``a``
    with ``u[k-1] = touchdown[k-1] - stance[k-1]`` (the actual step). The residual is
    ``z0[k]`` minus that prediction; NaN for the first record (and after a gap).

    Returns
    -------
    (n, 2) array
        The residuals (also written to ``model_res_x`` / ``model_res_y``).
    """
    lam_a = np.asarray(lam, dtype=float)
    out = np.full((len(records), 2), np.nan)
    for i in range(1, len(records)):
        a, b = records[i - 1], records[i]
        if b.course_step != a.course_step + 1:
            continue
        u = np.array([a.touchdown_x - a.stance_x, a.touchdown_y - a.stance_y])
        pred = np.exp(lam_a * a.actual_T) * np.array([a.z0_x, a.z0_y]) - u
        out[i] = np.array([b.z0_x, b.z0_y]) - pred
    for r, v in zip(records, out, strict=True):
        r.model_res_x, r.model_res_y = float(v[0]), float(v[1])
    return out


def residual_rms(records: Sequence[StepRecord]) -> list[float | None]:
    """Per-axis RMS of the stone steps' model residuals (``steps.csv`` rows), m."""
    res = np.array(
        [[r.model_res_x, r.model_res_y] for r in records if r.is_stone], dtype=float
    ).reshape(-1, 2)
    out: list[float | None] = []
    for a in range(2):
        v = res[:, a][np.isfinite(res[:, a])]
        out.append(_f(np.sqrt(np.mean(v**2))) if v.size else None)
    return out


def json_safe(obj: Any) -> Any:
    """Replace non-finite floats by None and numpy scalars/arrays by Python objects."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def _f(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return v


def csv_bool(v: Any) -> int:
    """A boolean as every CSV file of the project writes it: ``1`` or ``0``."""
    return int(bool(v))


def csv_cells(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` with its booleans (Python or numpy) as ``1``/``0`` (:func:`csv_bool`)."""
    return {k: csv_bool(v) if isinstance(v, bool | np.bool_) else v for k, v in row.items()}


def read_bool(text: Any) -> bool | None:
    """A boolean CSV cell read back: ``1``/``0`` (the project's files) or ``True``/``False``
    (any case; files written before the booleans were 0/1); None for an empty cell.

    Raises
    ------
    ValueError
        For any other text.
    """
    if isinstance(text, bool):
        return text
    t = "" if text is None else str(text).strip().lower()
    if t in ("", "none", "nan"):
        return None
    if t in ("1", "true", "1.0"):
        return True
    if t in ("0", "false", "0.0"):
        return False
    raise ValueError(f"not a boolean: {text!r}")


def fmt_optional(v: float | None, spec: str = "{:.4f}") -> str:
    """``spec.format(v)``, or ``-`` for a missing value (tables of results)."""
    return spec.format(v) if v is not None else "-"
