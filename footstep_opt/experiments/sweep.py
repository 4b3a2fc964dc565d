"""Monte Carlo sweeps: the product of planners, backends, horizons, options and seeds.

Each finished episode is appended to ``DIR/episodes.csv`` at once (one row: the spec, the
summary fields flattened into one value per cell, the provenance;
:mod:`footstep_opt.experiments.episode_table`), so an interrupted sweep resumes where it
stopped: rows already in the file are not run again. ``DIR/aggregate.json`` is rewritten
at the end (and can be rebuilt from the CSV with :func:`aggregate`). At the end the file
is compacted to one row per episode (the row of an errored episode that a resumed sweep
ran again is dropped), and ``DIR/episodes.parquet`` holds the same rows, typed, when
pyarrow is installed.

A file of the layout before the flattened one is read converted
(:func:`read_rows`); a sweep resuming it first keeps it as ``DIR/episodes_v1.csv`` and
rewrites ``episodes.csv`` in the current layout, with the same values.

Crash safety: every row is one physical line (newlines in values are escaped), written
with one ``write`` call, flushed and fsynced; before appending, a torn last row (a kill or
a full disk during a write: no final newline, or the wrong number of fields) is dropped
with a message, so it is run again instead of swallowing the next row. ``aggregate.json``
is written atomically (temporary file and rename). ``DIR/.sweep.lock`` holds the process
id of the sweep working in the directory: a second sweep on it is refused
(:class:`SweepLocked`) while that process lives; a stale lock is taken over with a message.

Engines: ``local`` (a process pool on this machine, the default) or ``dask`` (an existing
Dask distributed cluster given by its scheduler address, or ``local-cluster`` to start a
local one), for sweeps that outgrow one machine (docs/cluster.md). A task carries its
episode by content: the course (profile file read and laid out on the driver) and the
loop model (model file read on the driver) travel inside the
:class:`~footstep_opt.experiments.spec.Episode`, so no worker opens a user's file and a
relative path means the driver's working directory. Before any task, every Dask worker's
software stack is compared with the driver's (:func:`check_workers`): a mismatch is one
error (:class:`WorkerMismatch`) and nothing runs.

Shards: :func:`select_shard` takes shard ``i`` of ``n`` of a sweep's episodes (every
episode whose index in the sweep's order is ``i`` mod ``n``); a shard's folder holds its
``shard.json`` (:func:`shard_manifest`), and :func:`merge_shards` joins the shard folders
into one sweep folder, the same as the unsharded sweep's.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import platform
import shutil
import signal
import sys
import threading
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import closing
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.analysis.figures import wilson_interval
from footstep_opt.closed_loop import MAX_TRIALS
from footstep_opt.episode import fmt_optional as fo
from footstep_opt.episode import read_bool, write_atomic, write_calls_csv
from footstep_opt.experiments.episode_table import (
    ROW_FIELDS,
    SPEC_FIELDS,  # noqa: F401 - re-exported: the spec fields of a row's key
    episode_row,
    is_old_layout,
    parquet_available,
    spec_values,
    tidy,
    write_parquet,
)
from footstep_opt.experiments.spec import Episode, EpisodeSpec, run_episode, spec_key
from footstep_opt.provenance import provenance
from footstep_opt.terrain import profile_I_cases

GROUP_KEYS = ("planner", "backend", "profile", "horizon", "options")
LOCK_NAME = ".sweep.lock"
BACKUP_NAME = "episodes_v1.csv"
"""Where a resumed sweep keeps an ``episodes.csv`` of the layout before the flattened one."""
SHARD_NAME = "shard.json"
"""A shard folder's manifest (:func:`shard_manifest`)."""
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


class SweepFolderError(RuntimeError):
    """The output directory's ``episodes.csv`` is not a sweep's (left untouched)."""


ForeignOutput = SweepFolderError
"""The same error under the name the output-folder checks use."""


class EngineError(RuntimeError):
    """The engine cannot run the sweep (the Dask extra missing, a scheduler out of reach)."""


