"""Monte Carlo sweeps: the product of planners, backends, horizons, options and seeds.

Each finished episode is appended to ``DIR/episodes.csv`` at once (one row, the summary
fields plus the spec), so an interrupted sweep resumes where it stopped: rows already in
the file are not run again. ``DIR/aggregate.json`` is rewritten at the end (and can be
rebuilt from the CSV with :func:`aggregate`).

Crash safety: every row is one physical line (newlines in values are escaped), written
with one ``write`` call, flushed and fsynced; before appending, a torn last row (a kill or
a full disk during a write: no final newline, or the wrong number of fields) is dropped
with a message, so it is run again instead of swallowing the next row. ``aggregate.json``
is written atomically (temporary file and rename). ``DIR/.sweep.lock`` holds the process
id of the sweep working in the directory: a second sweep on it is refused
(:class:`SweepLocked`) while that process lives; a stale lock is taken over with a message.

Engines: ``local`` (a process pool on this machine, the default) or ``dask`` (an existing
Dask distributed cluster given by its scheduler address, or ``local-cluster`` to start a
local one), for sweeps that outgrow one machine.
"""

from __future__ import annotations

import csv
import io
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
from footstep_opt.closed_loop import MAX_TRIALS
from footstep_opt.episode import SUMMARY_FIELDS, write_atomic, write_calls_csv
from footstep_opt.episode import fmt_optional as fo
from footstep_opt.experiments.spec import Episode, EpisodeSpec, run_episode, spec_key
from footstep_opt.provenance import provenance
from footstep_opt.terrain import profile_I_cases

SPEC_FIELDS = [f.name for f in fields(EpisodeSpec) if f.name not in ("extra", "trial")]
"""The ``spec_*`` columns (the trial is the summary's ``trial`` column, not repeated)."""
ROW_FIELDS = [
    *SUMMARY_FIELDS,
    *(f"spec_{n}" for n in SPEC_FIELDS),
    "options",
    "error",
    "provenance",
]
"""The ``episodes.csv`` columns; ``provenance`` is the JSON of the
:func:`~footstep_opt.provenance.provenance` of the process that ran the episode (empty in
rows written before the column existed)."""
GROUP_KEYS = ("planner", "backend", "profile", "horizon", "options")
LOCK_NAME = ".sweep.lock"
CALLS_DIR = "calls"
"""Sub-folder of a sweep with the planner calls of each pushed episode
(``calls/<key>.csv``, :func:`calls_path`), read by ``footstep-opt recover``."""
CALLS_KEY = "_calls"


def calls_path(out: str | Path, key: tuple) -> Path:
    """``out/calls/<name>.csv`` of the episode with spec key ``key``
    (:meth:`EpisodeSpec.key`); the name is the first 16 hex digits of the SHA-256 of the
    key's text."""
    import hashlib

    name = hashlib.sha256(repr(tuple(key)).encode()).hexdigest()[:16]
    return Path(out) / CALLS_DIR / f"{name}.csv"


class SweepLocked(RuntimeError):
    """Another live sweep holds the output directory."""


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


def acquire_lock(out: Path, log=None) -> Path:
    """Take ``out/.sweep.lock`` for this process (see the module docstring).

    Raises
    ------
    SweepLocked
        When the lock names another process that is alive.
    """
    path = out / LOCK_NAME
    me = os.getpid()
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                text = path.read_text().strip()
                pid = int(text.split()[0]) if text else -1
            except (OSError, ValueError):
                pid = -1
            if pid == me:
                return path
            if _pid_alive(pid):
                raise SweepLocked(
                    f"{out}: another sweep (pid {pid}) is running in this directory "
                    f"(lock {path}); wait for it or use another --out"
                ) from None
            print(
                f"taking over the stale lock {path} (pid {pid if pid > 0 else '?'} is gone)",
                file=log or sys.stderr,
            )
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{me}\n")
            fh.flush()
            os.fsync(fh.fileno())
        return path
    raise SweepLocked(f"{out}: could not take the lock {path}")


