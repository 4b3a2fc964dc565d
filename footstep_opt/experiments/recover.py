"""``footstep-opt recover``: which pushes of a run's or a sweep's episodes left a
recoverable state, and where each failed episode lost one.

For every episode of the folder it needs the episode's course and planner calls
(``calls.csv``). A run folder written by ``footstep-opt run`` holds both (``spec.json`` and
``calls.csv``). A sweep folder holds its episodes' specs in ``episodes.csv``; their calls
are not stored, so each episode is run again from its spec (the loops are deterministic on
one machine) and the re-run's outcome is compared with the row's (``source`` column).
The oracle is :func:`footstep_opt.analysis.recovery.classify_episode`.

Files
-----
``OUT/recover.csv``: one row per episode, :data:`RECOVER_COLUMNS`.
``OUT/recover.json``: per group (simulator, profile, planner, backend, horizon, options)
the counts of :data:`GROUP_COUNTS` and the success rate among the episodes recoverable after
every push with its 95 % Wilson interval, and the provenance of the process.
"""

from __future__ import annotations

import csv
import io
import json
import sys
import typing
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from footstep_opt.alip import COP_LIMIT
from footstep_opt.analysis.figures import wilson_interval
from footstep_opt.analysis.recovery import LOST, EpisodeRecovery, classify_episode
from footstep_opt.episode import read_bool, read_calls_csv, write_atomic
from footstep_opt.experiments.spec import EpisodeSpec, prepare, run_episode

RECOVER_COLUMNS: tuple[str, ...] = (
    "sim",
    "profile",
    "planner",
    "backend",
    "seed",
    "completed",
    "pushes",
    "recoverable",
    "lost_at_step",
    "horizon",
    "trial",
    "options",
    "label",
    "lost_at_t_s",
    "lost_reason",
    "post_push",
    "certificates",
    "failure_step",
    "failure_reason",
    "agrees",
    "oracle_calls",
    "oracle_s",
    "source",
)
"""Columns of ``recover.csv``. The first nine are the contract: ``completed`` 1/0;
``pushes`` the pushes that acted; ``recoverable`` 1 (every post-push state admits a
crossing plan), 0 (one does not, certified; or the start state does not), empty (unknown);
``lost_at_step`` the step of the last recoverable planner call of a failed episode that
had one (numbered as ``failure_step``), else empty. Then: ``label`` (``completed``, ``lost a
recoverable state``, ``unrecoverable from the push``, ``not crossable from the start``,
``unknown``, ``episode error``), ``lost_at_t_s`` (step time of that call, s),
``lost_reason``, ``post_push`` and ``certificates`` (each push's verdict and its proof,
``;``-separated), the episode's failure, ``agrees`` (0 when a completed episode has a
post-push state the oracle did not find recoverable), the oracle's work, and ``source``
(``calls.csv``, ``re-run``, or ``re-run, differs from the row``)."""

GROUP_COUNTS: tuple[str, ...] = (
    "episodes",
    "pushed",
    "recoverable",
    "unrecoverable",
    "unknown",
    "completed",
    "completed_recoverable",
    "lost",
    "disagreements",
    "errors",
)
"""Counts of a ``recover.json`` group: ``pushed`` episodes with at least one push that
acted; among those, ``recoverable`` after every push, ``unrecoverable`` (certified),
``unknown``; ``completed`` of all; ``completed_recoverable``: completed among the
recoverable pushed ones; ``lost``: failed from a recoverable state; ``disagreements``:
rows with ``agrees`` 0."""

GROUP_KEYS = ("sim", "profile", "planner", "backend", "horizon", "options")


class RecoverError(ValueError):
    """A folder ``recover`` cannot read (one line for the user)."""


@dataclass
class _Job:
    spec: EpisodeSpec
    row: dict[str, Any]
    calls: list[tuple] | None
    summary: dict[str, Any] | None


def spec_from_row(row: dict[str, str]) -> EpisodeSpec:
    """The :class:`EpisodeSpec` of an ``episodes.csv`` row (its spec columns,
    :data:`~footstep_opt.experiments.episode_table.SPEC_COLUMNS`, or the ``spec_*`` cells of
    the layout before; a field without one is read from the column of its own name, else
    left at its default)."""
    from footstep_opt.experiments.episode_table import SPEC_COLUMNS

    hints = typing.get_type_hints(EpisodeSpec)
    values: dict[str, Any] = {}
    for f in fields(EpisodeSpec):
        if f.name == "extra":
            continue
        text = row.get(f"spec_{f.name}")
        if text is None:
            text = row.get(SPEC_COLUMNS.get(f.name, f.name))
        if text is None:
            text = row.get(f.name)
        if text is None:
            continue
        values[f.name] = _parse(str(text), hints[f.name], f.name)
    if "trial" not in values and row.get("trial") not in (None, ""):
        values["trial"] = int(row["trial"])
    return EpisodeSpec(**values)