SCHEDULER_TIMEOUT_S = 5.0
"""How long the dask engine tries to reach a scheduler address before it gives up, s."""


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


def parse_seeds(text: str, option: str = "--seeds") -> list[int]:
    """``"A:B"`` (B exclusive), ``"A"`` or ``"A,B,C"``: seeds in ``0 .. MAX_SEED``, at most
    :data:`~footstep_opt.limits.MAX_SEEDS` of them (a ValueError naming ``option``)."""
    from footstep_opt.limits import MAX_SEED, MAX_SEEDS

    try:
        if ":" in text:
            a, b = (int(v) for v in text.split(":"))
            if b - a > MAX_SEEDS:
                raise ValueError(
                    f"{option}: {text!r} selects {b - a} seeds, more than the limit {MAX_SEEDS}"
                )
            seeds = list(range(a, b))
        else:
            parts = text.split(",")
            if len(parts) > MAX_SEEDS:
                raise ValueError(f"{option}: {len(parts)} seeds, more than the limit {MAX_SEEDS}")
            seeds = [int(s) for s in parts]
    except ValueError as exc:
        if str(exc).startswith(option):
            raise
        raise ValueError(
            f"{option}: expected A:B or a comma list of integers, got {text!r}"
        ) from None
    if not seeds:
        raise ValueError(f"{option}: {text!r} selects no seed")
    bad = [s for s in seeds if not 0 <= s <= MAX_SEED]
    if bad:
        raise ValueError(f"{option}: seeds must be in 0..{MAX_SEED}, got {bad[0]}")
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
    """Run one episode and flatten it into a CSV row (never raises); an errored episode's
    row has its spec (the group columns too), ``completed = 0`` and the error."""
    spec = episode.spec
    try:
        res = run_episode(episode)
    except Exception as exc:  # noqa: BLE001 - one bad episode must not stop a sweep
        return episode_row(spec, None, f"{type(exc).__name__}: {exc}", provenance())
    row = episode_row(spec, res.summary, "", provenance())
    if episode.course.pushes:
        row[CALLS_KEY] = res.calls  # written by the sweep's process (calls_path)
    return row


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of an ``episodes.csv`` in the current layout (:data:`ROW_FIELDS`; a file
    of the old layout is converted, :func:`~footstep_opt.experiments.episode_table.tidy`);
    ``[]`` when the file does not exist."""
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return [tidy(r) for r in csv.DictReader(fh)]


def _row_key(row: dict[str, Any]) -> tuple:
    """The :meth:`EpisodeSpec.key` of a CSV row of either layout (``trial``: its ``trial``
    column; empty in rows written before trials existed, which are trial 0)."""
    return spec_key(spec_values(row))


def _header(csv_path: Path) -> list[str]:
    with csv_path.open(newline="") as fh:
        return next(csv.reader(fh), [])


def _upgrade_header(csv_path: Path, log=None) -> None:
    """Rewrite an ``episodes.csv`` whose header is not :data:`ROW_FIELDS` in the current
    layout, with the same values (a file of the old layout is first kept as
    :data:`BACKUP_NAME`).

    Raises
    ------
    SweepFolderError
        When the file is not a sweep's ``episodes.csv`` (it is left untouched).
    """
    if not csv_path.exists() or csv_path.stat().st_size == 0:
        return
    header = _header(csv_path)
    if header == ROW_FIELDS:
        return
    check_header(csv_path)
    old = is_old_layout(dict.fromkeys(header))
    rows = read_rows(csv_path)
    if old:
        backup = csv_path.with_name(BACKUP_NAME)
        n = 1
        while backup.exists():
            n += 1
            backup = csv_path.with_name(f"episodes_v1.{n}.csv")
        tmp = backup.with_name(f".{backup.name}.{os.getpid()}.tmp")
        shutil.copyfile(csv_path, tmp)  # byte for byte
        os.replace(tmp, backup)
        print(
            f"{csv_path}: rewritten in the current layout (one value per cell), the same "
            f"values; the original is kept as {backup.name}",
            file=log or sys.stderr,
        )
    write_atomic(csv_path, ",".join(ROW_FIELDS) + "\n" + "".join(format_row(r) for r in rows))


def check_header(csv_path: Path) -> None:
    """Refuse an ``episodes.csv`` whose header is neither layout's (:class:`SweepFolderError`;
    the file is not touched). An empty or missing file passes."""
    if not csv_path.exists() or csv_path.stat().st_size == 0:
        return
    with csv_path.open("rb") as fh:
        first = fh.readline()
    if not first.endswith(b"\n") and ",".join(ROW_FIELDS).encode().startswith(first):
        return  # a header torn while being written: repair_csv_tail drops it
    header = set(_header(csv_path))
    if not is_old_layout(dict.fromkeys(header)) and not set(GROUP_KEYS) | {"error"} <= header:
        raise SweepFolderError(
            f"{csv_path}: not an episodes.csv of a sweep, not written by footstep-opt (its "
            "header is not a sweep's); left untouched: use another --out"
        )


def compact(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """One row per episode key, in the order of the keys' first rows: the last successful
    row, else the last error row (an errored episode is retried on resume)."""
    best: dict[tuple, dict[str, str]] = {}
    for r in rows:
        k = _row_key(r)
        if k not in best or not r.get("error") or best[k].get("error"):
            best[k] = r
    return list(best.values())


def _worker_init() -> None:
    """A pool worker ignores SIGINT (the sweep's process ends the workers itself, so that
    a Ctrl-C to the whole process group cannot break the pool half-way), and on Linux
    is sent SIGTERM when the sweep's process dies, so that no worker outlives it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
            if os.getppid() == 1:  # the parent died before the call
                os._exit(1)
        except (OSError, AttributeError):
            pass