def release_lock(path: Path) -> None:
    """Remove the lock if this process holds it."""
    try:
        if int(path.read_text().split()[0]) == os.getpid():
            path.unlink()
    except (OSError, ValueError, IndexError):
        pass


def repair_csv_tail(csv_path: Path, log=None) -> int:
    """Drop a torn last row of ``csv_path`` (no final newline, or a row whose field count
    differs from the header's); returns the number of bytes removed."""
    if not csv_path.exists():
        return 0
    data = csv_path.read_bytes()
    if not data:
        return 0
    keep = len(data)
    if not data.endswith(b"\n"):
        keep = data.rfind(b"\n") + 1  # 0 if even the header is torn
    lines = data[:keep].splitlines(keepends=True)
    if len(lines) >= 2:
        header = next(csv.reader([lines[0].decode("utf-8", "replace")]), [])
        try:
            last = next(csv.reader([lines[-1].decode("utf-8")]), [])
        except (csv.Error, UnicodeDecodeError):
            last = []
        if len(last) != len(header):
            keep -= len(lines[-1])
    removed = len(data) - keep
    if removed:
        with csv_path.open("r+b") as fh:
            fh.truncate(keep)
            fh.flush()
            os.fsync(fh.fileno())
        print(
            f"{csv_path}: dropped a torn last row ({removed} bytes, from an interrupted "
            "write); that episode runs again",
            file=log or sys.stderr,
        )
    return removed


def _one_line(v: Any) -> Any:
    """A CSV value on one physical line (a torn row is then exactly an unfinished line)."""
    if isinstance(v, str) and ("\n" in v or "\r" in v):
        return v.replace("\r", "\\r").replace("\n", "\\n")
    return v


def format_row(row: dict[str, Any]) -> str:
    """One ``episodes.csv`` record (columns :data:`ROW_FIELDS`), newline-terminated."""
    buf = io.StringIO()
    csv.DictWriter(buf, fieldnames=ROW_FIELDS, extrasaction="ignore", lineterminator="\n").writerow(
        {k: _one_line(v) for k, v in row.items()}
    )
    return buf.getvalue()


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
        raise ValueError(f"--seeds: {text!r} selects no seed")
    return seeds


def expand(
    base: EpisodeSpec, seeds: Iterable[int], trials: int = 1, **lists: list[Any]
) -> list[EpisodeSpec]:
    """All specs of the product of ``lists`` (field -> values), ``seeds`` and the trials
    ``0 .. trials - 1``.

    Profile I without ``L``/``W`` expands into its six constant cases (one episode each,
    seed 0: the profile is deterministic; with ``trials`` > 1, that many perturbed trials
    each). The QP planner is run once per (profile, seed, options), whatever the backend
    and horizon lists.
    """
    trials = check_trials(trials)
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
            for seed, trial in itertools.product(seed_list, range(trials)):
                s = replace(case, seed=seed, trial=trial).normalized()
                if s.key() not in seen:
                    seen.add(s.key())
                    out.append(s)
    return out


def check_trials(trials: Any) -> int:
    """A number of trials per episode: an integer in ``1 .. MAX_TRIALS`` (ValueError)."""
    if isinstance(trials, bool) or not isinstance(trials, int | np.integer):
        raise ValueError(f"trials must be an integer, got {trials!r}")
    if not 1 <= int(trials) <= MAX_TRIALS:
        raise ValueError(f"trials must be in 1..{MAX_TRIALS}, got {trials}")
    return int(trials)


def _run_row(episode: Episode) -> dict[str, Any]:
    """Run one episode and flatten it into a CSV row (never raises)."""
    spec = episode.spec
    row: dict[str, Any] = {f"spec_{k}": v for k, v in asdict(spec).items() if k != "extra"}
    row["trial"] = spec.trial  # also for an errored episode (part of its key)
    row["options"] = spec.options_label()
    row["provenance"] = json.dumps(provenance(), separators=(",", ":"))
    try:
        res = run_episode(episode)
        for k in SUMMARY_FIELDS:
            v = res.summary.get(k)
            row[k] = json.dumps(v) if isinstance(v, dict | list) else v
        row["error"] = ""
        if episode.course.pushes:
            row[CALLS_KEY] = res.calls  # written by the sweep's process (calls_path)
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
    """The :meth:`EpisodeSpec.key` of a CSV row (``trial``: its ``trial`` column; empty in
    rows written before trials existed, which are trial 0)."""
    return spec_key({**{n: row.get(f"spec_{n}") for n in SPEC_FIELDS}, "trial": row.get("trial")})


