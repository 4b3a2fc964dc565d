"""Monte Carlo sweeps: the product of planners, backends, horizons, options and seeds.

Each finished episode is appended to ``DIR/episodes.csv`` at once (one row, the summary
fields plus the spec), so an interrupted sweep resumes where it stopped: rows already in
the file are not run again. ``DIR/aggregate.json`` is rewritten at the end (and can be
rebuilt from the CSV with :func:`aggregate`).

Engines: ``local`` (a process pool on this machine, the default) or ``dask`` (an existing
Dask distributed cluster given by its scheduler address, or ``local-cluster`` to start a
local one), for sweeps that outgrow one machine.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import sys
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.analysis.figures import wilson_interval
from footstep_opt.episode import SUMMARY_FIELDS
from footstep_opt.episode import fmt_optional as fo
from footstep_opt.experiments.spec import EpisodeSpec, run_spec, spec_key
from footstep_opt.terrain import profile_I_cases

SPEC_FIELDS = [f.name for f in fields(EpisodeSpec) if f.name != "extra"]
ROW_FIELDS = [*SUMMARY_FIELDS, *(f"spec_{n}" for n in SPEC_FIELDS), "options", "error"]
GROUP_KEYS = ("planner", "backend", "profile", "horizon", "options")


def parse_seeds(text: str) -> list[int]:
    """``"A:B"`` (B exclusive), ``"A"`` or ``"A,B,C"``."""
    try:
        if ":" in text:
            a, b = text.split(":")
            seeds = list(range(int(a), int(b)))
        else:
            seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise ValueError(
            f"--seeds: expected A:B or a comma list of integers, got {text!r}"
        ) from None
    if not seeds:
        raise ValueError(f"--seeds {text!r} selects no seed")
    return seeds


def expand(base: EpisodeSpec, seeds: Iterable[int], **lists: list[Any]) -> list[EpisodeSpec]:
    """All specs of the product of ``lists`` (field -> values) and ``seeds``.

    Profile I without ``L``/``W`` expands into its six constant cases (one episode each,
    seed 0: the profile is deterministic). The QP planner is run once per (profile, seed,
    options), whatever the backend and horizon lists.
    """
    names = list(lists)
    out: list[EpisodeSpec] = []
    seen: set[tuple] = set()
    for values in itertools.product(*(lists[n] for n in names)):
        spec = replace(base, **dict(zip(names, values, strict=True)))
        cases: list[EpisodeSpec]
        if spec.profile.upper() == "I" and spec.L is None and spec.W is None:
            cases = [replace(spec, L=L, W=W, seed=0) for L, W in profile_I_cases()]
            seed_list: Iterable[int] = [0]
        else:
            cases, seed_list = [spec], seeds
        for case in cases:
            for seed in seed_list:
                s = replace(case, seed=seed).normalized()
                if s.key() not in seen:
                    seen.add(s.key())
                    out.append(s)
    return out


def _run_row(spec: EpisodeSpec) -> dict[str, Any]:
    """Run one episode and flatten it into a CSV row (never raises)."""
    row: dict[str, Any] = {f"spec_{k}": v for k, v in asdict(spec).items() if k != "extra"}
    row["options"] = spec.options_label()
    try:
        res = run_spec(spec)
        for k in SUMMARY_FIELDS:
            v = res.summary.get(k)
            row[k] = json.dumps(v) if isinstance(v, dict | list) else v
        row["error"] = ""
    except Exception as exc:  # noqa: BLE001 - one bad episode must not stop a sweep
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["completed"] = False
    return row


def read_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _row_key(row: dict[str, Any]) -> tuple:
    """The :meth:`EpisodeSpec.key` of a CSV row."""
    return spec_key({n: row.get(f"spec_{n}") for n in SPEC_FIELDS})


def _upgrade_header(csv_path: Path) -> None:
    """Rewrite an ``episodes.csv`` whose header lacks columns of :data:`ROW_FIELDS`."""
    if not csv_path.exists() or csv_path.stat().st_size == 0:
        return
    with csv_path.open(newline="") as fh:
        header = next(csv.reader(fh), [])
    if set(ROW_FIELDS) <= set(header):
        return
    rows = read_rows(csv_path)
    tmp = csv_path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=ROW_FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(csv_path)


def _iter_local(specs: list[EpisodeSpec], workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        for s in specs:
            yield _run_row(s)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = [pool.submit(_run_row, s) for s in specs]
        for f in as_completed(futs):
            yield f.result()


def _iter_dask(specs: list[EpisodeSpec], workers: int, address: str) -> Iterator[dict[str, Any]]:
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise RuntimeError(
            "the dask engine needs the 'distributed' extra: pip install 'footstep_opt[distributed]'"
        ) from None
    cluster = None
    if address == "local-cluster":
        cluster = LocalCluster(
            n_workers=max(workers, 1), threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        futs = client.map(_run_row, specs, pure=False)
        for f in dask_completed(futs):
            yield f.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(
    specs: list[EpisodeSpec],
    out_dir: str | Path,
    workers: int = 1,
    engine: str = "local",
    address: str = "local-cluster",
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) a sweep; returns the aggregate document."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "episodes.csv"
    _upgrade_header(csv_path)
    done = {_row_key(r) for r in read_rows(csv_path) if not r.get("error")}
    todo = [s for s in specs if s.key() not in done]
    if done and progress:
        print(
            f"resuming: {len(specs) - len(todo)} of {len(specs)} episodes already done",
            file=sys.stderr,
        )
    new_file = not csv_path.exists() or csv_path.stat().st_size == 0
    with csv_path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=ROW_FIELDS, extrasaction="ignore")
        if new_file:
            writer.writeheader()
        it = _iter_local(todo, workers) if engine == "local" else _iter_dask(todo, workers, address)
        bar = None
        if progress and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc="episodes", file=sys.stderr)
        for row in it:
            writer.writerow(row)
            fh.flush()
            os.fsync(fh.fileno())
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    keys = {s.key() for s in specs}
    rows = [r for r in read_rows(csv_path) if _row_key(r) in keys]
    doc = aggregate(rows)
    (out / "aggregate.json").write_text(json.dumps(doc, indent=2))
    return doc


def _f(v: Any) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Group rows by (planner, backend, profile, horizon, options): DESIGN.md fields.

    ``profile`` is the base profile name (all seeds of Profile II together; the six
    Profile I cases separately). ``rmse_median_m`` is over completed episodes;
    ``solve_ms_median`` / ``solve_ms_p99`` are the median of the episodes' medians and the
    99th percentile of their p99s.
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        prof = r.get("spec_profile", r.get("profile"))
        L, W = r.get("spec_L"), r.get("spec_W")
        if str(prof).upper() == "I" and L not in (None, "", "None"):
            prof = f"I_L{float(L):.2f}_W{float(W):+.2f}"
        key = (
            r.get("planner") or r.get("spec_planner"),
            r.get("backend") or r.get("spec_backend"),
            prof,
            int(float(r.get("horizon") or r.get("spec_horizon"))),
            r.get("options"),
        )
        groups.setdefault(key, []).append(r)
    out = []
    for key, rs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        n = len(rs)
        ok = [r for r in rs if str(r.get("completed")) == "True"]
        rmse = [v for v in (_f(r.get("rmse_m")) for r in ok) if v is not None]
        meds, p99s = [], []
        for r in rs:
            try:
                sm = json.loads(r.get("solve_ms") or "{}")
            except (TypeError, json.JSONDecodeError):
                sm = {}
            if sm.get("median") is not None:
                meds.append(sm["median"])
                p99s.append(sm["p99"])
        fails = [json.loads(r["failure"]) for r in rs if r.get("failure") not in (None, "", "null")]
        lo, hi = wilson_interval(len(ok), n)
        out.append(
            {
                **dict(zip(GROUP_KEYS, key, strict=True)),
                "episodes": n,
                "success_rate": len(ok) / n if n else None,
                "success_ci95": [lo, hi],
                "rmse_median_m": float(np.median(rmse)) if rmse else None,
                "solve_ms_median": float(np.median(meds)) if meds else None,
                "solve_ms_p99": float(np.percentile(p99s, 99)) if p99s else None,
                "solver_failures": int(sum(int(float(r.get("solver_failures") or 0)) for r in rs)),
                "failure_steps": sorted(int(f["step"]) for f in fails if f and "step" in f),
                "errors": sum(1 for r in rs if r.get("error")),
            }
        )
    return {"groups": out}


def format_aggregate(doc: dict[str, Any]) -> str:
    """The aggregate as a Markdown table."""
    lines = [
        "| planner | backend | profile | N | options | episodes | success | 95% CI | "
        "RMSE median (m) | solve median (ms) | solve p99 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in doc["groups"]:
        lines.append(
            f"| {g['planner']} | {g['backend']} | {g['profile']} | {g['horizon']} | "
            f"{g['options']} | {g['episodes']} | {fo(g['success_rate'], '{:.2f}')} | "
            f"[{g['success_ci95'][0]:.2f}, {g['success_ci95'][1]:.2f}] | "
            f"{fo(g['rmse_median_m'], '{:.4f}')} | {fo(g['solve_ms_median'])} | "
            f"{fo(g['solve_ms_p99'])} |"
        )
    return "\n".join(lines)