def _end_pool(pool: ProcessPoolExecutor, grace_s: float = 2.0) -> None:
    """End a pool's workers now: SIGTERM, then SIGKILL after ``grace_s``; pending episodes
    are cancelled. A further SIGINT meanwhile is ignored, so that it cannot leave a worker
    behind."""
    import time

    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for p in procs:
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + grace_s
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)
        pool.shutdown(wait=False, cancel_futures=True)
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)


def _iter_local(episodes: list[Episode], workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        for e in episodes:
            yield _run_row(e)
        return
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)
    finished = False
    try:
        futs = [pool.submit(_run_row, e) for e in episodes]
        for f in as_completed(futs):
            yield f.result()
        finished = True
    finally:  # an interrupt (or the consumer closing the iterator) ends every worker
        if finished:
            pool.shutdown(wait=True)
        else:
            _end_pool(pool)


class WorkerMismatch(RuntimeError):
    """A Dask worker's software stack differs from the driver's (:func:`check_workers`)."""


STACK_PACKAGES = ("numpy", "scipy", "casadi", "osqp", "clarabel", "daqp", "mujoco", "numba")
"""The libraries whose versions a worker must share with the driver."""


def stack_versions() -> dict[str, str | None]:
    """What a worker must share with the driver: the footstep_opt version and git commit
    (None outside a git checkout), the Python version (major.minor) and the versions of
    :data:`STACK_PACKAGES` (None when not installed)."""
    from importlib import metadata

    prov = provenance()
    out: dict[str, str | None] = {
        "footstep_opt": prov["footstep_opt"],
        "footstep_opt commit": prov["git_commit"],
        "python": ".".join(platform.python_version_tuple()[:2]),
    }
    for name in STACK_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def stack_mismatch(driver: dict[str, Any], worker: dict[str, Any]) -> list[str]:
    """The differences ``name worker-version (driver driver-version)`` of two
    :func:`stack_versions`; the git commit is compared only when both sides have one (a
    worker may run an installed wheel of the same version)."""
    diff = []
    for k, v in driver.items():
        w = worker.get(k)
        if k == "footstep_opt commit" and (v is None or w is None):
            continue
        if w != v:
            diff.append(f"{k} {w} (driver {v})")
    return diff


