"""The columns of a sweep's ``episodes.csv``: one row per episode, one value per cell.

A row holds the episode's identity (its :class:`~footstep_opt.experiments.spec.EpisodeSpec`,
on every row, errored episodes too), its outcome (the ``summary.json`` fields, nested ones
flattened into named columns with their units) and the provenance of the process that ran
it, flattened the same way. :data:`ROW_FIELDS` is the header; docs/outputs.md documents
every column.

Booleans are written ``1``/``0`` (as in ``steps.csv`` and ``viability.csv``) and read back
from ``1``/``0`` or ``True``/``False`` (:func:`footstep_opt.episode.read_bool`). An empty
cell is a missing value: no value (``None``) in the summary, a spec option left at its
default, or an outcome field of an errored episode.

Files written before this layout (``spec_*`` columns, JSON text in the ``failure``,
``solve_ms``, ``exit``, ``model_residual_rms_m``, ``planner_model`` and ``provenance``
cells, ``True``/``False``) are converted on read (:func:`tidy`), with the same values;
only ``planner_model``'s ``map`` (the text of the model's step-to-step map, the same in
every row) and ``in_step_offset`` (the calibrated model file's offset profile over the
step phase, a table of its own) have no column, and a resumed sweep keeps the original
file as ``episodes_v1.csv`` before rewriting ``episodes.csv`` in this layout
(:func:`footstep_opt.experiments.sweep.run_sweep`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import fields
from pathlib import Path
from typing import Any

from footstep_opt.episode import csv_bool, read_bool
from footstep_opt.experiments.spec import EpisodeSpec
from footstep_opt.provenance import PACKAGES

SPEC_COLUMNS: dict[str, str] = {
    "sim": "sim",
    "profile": "profile",
    "planner": "planner",
    "backend": "backend",
    "horizon": "horizon",
    "seed": "seed",
    "trial": "trial",
    "L": "L_m",
    "W": "W_m",
    "z_target": "z_target",
    "z_bounds": "z_bounds",
    "stones": "stones",
    "preset": "preset",
    "steps": "steps_limit",
    "approach": "approach",
    "beta_base": "beta_base",
    "ankle": "ankle",
    "model": "model",
    "pushes": "pushes",
    "qp_weights": "qp_weights",
    "qp_target": "qp_target",
}
"""The identity columns: :class:`EpisodeSpec` field -> column (its normalized value; the
group columns ``sim``, ``profile``, ``planner``, ``backend``, ``horizon`` are among them)."""

SPEC_FIELDS = [f.name for f in fields(EpisodeSpec) if f.name not in ("extra", "trial")]
"""The spec fields of an episode's resume key, ``trial`` apart (it goes last)."""

OUTCOME_COLUMNS: tuple[str, ...] = (
    "course",
    "completed",
    "steps_total",
    "steps_completed",
    "failure_step",
    "failure_reason",
    "rmse_m",
    "max_err_m",
    "violations",
    "tracking_rmse_m",
    "duration_err_max_s",
    "solve_ms_median",
    "solve_ms_p99",
    "solve_ms_max",
    "solver_failures",
    "sim_s",
    "wall_s",
    "realtime_factor",
    "model_residual_rms_x_m",
    "model_residual_rms_y_m",
    "planner_lambda_x_per_s",
    "planner_lambda_y_per_s",
    "planner_height_x_m",
    "planner_height_y_m",
    "planner_mass_kg",
    "planner_g_m_per_s2",
    "planner_dcm_height_x_m",
    "planner_dcm_height_y_m",
    "planner_placement_margin_x_m",
    "planner_placement_margin_y_m",
    "planner_model_file",
    "exit_steps",
    "exit_reached",
    "exit_ok",
    "exit_stand_s",
)
"""The outcome columns (the ``summary.json`` fields, flattened)."""

_SCALARS = (
    "completed",
    "steps_total",
    "steps_completed",
    "rmse_m",
    "max_err_m",
    "violations",
    "tracking_rmse_m",
    "duration_err_max_s",
    "solver_failures",
    "sim_s",
    "wall_s",
    "realtime_factor",
)
"""Summary fields that are one value already (same name in the row)."""

_NESTED: dict[str, list[tuple[str, tuple[Any, ...]]]] = {
    "failure": [("failure_step", ("step",)), ("failure_reason", ("reason",))],
    "solve_ms": [
        ("solve_ms_median", ("median",)),
        ("solve_ms_p99", ("p99",)),
        ("solve_ms_max", ("max",)),
    ],
    "model_residual_rms_m": [
        ("model_residual_rms_x_m", (0,)),
        ("model_residual_rms_y_m", (1,)),
    ],
    "planner_model": [
        ("planner_lambda_x_per_s", ("lambda", 0)),
        ("planner_lambda_y_per_s", ("lambda", 1)),
        ("planner_height_x_m", ("height_m", 0)),
        ("planner_height_y_m", ("height_m", 1)),
        ("planner_mass_kg", ("mass_kg",)),
        ("planner_g_m_per_s2", ("g",)),
        ("planner_dcm_height_x_m", ("dcm_height_m", 0)),
        ("planner_dcm_height_y_m", ("dcm_height_m", 1)),
        ("planner_placement_margin_x_m", ("placement_margin_m", 0)),
        ("planner_placement_margin_y_m", ("placement_margin_m", 1)),
        ("planner_model_file", ("model_file",)),
    ],
    "exit": [
        ("exit_steps", ("steps",)),
        ("exit_reached", ("reached",)),
        ("exit_ok", ("ok",)),
        ("exit_stand_s", ("stand_s",)),
    ],
}
"""Nested summary fields -> their columns and the path of each inside the field."""