def _parse(text: str, hint: Any, name: str) -> Any:
    args = typing.get_args(hint)
    optional = type(None) in args
    base = next((a for a in args if a is not type(None)), hint) if args else hint
    if text in ("", "None"):
        if optional:
            return None
        if base is bool:
            return False
        if base is int and name == "trial":
            return 0
        raise RecoverError(f"episodes.csv: empty value of spec field {name!r}")
    try:
        if base is bool:
            return bool(read_bool(text))
        if base is int:
            return int(float(text))
        if base is float:
            return float(text)
    except ValueError:
        raise RecoverError(
            f"episodes.csv: spec field {name!r} = {text!r} is not a {base.__name__}"
        ) from None
    return text


def jobs_of(folder: str | Path) -> list[_Job]:
    """The episodes of a run or sweep folder (raises :class:`RecoverError`)."""
    src = Path(folder)
    if not src.is_dir():
        raise RecoverError(f"--from {src}: not a folder")
    if (src / "summary.json").exists():
        spec_path = src / "spec.json"
        if not spec_path.exists():
            raise RecoverError(
                f"--from {src}: no spec.json (written by footstep-opt run of this version): "
                "run the episode again"
            )
        try:
            spec_doc = json.loads(spec_path.read_text())
            summary = json.loads((src / "summary.json").read_text())
            spec = EpisodeSpec(**spec_doc)
        except (ValueError, TypeError) as exc:
            raise RecoverError(
                f"--from {src}: unreadable spec.json or summary.json: {exc}"
            ) from None
        calls_path = src / "calls.csv"
        calls = read_calls_csv(calls_path) if calls_path.exists() else None
        return [_Job(spec, summary, calls, summary if calls is not None else None)]
    csv_path = src / "episodes.csv"
    if csv_path.exists():
        from footstep_opt.experiments.sweep import read_rows

        rows = read_rows(csv_path)  # either layout, in the current one
        if rows and not any(k.startswith("spec_") or k == "sim" for k in rows[0]):
            raise RecoverError(f"--from {csv_path}: not an episodes.csv of footstep-opt sweep")
        return [_sweep_job(src, r) for r in rows]
    raise RecoverError(
        f"--from {src}: neither a run folder (summary.json) nor a sweep (episodes.csv)"
    )


def _sweep_job(src: Path, row: dict[str, str]) -> _Job:
    """A sweep row's job: its stored calls (``calls/``) and summary when present."""
    from footstep_opt.experiments.sweep import _row_key, calls_path

    spec = spec_from_row(row)
    path = calls_path(src, _row_key(row))
    if row.get("error") or not path.exists():
        return _Job(spec, row, None, None)
    return _Job(spec, row, read_calls_csv(path), _row_summary(row))


def _row_summary(row: dict[str, str]) -> dict[str, Any]:
    """``completed`` and ``failure`` of a sweep row (a JSON ``failure`` cell, or the
    ``failure_step`` and ``failure_reason`` columns)."""
    failure: dict[str, Any] | None = None
    cell = row.get("failure")
    if cell not in (None, "", "null"):
        try:
            failure = json.loads(str(cell))
        except ValueError:
            failure = {"reason": str(cell)}
    elif row.get("failure_reason"):
        step = row.get("failure_step")
        failure = {"step": int(float(step)) if step else "", "reason": row["failure_reason"]}
    return {"completed": bool(read_bool(row.get("completed"))), "failure": failure}


def _recover_one(job: _Job) -> dict[str, Any]:
    """The ``recover.csv`` row of one episode (never raises for an episode's own error)."""
    spec, row = job.spec, job.row
    out: dict[str, Any] = {
        "sim": spec.sim,
        "profile": row.get("course") or row.get("profile") or spec.profile,
        "planner": spec.planner,
        "backend": row.get("backend") or spec.normalized().backend,
        "seed": spec.seed,
        "horizon": row.get("horizon") or spec.normalized().horizon,
        "trial": spec.trial,
        "options": spec.options_label(),
    }
    if row.get("error"):
        out.update(label="episode error", completed=0, source="row")
        return out
    episode = prepare(spec)
    summary, calls, source = job.summary, job.calls, "calls.csv"
    if calls is None or summary is None:
        res = run_episode(episode)
        summary, calls, source = res.summary, res.calls, "re-run"
        if "completed" in row and bool(read_bool(row["completed"])) != bool(summary["completed"]):
            source = "re-run, differs from the row"
    cop = tuple(COP_LIMIT) if spec.ankle else None  # the loops' ankle strategy's limit
    rec = classify_episode(episode.course, calls, summary, episode.params, cop_limit=cop)
    out.update(_fields(rec, summary))
    out["source"] = source
    return out