def check_workers(client: Any) -> int:
    """Compare every worker of a Dask ``client`` with the driver (:func:`stack_versions`);
    returns the number of workers.

    Raises
    ------
    WorkerMismatch
        A worker whose stack differs, naming it and the differences; or no worker.
    """
    versions = client.run(stack_versions)
    if not versions:
        raise WorkerMismatch("the Dask cluster has no worker")
    mine = stack_versions()
    bad = []
    for addr, theirs in sorted(versions.items()):
        diff = stack_mismatch(mine, theirs)
        if diff:
            bad.append(f"{addr}: " + ", ".join(diff))
    if bad:
        raise WorkerMismatch(
            "Dask workers differ from this machine's software (install the same versions "
            "there): " + "; ".join(bad)
        )
    return len(versions)


def _dask() -> tuple[Any, Any, Any]:
    """``(Client, LocalCluster, as_completed)`` of dask.distributed (EngineError without it)."""
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise EngineError(
            "the dask engine needs the 'distributed' extra: pip install 'footstep_opt[distributed]'"
        ) from None
    return Client, LocalCluster, dask_completed


def connect(address: str) -> Any:
    """A Dask client of the scheduler at ``address``, reached within
    :data:`SCHEDULER_TIMEOUT_S` (an :class:`EngineError` otherwise)."""
    Client, _, _ = _dask()
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise EngineError(
            f"--scheduler: cannot reach the Dask scheduler {address!r} within "
            f"{SCHEDULER_TIMEOUT_S:g} s ({msg})"
        ) from None


def check_scheduler(address: str) -> None:
    """Reach the scheduler at ``address`` once (``local-cluster``: only the Dask import)."""
    if address == "local-cluster":
        _dask()
        return
    connect(address).close()


def _iter_dask(episodes: list[Episode], workers: int, address: str) -> Iterator[dict[str, Any]]:
    """Connect (at once, not on the first row), then the rows as they finish."""
    _, LocalCluster, dask_completed = _dask()
    cluster = None
    if address == "local-cluster":
        from dask.distributed import Client

        cluster = LocalCluster(
            n_workers=max(workers, 1), threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    else:
        client = connect(address)

    def rows() -> Iterator[dict[str, Any]]:
        try:
            check_workers(client)
            futs = client.map(_run_row, episodes, pure=False)
            for f in dask_completed(futs):
                yield f.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    return rows()


def run_sweep(
    episodes: list[Episode],
    out_dir: str | Path,
    workers: int = 1,
    engine: str = "local",
    address: str = "local-cluster",
    progress: bool = True,
    manifest: dict[str, Any] | None = None,
    parquet: bool | None = None,
) -> dict[str, Any]:
    """Run (or resume) a sweep of prepared episodes
    (:func:`~footstep_opt.experiments.spec.prepare_all`); returns the aggregate document.

    ``manifest``: the :func:`shard_manifest` of a shard, written to ``DIR/shard.json``
    (refused when the folder holds another shard's). ``parquet``: write
    ``DIR/episodes.parquet`` too (None: when pyarrow is installed; True: always, a
    RuntimeError before any episode runs when pyarrow is missing).
    """
    if parquet and not parquet_available():
        raise RuntimeError("episodes.parquet needs pyarrow: pip install 'footstep_opt[data]'")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = acquire_lock(out)
    try:
        if manifest is not None:
            _write_manifest(out, manifest)
        doc = _run_locked(episodes, out, workers, engine, address, progress)
        if parquet or (parquet is None and parquet_available()):
            write_parquet(read_rows(out / "episodes.csv"), out / "episodes.parquet")
        return doc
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
    check_header(csv_path)  # a foreign file is refused before anything touches it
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
        with closing(it):  # closed at once on an interrupt: the workers end with it
            for row in it:
                calls = row.pop(CALLS_KEY, None)
                if calls:
                    write_calls_csv(calls, calls_path(out, _row_key(row)))
                _write_row(fd, format_row(row))
                if bar is not None:
                    bar.update(1)
        if bar is not None:
            bar.close()
    finally:
        os.close(fd)
    rows = read_rows(csv_path)
    kept = compact(rows)
    if len(kept) < len(rows):  # one row per episode at rest (atomic: all or nothing)
        write_atomic(csv_path, ",".join(ROW_FIELDS) + "\n" + "".join(map(format_row, kept)))
    keys = {e.spec.key() for e in episodes}
    rows = final_rows(kept, keys)
    doc = aggregate(rows)
    # the stack of the process that aggregated the rows (each row has the one that ran it)
    doc["provenance"] = provenance()
    write_atomic(out / "aggregate.json", json.dumps(doc, indent=2))
    return doc


def _write_row(fd: int, text: str) -> None:
    """:func:`_write_all` of one row with SIGINT held back until the row is on disk (a
    Ctrl-C then never tears a row)."""
    main = threading.current_thread() is threading.main_thread()
    if main:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        _write_all(fd, text)
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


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
    for r in map(tidy, rows):
        prof = r.get("profile")
        L, W = r.get("L_m"), r.get("W_m")
        if str(prof).upper() == "I" and L not in (None, "", "None"):
            prof = f"I_L{float(L):.2f}_W{float(W):+.2f}"
        key = (
            r.get("planner"),
            r.get("backend"),
            prof,
            int(float(r.get("horizon"))),
            r.get("options"),
        )
        groups.setdefault(key, []).append(r)
    out = [
        {**dict(zip(GROUP_KEYS, key, strict=True)), **group_stats(rs)}
        for key, rs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0])))
    ]
    return {"groups": out}