PROVENANCE_PATHS: dict[str, tuple[str, ...]] = {
    "prov_footstep_opt": ("footstep_opt",),
    "prov_git_commit": ("git_commit",),
    "prov_git_dirty": ("git_dirty",),
    "prov_python": ("python",),
    "prov_platform": ("platform",),
    "prov_cpu_model": ("cpu_model",),
    "prov_blas_library": ("blas", "library"),
    "prov_blas_version": ("blas", "version"),
    "prov_blas_architecture": ("blas", "architecture"),
    "prov_blas_threads": ("blas", "threads"),
    "prov_blas_openblas_coretype": ("blas", "openblas_coretype"),
    **{f"prov_{name}": ("packages", name) for name in PACKAGES},
}
"""The provenance columns (:func:`footstep_opt.provenance.provenance`, flattened)."""

ROW_FIELDS: list[str] = [
    *SPEC_COLUMNS.values(),
    "options",
    *OUTCOME_COLUMNS,
    "error",
    *PROVENANCE_PATHS,
]
"""The ``episodes.csv`` header."""

BOOL_COLUMNS = frozenset({"ankle", "completed", "exit_ok", "prov_git_dirty"})
INT_COLUMNS = frozenset(
    {
        "horizon",
        "seed",
        "trial",
        "steps_limit",
        "steps_total",
        "steps_completed",
        "failure_step",
        "violations",
        "solver_failures",
        "exit_steps",
        "exit_reached",
        "prov_blas_threads",
    }
)
FLOAT_COLUMNS = (
    frozenset(
        {"L_m", "W_m", "beta_base"}
        | {c for c in OUTCOME_COLUMNS if c.endswith(("_m", "_s", "_ms", "_kg", "_per_s", "_s2"))}
        | {"solve_ms_median", "solve_ms_p99", "solve_ms_max", "realtime_factor"}
    )
    - INT_COLUMNS
)
"""Column types (the rest are text), for typed readers (Parquet)."""