def _upgrade_header(csv_path: Path) -> None:
    """Rewrite an ``episodes.csv`` whose header lacks columns of :data:`ROW_FIELDS`."""
    if not csv_path.exists() or csv_path.stat().st_size == 0:
        return
    with csv_path.open(newline="") as fh:
        header = next(csv.reader(fh), [])
    if set(ROW_FIELDS) <= set(header):
        return
    rows = read_rows(csv_path)
    write_atomic(csv_path, ",".join(ROW_FIELDS) + "\n" + "".join(format_row(r) for r in rows))


def _iter_local(episodes: list[Episode], workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        for e in episodes:
            yield _run_row(e)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = [pool.submit(_run_row, e) for e in episodes]
        for f in as_completed(futs):
            yield f.result()


def _iter_dask(episodes: list[Episode], workers: int, address: str) -> Iterator[dict[str, Any]]:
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
        futs = client.map(_run_row, episodes, pure=False)
        for f in dask_completed(futs):
            yield f.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(
    episodes: list[Episode],
    out_dir: str | Path,
    workers: int = 1,
    engine: str = "local",
    address: str = "local-cluster",
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) a sweep of prepared episodes
    (:func:`~footstep_opt.experiments.spec.prepare_all`); returns the aggregate document."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = acquire_lock(out)
    try:
        return _run_locked(episodes, out, workers, engine, address, progress)
    finally:
        release_lock(lock)


def _run_locked(
    episodes: list[Episode],
    out: Path,
    workers: int,
    engine: str,
    address: str,
    progress: bool,
) -> dict[str, Any]:
    csv_path = out / "episodes.csv"
    repair_csv_tail(csv_path)
    _upgrade_header(csv_path)
    rows = read_rows(csv_path)
    done = {_row_key(r) for r in rows if not r.get("error")}
    # a row written after an error row of the same episode supersedes it: keep one each
    todo = [e for e in episodes if e.spec.key() not in done]
    if done and progress:
        print(
            f"resuming: {len(episodes) - len(todo)} of {len(episodes)} episodes already done",
            file=sys.stderr,
        )
    fd = os.open(csv_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        if os.fstat(fd).st_size == 0:
            _write_all(fd, ",".join(ROW_FIELDS) + "\n")
        it = _iter_local(todo, workers) if engine == "local" else _iter_dask(todo, workers, address)
        bar = None
        if progress and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc="episodes", file=sys.stderr)
        for row in it:
            calls = row.pop(CALLS_KEY, None)
            if calls:
                write_calls_csv(calls, calls_path(out, _row_key(row)))
            _write_all(fd, format_row(row))
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    finally:
        os.close(fd)
    keys = {e.spec.key() for e in episodes}
    rows = final_rows(read_rows(csv_path), keys)
    doc = aggregate(rows)
    # the stack of the process that aggregated the rows (each row has the one that ran it)
    doc["provenance"] = provenance()
    write_atomic(out / "aggregate.json", json.dumps(doc, indent=2))
    return doc


def _write_all(fd: int, text: str) -> None:
    """Append ``text`` with one ``write`` (looping only on a short write), then fsync."""
    data = text.encode("utf-8")
    while data:
        n = os.write(fd, data)
        data = data[n:]
    os.fsync(fd)


def final_rows(rows: list[dict[str, str]], keys: set[tuple]) -> list[dict[str, str]]:
    """One row per episode of ``keys``: the last successful row, else the last error row
    (an episode that raised is retried on resume and may appear more than once)."""
    best: dict[tuple, dict[str, str]] = {}
    for r in rows:
        k = _row_key(r)
        if k not in keys:
            continue
        if k not in best or not r.get("error") or best[k].get("error"):
            best[k] = r
    return list(best.values())


def _f(v: Any) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Group rows by (planner, backend, profile, horizon, options); the fields are documented
    in docs/outputs.md.

    ``profile`` is the base profile name (all seeds of Profile II together; the six
    Profile I cases separately). ``rmse_median_m`` is over completed episodes;
    ``solve_ms_median`` / ``solve_ms_p99`` are the median of the episodes' medians and the
    99th percentile of their p99s. A group holds every seed and every trial of its
    episodes (:func:`group_stats`).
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
    out = [
        {**dict(zip(GROUP_KEYS, key, strict=True)), **group_stats(rs)}
        for key, rs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0])))
    ]
    return {"groups": out}