def completed(row: dict[str, Any]) -> bool:
    """Did the episode of a row (either layout) complete?"""
    return bool(read_bool(tidy(row).get("completed")))


def failure_step(row: dict[str, Any]) -> int | None:
    """The failure step of a row (either layout; None when it did not fail)."""
    v = tidy(row).get("failure_step")
    return None if v in (None, "") else int(float(v))


def quartiles(values: list[float]) -> tuple[float, float, float] | None:
    """(q25, median, q75) of ``values`` (numpy's linear interpolation); None when empty."""
    if not values:
        return None
    q25, q50, q75 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return float(q25), float(q50), float(q75)


def group_stats(rs: list[dict[str, Any]]) -> dict[str, Any]:
    """The statistics of one aggregate group's rows (every seed and trial; docs/outputs.md)."""
    rs = [tidy(r) for r in rs]
    n = len(rs)
    ok = [r for r in rs if completed(r)]
    rmse = [v for v in (_f(r.get("rmse_m")) for r in ok) if v is not None]
    meds, p99s = [], []
    for r in rs:
        med = _f(r.get("solve_ms_median"))
        if med is not None:
            meds.append(med)
            p99s.append(_f(r.get("solve_ms_p99")))
    steps = sorted(s for s in map(failure_step, rs) if s is not None)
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
    """The aggregate as a Markdown table; its last columns count the group's failed planner
    calls (``solver_failures``, summed over its episodes) and its episodes that raised
    (``errors``: they have no result and count as not completed)."""
    lines = [
        "| planner | backend | profile | N | options | completed k/K [95% CI] | success | "
        "RMSE median (IQR) (m) | failure step median [min, max] | solve median (ms) | "
        "solve p99 (ms) | solver failures | errors |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in doc["groups"]:
        lines.append(
            f"| {g['planner']} | {g['backend']} | {g['profile']} | {g['horizon']} | "
            f"{g['options']} | {rate_label(g)} | {fo(g['success_rate'], '{:.2f}')} | "
            f"{rmse_label(g)} | {failure_label(g.get('failure_step'))} | "
            f"{fo(g['solve_ms_median'], '{:.2f}')} | {fo(g['solve_ms_p99'], '{:.2f}')} | "
            f"{g.get('solver_failures', 0)} | {g.get('errors', 0)} |"
        )
    return "\n".join(lines)


def errors_note(doc: dict[str, Any]) -> str | None:
    """A line naming the episodes of an aggregate that raised (None when none did)."""
    n = sum(int(g.get("errors") or 0) for g in doc["groups"])
    if not n:
        return None
    total = sum(int(g["episodes"]) for g in doc["groups"])
    return (
        f"{n} of {total} episodes raised an error (the error column of episodes.csv says "
        "why); they count as not completed, and a rerun of the same command runs them again"
    )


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


# ---------------------------------------------------------------------------------------
# Shards
# ---------------------------------------------------------------------------------------


class ShardError(ValueError):
    """A bad ``--shard`` or a set of shard folders that does not make one sweep."""


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` (``0 <= i < n``, ``n`` at most :data:`MAX_SHARDS`) as ``(i, n)``."""
    try:
        a, b = text.split("/")
        i, n = int(a), int(b)
    except ValueError:
        raise ShardError(f"--shard: expected i/n (e.g. 0/4), got {text!r}") from None
    if not 1 <= n <= MAX_SHARDS or not 0 <= i < n:
        raise ShardError(f"--shard: expected i/n with 0 <= i < n <= {MAX_SHARDS}, got {text!r}")
    return i, n


MAX_SHARDS = 100_000
"""Largest shard count of ``--shard i/n``."""


def _key_text(key: tuple) -> str:
    return json.dumps([list(kv) for kv in key], separators=(",", ":"))


def sweep_id(specs: list[EpisodeSpec]) -> str:
    """SHA-256 of the sweep's episode keys in order: the same for every shard of one sweep."""
    h = hashlib.sha256()
    for s in specs:
        h.update(_key_text(s.key()).encode() + b"\n")
    return h.hexdigest()


def select_shard(specs: list[EpisodeSpec], index: int, count: int) -> list[EpisodeSpec]:
    """Shard ``index`` of ``count``: the episodes whose position in ``specs`` (the sweep's
    order, :func:`expand`) is ``index`` mod ``count``."""
    if not 0 <= index < count:
        raise ShardError(f"shard {index}/{count}: expected 0 <= i < n")
    return specs[index::count]


def shard_manifest(specs: list[EpisodeSpec], index: int, count: int) -> dict[str, Any]:
    """``shard.json`` of shard ``index`` of ``count`` of the sweep ``specs`` (all of it):
    ``shard``, ``shards``, ``episodes`` (of the whole sweep), ``sweep_id``
    (:func:`sweep_id`) and ``positions``: ``[position in the sweep, episode key]`` of the
    shard's episodes."""
    return {
        "shard": index,
        "shards": count,
        "episodes": len(specs),
        "sweep_id": sweep_id(specs),
        "positions": [[i, _key_text(specs[i].key())] for i in range(index, len(specs), count)],
    }


def _write_manifest(out: Path, manifest: dict[str, Any]) -> None:
    path = out / SHARD_NAME
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if not isinstance(old, dict) or any(
            old.get(k) != manifest[k] for k in ("shard", "shards", "sweep_id")
        ):
            raise ShardError(f"{out}: holds another shard or sweep ({path}); use another --out")
    elif (out / "episodes.csv").exists():
        raise ShardError(f"{out}: holds an unsharded sweep; use another --out for a shard")
    write_atomic(path, json.dumps(manifest))


def _read_lines(csv_path: Path) -> tuple[str, list[str]]:
    """The header line and the row lines of an ``episodes.csv`` (one physical line per row)."""
    data = csv_path.read_bytes()
    if not data:
        raise ShardError(f"{csv_path}: empty")
    # rows end in "\n" only (values escape it): other line breaks stay inside their row
    lines = [ln.decode("utf-8") + "\n" for ln in data.rstrip(b"\n").split(b"\n")]
    return lines[0], [ln for ln in lines[1:] if ln.strip()]


def merge_shards(dirs: list[str | Path], out_dir: str | Path) -> dict[str, Any]:
    """Join shard folders (``sweep --shard i/n``) into the sweep folder ``out_dir``.

    Checks that the folders are the ``n`` shards of one sweep (same ``sweep_id``, every
    shard once) and that each shard is complete (a row for every one of its episodes).
    Writes ``episodes.csv``: the shards' header and, per episode, its final row (the last
    successful one, else the last error; :func:`final_rows`) copied byte for byte, in the
    sweep's order (the order an unsharded sweep with one worker writes them); the planner
    calls of its pushed episodes (``calls/``, :func:`calls_path`); and ``aggregate.json`` /
    ``aggregate.md`` computed from those rows as a sweep computes them. Returns the
    aggregate document.

    Raises
    ------
    ShardError
        Missing, repeated or foreign shards, an incomplete shard, different headers, or an
        ``out_dir`` that already holds a sweep.
    """
    out = Path(out_dir)
    if (out / "episodes.csv").exists() or (out / SHARD_NAME).exists():
        raise ShardError(f"--out {out}: already holds a sweep; merge into a new folder")
    manifests = []
    for d in map(Path, dirs):
        try:
            m = json.loads((d / SHARD_NAME).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ShardError(f"{d}: no readable {SHARD_NAME} (not a shard folder): {exc}") from None
        manifests.append((d, m))
    first = manifests[0][1]
    n = first["shards"]
    seen: dict[int, Path] = {}
    for d, m in manifests:
        if m.get("sweep_id") != first["sweep_id"] or m.get("shards") != n:
            raise ShardError(f"{d}: a shard of another sweep than {manifests[0][0]}")
        if m["shard"] in seen:
            raise ShardError(f"{d}: shard {m['shard']}/{n} given twice (also {seen[m['shard']]})")
        seen[m["shard"]] = d
    missing = sorted(set(range(n)) - set(seen))
    if missing:
        raise ShardError(f"shards missing: {', '.join(f'{i}/{n}' for i in missing)}")
    header = None
    placed: list[tuple[int, str, dict[str, str]]] = []
    calls: list[tuple[Path, tuple]] = []  # the shards' calls files (pushed episodes)
    for d, m in manifests:
        csv_path = d / "episodes.csv"
        if not csv_path.exists():
            raise ShardError(f"{d}: no episodes.csv (shard {m['shard']}/{n} has not run)")
        h, lines = _read_lines(csv_path)
        if header is None:
            header = h
        elif h != header:
            raise ShardError(f"{d}: episodes.csv has other columns than the other shards'")
        names = next(csv.reader([h]))
        pos = {k: i for i, k in m["positions"]}
        final: dict[str, tuple[str, dict[str, str]]] = {}
        for ln in lines:
            row = dict(zip(names, next(csv.reader([ln])), strict=False))
            k = _key_text(_row_key(row))
            if k not in pos:
                continue
            if k not in final or not row.get("error") or final[k][1].get("error"):
                final[k] = (ln, row)
        absent = len(pos) - len(final)
        if absent:
            raise ShardError(
                f"{d}: shard {m['shard']}/{n} is incomplete ({absent} of {len(pos)} episodes "
                "missing); run its sweep command again to resume it"
            )
        placed += [(pos[k], ln, row) for k, (ln, row) in final.items()]
        for _, row in final.values():
            key = _row_key(row)
            if calls_path(d, key).exists():
                calls.append((calls_path(d, key), key))
    placed.sort(key=lambda t: t[0])
    out.mkdir(parents=True, exist_ok=True)
    for src, key in calls:
        dst = calls_path(out, key)
        dst.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(dst, src.read_text(encoding="utf-8"))
    write_atomic(out / "episodes.csv", (header or "") + "".join(ln for _, ln, _ in placed))
    if parquet_available():  # as the unsharded sweep writes it
        write_parquet([row for _, _, row in placed], out / "episodes.parquet")
    doc = aggregate([row for _, _, row in placed])
    doc["provenance"] = provenance()
    write_atomic(out / "aggregate.json", json.dumps(doc, indent=2))
    write_atomic(out / "aggregate.md", format_aggregate(doc) + "\n")
    return doc