def _fields(rec: EpisodeRecovery, summary: dict[str, Any]) -> dict[str, Any]:
    fail = summary.get("failure") or {}
    return {
        "completed": int(bool(summary.get("completed"))),
        "pushes": rec.pushes,
        "recoverable": "" if rec.recoverable is None else int(rec.recoverable),
        "lost_at_step": "" if rec.lost_at_step is None else rec.lost_at_step,
        "label": rec.label,
        "lost_at_t_s": "" if rec.lost_at_t is None else f"{rec.lost_at_t:.3f}",
        "lost_reason": rec.lost_reason,
        "post_push": ";".join(r.verdict for r in rec.post_push),
        "certificates": ";".join(r.certificate for r in rec.post_push),
        "failure_step": fail.get("step", ""),
        "failure_reason": fail.get("reason", ""),
        "agrees": int(rec.agrees),
        "oracle_calls": rec.oracle_calls,
        "oracle_s": f"{rec.oracle_s:.3f}",
    }


def _iter_rows(jobs: list[_Job], workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1 or len(jobs) <= 1:
        for j in jobs:
            yield _recover_one(j)
        return
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        yield from pool.map(_recover_one, jobs)


def recover(
    folder: str | Path, out: str | Path, workers: int = 1, progress: bool = True
) -> list[dict[str, Any]]:
    """Judge every episode of ``folder``; writes ``out/recover.csv`` and ``recover.json``.

    Parameters
    ----------
    folder : str or Path
        A run folder (``summary.json``, ``spec.json``, ``calls.csv``) or a sweep folder
        (``episodes.csv``).
    out : str or Path
        Output folder (created).
    workers : int
        Processes (re-runs and oracle calls in parallel).
    progress : bool
        A progress bar on stderr.

    Returns
    -------
    list of dict
        The rows of ``recover.csv``, in the folder's episode order.
    """
    jobs = jobs_of(folder)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="recover", unit="episode", file=sys.stderr)
    rows = []
    for r in _iter_rows(jobs, workers):
        rows.append(r)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=RECOVER_COLUMNS, extrasaction="ignore")
    wr.writeheader()
    for r in rows:
        wr.writerow({k: r.get(k, "") for k in RECOVER_COLUMNS})
    write_atomic(out / "recover.csv", buf.getvalue())
    write_recover_json(rows, out / "recover.json", str(folder))
    return rows


def group_counts(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per group of :data:`GROUP_KEYS`: :data:`GROUP_COUNTS`, ``success_recoverable``
    (completed among the recoverable pushed episodes) and its ``success_recoverable_ci95``."""
    groups: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        key = tuple(str(r.get(k, "")) for k in GROUP_KEYS)
        g = groups.setdefault(key, {**dict(zip(GROUP_KEYS, key, strict=True))})
        for c in GROUP_COUNTS:
            g.setdefault(c, 0)
        g["episodes"] += 1
        if r.get("label") == "episode error":
            g["errors"] += 1
            continue
        done = bool(r.get("completed"))
        g["completed"] += int(done)
        g["lost"] += int(r.get("label") == LOST)
        g["disagreements"] += int(r.get("agrees", 1) == 0)
        if int(r.get("pushes") or 0) == 0:
            continue
        g["pushed"] += 1
        rec = r.get("recoverable")
        if rec == 1:
            g["recoverable"] += 1
            g["completed_recoverable"] += int(done)
        elif rec == 0:
            g["unrecoverable"] += 1
        else:
            g["unknown"] += 1
    out = []
    for g in groups.values():
        n, k = g["recoverable"], g["completed_recoverable"]
        g["success_recoverable"] = k / n if n else None
        g["success_recoverable_ci95"] = list(wilson_interval(k, n)) if n else None
        out.append(g)
    return out


def write_recover_json(rows: list[dict[str, Any]], path: Path, source: str) -> Path:
    """``recover.json``: the source folder, :func:`group_counts`, the provenance."""
    from footstep_opt.provenance import provenance

    doc = {"from": source, "groups": group_counts(rows), "provenance": provenance()}
    return write_atomic(path, json.dumps(doc, indent=2) + "\n")


def format_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of :func:`group_counts` for the terminal."""
    lines = [f"{'group':56s}pushed  recov.  unrec.  unknown  completed/recov.  lost  disagree"]
    for g in group_counts(rows):
        name = f"{g['sim']} {g['profile']} {g['planner']}/{g['backend']} N={g['horizon']}"
        if g["options"] not in ("", "default"):
            name += f" [{g['options']}]"
        ci = g["success_recoverable_ci95"]
        rate = (
            f"{g['completed_recoverable']}/{g['recoverable']} [{ci[0]:.2f}, {ci[1]:.2f}]"
            if ci
            else "-"
        )
        lines.append(
            f"{name[:56]:56s}{g['pushed']:6d}{g['recoverable']:8d}{g['unrecoverable']:8d}"
            f"{g['unknown']:9d}  {rate:>16s}{g['lost']:6d}{g['disagreements']:10d}"
        )
    return "\n".join(lines)


def write_spec(spec: EpisodeSpec, out_dir: str | Path) -> Path:
    """Write ``out_dir/spec.json``: the episode's spec (what ``recover`` rebuilds it from)."""
    doc = {k: v for k, v in asdict(spec).items() if k != "extra"}
    path = Path(out_dir) / "spec.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, json.dumps(doc, indent=2) + "\n")