def _get(value: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        if isinstance(p, int):
            if not isinstance(value, list | tuple) or len(value) <= p:
                return None
            value = value[p]
        else:
            if not isinstance(value, dict):
                return None
            value = value.get(p)
    return value


def _cell(value: Any) -> Any:
    """A CSV cell: booleans as 0/1, None and non-finite floats as empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return csv_bool(value)
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    return value


def spec_cells(spec: EpisodeSpec) -> dict[str, Any]:
    """The identity columns of a (normalized) spec, and its ``options`` label."""
    row = {col: _cell(getattr(spec, name)) for name, col in SPEC_COLUMNS.items()}
    row["options"] = spec.options_label()
    return row


def summary_cells(summary: dict[str, Any]) -> dict[str, Any]:
    """The outcome columns of a ``summary.json`` dict."""
    row: dict[str, Any] = {"course": _cell(summary.get("profile"))}
    for k in _SCALARS:
        row[k] = _cell(summary.get(k))
    for field, cols in _NESTED.items():
        for col, path in cols:
            row[col] = _cell(_get(summary.get(field), path))
    return row


def provenance_cells(prov: dict[str, Any] | None) -> dict[str, Any]:
    """The ``prov_*`` columns of a provenance record (all empty for None)."""
    return {col: _cell(_get(prov, path)) for col, path in PROVENANCE_PATHS.items()}


def episode_row(
    spec: EpisodeSpec,
    summary: dict[str, Any] | None,
    error: str = "",
    prov: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One ``episodes.csv`` row (:data:`ROW_FIELDS`): the spec, the summary (None for an
    errored episode: its outcome columns empty but ``completed = 0``), the error text and
    the provenance of the process that ran it."""
    row: dict[str, Any] = dict.fromkeys(ROW_FIELDS, "")
    row.update(spec_cells(spec))
    if summary is not None:
        row.update(summary_cells(summary))
    else:
        row["completed"] = 0
    row["error"] = error
    row.update(provenance_cells(prov))
    return row


# ---------------------------------------------------------------------------------------
# Reading: rows of either layout
# ---------------------------------------------------------------------------------------


def is_old_layout(row: dict[str, Any]) -> bool:
    """Is this a row of the layout before this one (``spec_*`` columns, JSON cells)?"""
    return "spec_sim" in row or "spec_profile" in row


def _json(text: Any) -> Any:
    if not isinstance(text, str) or text in ("", "null", "None"):
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return None


def _text(value: Any) -> str:
    """A parsed JSON value as the CSV text the writer gives it (floats by ``repr``, as JSON
    wrote them, so the text of every number is unchanged)."""
    v = _cell(value)
    return v if isinstance(v, str) else str(v)


def _old_bool(text: Any) -> str:
    b = read_bool(text)
    return "" if b is None else str(csv_bool(b))


def convert_row(old: dict[str, Any]) -> dict[str, str]:
    """A row of the old layout in this one (the same values; module docstring)."""
    row = dict.fromkeys(ROW_FIELDS, "")
    for name, col in SPEC_COLUMNS.items():
        v = old.get(f"spec_{name}")
        if v is None and name in ("sim", "profile", "planner", "backend", "horizon", "seed"):
            v = old.get(name)  # a file before the spec columns: the summary's
        if name == "trial":
            v = old.get("trial")
        v = "" if v in (None, "None") else str(v)
        row[col] = _old_bool(v) if col in BOOL_COLUMNS and v else v
    row["ankle"] = row["ankle"] or "0"  # a file before the option: the ankle strategy off
    row["options"] = old.get("options") or ""
    row["course"] = old.get("profile") or ""
    for k in _SCALARS:
        v = old.get(k)
        v = "" if v in (None, "None") else str(v)
        row[k] = _old_bool(v) if k in BOOL_COLUMNS and v else v
    for field, cols in _NESTED.items():
        parsed = _json(old.get(field))
        for col, path in cols:
            row[col] = _text(_get(parsed, path))
    row["error"] = old.get("error") or ""
    prov = _json(old.get("provenance"))
    row.update({k: _text(v) for k, v in provenance_cells(prov).items()})
    return row


def tidy(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` in this layout: converted when it is of the old one, else as it is."""
    return convert_row(row) if is_old_layout(row) else row


def spec_values(row: dict[str, Any]) -> dict[str, Any]:
    """The spec field values of a row (either layout; ``ankle`` as a bool), for
    :func:`footstep_opt.experiments.spec.spec_key`."""
    r = tidy(row)
    out: dict[str, Any] = {}
    for name in [*SPEC_FIELDS, "trial"]:
        v = r.get(SPEC_COLUMNS[name])
        if name == "ankle":
            v = bool(read_bool(v))
        out[name] = v
    return out


def row_provenance(row: dict[str, Any]) -> dict[str, Any] | None:
    """The provenance record of a row (either layout; None when it has none), with the
    types :func:`footstep_opt.provenance.provenance` gives."""
    if is_old_layout(row) or "provenance" in row:
        text = row.get("provenance") or ""
        try:
            return json.loads(text) if text else None
        except json.JSONDecodeError:
            return None
    cells = {col: row.get(col) or "" for col in PROVENANCE_PATHS}
    if not any(cells.values()):
        return None
    out: dict[str, Any] = {"blas": {}, "packages": {}}
    for col, path in PROVENANCE_PATHS.items():
        text = cells[col]
        value: Any = text if text else None
        if value is not None and col in BOOL_COLUMNS:
            value = read_bool(text)
        elif value is not None and col in INT_COLUMNS:
            value = int(float(text))
        if len(path) == 1:
            out[path[0]] = value
        else:
            out[path[0]][path[1]] = value
    order = ["footstep_opt", "git_commit", "git_dirty", "python", "platform", "cpu_model"]
    return {**{k: out[k] for k in order}, "blas": out["blas"], "packages": out["packages"]}


# ---------------------------------------------------------------------------------------
# Parquet
# ---------------------------------------------------------------------------------------


def parquet_available() -> bool:
    """Is pyarrow importable (the ``data`` extra)?"""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def _typed(col: str, text: Any) -> Any:
    if text in (None, ""):
        return None
    if col in BOOL_COLUMNS:
        return read_bool(text)
    if col in INT_COLUMNS:
        return int(float(text))
    if col in FLOAT_COLUMNS:
        return float(text)
    return str(text)


def write_parquet(rows: Iterable[dict[str, Any]], path: str | Path) -> Path:
    """Write ``rows`` (either layout) as a Parquet file with the columns of
    :data:`ROW_FIELDS`, typed (booleans, 64-bit integers and floats, text; empty cells are
    nulls); atomically (a temporary file and a rename). Needs pyarrow
    (``pip install 'footstep_opt[data]'``)."""
    import os

    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [tidy(r) for r in rows]
    types = {
        **dict.fromkeys(BOOL_COLUMNS, pa.bool_()),
        **dict.fromkeys(INT_COLUMNS, pa.int64()),
        **dict.fromkeys(FLOAT_COLUMNS, pa.float64()),
    }
    arrays = {
        c: pa.array([_typed(c, r.get(c)) for r in rows], type=types.get(c, pa.string()))
        for c in ROW_FIELDS
    }
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(pa.table(arrays), tmp)
    os.replace(tmp, path)
    return path