def quartiles(values: list[float]) -> tuple[float, float, float] | None:
    """(q25, median, q75) of ``values`` (numpy's linear interpolation); None when empty."""
    if not values:
        return None
    q25, q50, q75 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return float(q25), float(q50), float(q75)


def group_stats(rs: list[dict[str, Any]]) -> dict[str, Any]:
    """The statistics of one aggregate group's rows (every seed and trial; docs/outputs.md)."""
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
    steps = sorted(int(f["step"]) for f in fails if f and "step" in f)
    lo, hi = wilson_interval(len(ok), n)
    rq, sq = quartiles(rmse), quartiles([float(k) for k in steps])
    trials = {int(float(r.get("trial") or 0)) for r in rs}
    return {
        "episodes": n,
        "completed": len(ok),
        "trials": len(trials),
        "success_rate": len(ok) / n if n else None,
        "success_ci95": [lo, hi],
        "rmse_median_m": rq[1] if rq else None,
        "rmse_iqr_m": [rq[0], rq[2]] if rq else None,
        "solve_ms_median": float(np.median(meds)) if meds else None,
        "solve_ms_p99": float(np.percentile(p99s, 99)) if p99s else None,
        "solver_failures": int(sum(int(float(r.get("solver_failures") or 0)) for r in rs)),
        "failure_steps": steps,
        "failure_step": (
            {"median": sq[1], "q25": sq[0], "q75": sq[2], "min": steps[0], "max": steps[-1]}
            if sq
            else None
        ),
        "errors": sum(1 for r in rs if r.get("error")),
    }


def format_aggregate(doc: dict[str, Any]) -> str:
    """The aggregate as a Markdown table."""
    lines = [
        "| planner | backend | profile | N | options | completed k/K [95% CI] | success | "
        "RMSE median (IQR) (m) | failure step median [min, max] | solve median (ms) | "
        "solve p99 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in doc["groups"]:
        lines.append(
            f"| {g['planner']} | {g['backend']} | {g['profile']} | {g['horizon']} | "
            f"{g['options']} | {rate_label(g)} | {fo(g['success_rate'], '{:.2f}')} | "
            f"{rmse_label(g)} | {failure_label(g.get('failure_step'))} | "
            f"{fo(g['solve_ms_median'])} | {fo(g['solve_ms_p99'])} |"
        )
    return "\n".join(lines)


def rate_label(g: dict[str, Any]) -> str:
    """``k/K [lo, hi]``: completed of episodes and the Wilson 95% interval of a group."""
    k = g.get("completed")
    if k is None:  # an aggregate written before the field existed
        k = round((g.get("success_rate") or 0.0) * g["episodes"])
    lo, hi = g["success_ci95"]
    return f"{k}/{g['episodes']} [{fo(lo, '{:.2f}')}, {fo(hi, '{:.2f}')}]"


def rmse_label(g: dict[str, Any]) -> str:
    """``median (q25-q75)`` of a group's RMSE, m."""
    med, iqr = g.get("rmse_median_m"), g.get("rmse_iqr_m")
    if med is None:
        return "-"
    if not iqr:
        return f"{med:.4f}"
    return f"{med:.4f} ({iqr[0]:.4f}-{iqr[1]:.4f})"


def failure_label(fs: dict[str, Any] | None) -> str:
    """``median [min, max]`` of a group's failure steps; ``-`` when none failed."""
    if not fs:
        return "-"
    return f"{fs['median']:g} [{fs['min']}, {fs['max']}]"
