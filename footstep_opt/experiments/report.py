"""Study lists and their reports: ``footstep-opt report`` (docs/reproducing.md).

A study list (TOML, the shipped one is ``footstep_opt/experiments/studies.toml``) holds
``[[study]]`` tables, each one ``footstep-opt sweep`` (:func:`load_studies`). A report
(:mod:`footstep_opt.cli.report`) runs or resumes every selected study as a sweep into
``OUT/<name>`` through the sweep command's own code path, then renders one Markdown table
per study (:func:`render`): the study's exact sweep command, per group completed k/K with
its Wilson 95% interval, the RMSE median and interquartile range, and the machine (CPU
model, BLAS kernel, versions, from the aggregate's provenance). :func:`write_docs` puts the
tables between the marker comments of ``docs/results.md`` and ``README.md``.
"""

from __future__ import annotations

import json
import re
import shlex
import time
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

REQUIRED = ("name", "title", "sim", "profile", "planner", "backend", "seeds")
"""The keys every study has; they lead its sweep command in this order (without name,
title)."""
META = ("name", "title", "quick", "headline")
"""Keys that describe the study, not its sweep."""
RUNNER = ("out", "workers", "engine", "scheduler")
"""Sweep options the report sets itself (not allowed in a study)."""
MARKERS = {
    "results": ("<!-- report:results -->", "<!-- /report:results -->"),
    "headline": ("<!-- report:headline -->", "<!-- /report:headline -->"),
}
"""The generated sections of ``docs/results.md`` (results) and ``README.md`` (headline)."""


class StudyError(ValueError):
    """A malformed study list or study (the message names the file, study and field)."""


@dataclass
class Study:
    """One ``[[study]]``: ``options`` are its sweep keys in file order, ``overrides`` its
    ``quick_<key>`` replacements."""

    name: str
    title: str
    options: dict[str, Any]
    quick: bool = False
    headline: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)
    source: str = "studies.toml"

    def sweep_options(self, quick: bool = False) -> dict[str, Any]:
        """The sweep keys, with the ``quick_`` overrides when ``quick``."""
        opts = dict(self.options)
        if quick:
            opts.update(self.overrides)
        lead = [k for k in REQUIRED if k in opts]
        return {k: opts[k] for k in lead + [k for k in opts if k not in lead]}

    def argv(
        self, out: str | Path, quick: bool = False, flags: dict[str, bool] | None = None
    ) -> list[str]:
        """The ``footstep-opt sweep`` arguments (without ``sweep``) into ``out/<name>``.
        ``flags``: the sweep's options (``{option: takes no value}``); a key that is none
        of them is refused. Without ``flags`` every key is passed on as ``--key value``."""
        args: list[str] = []
        for key, value in self.sweep_options(quick).items():
            opt = "--" + key.replace("_", "-")
            if flags is not None and opt not in flags:
                raise StudyError(
                    f"{self.source}: study {self.name}: {key}: footstep-opt sweep has no "
                    f"option {opt}"
                )
            if flags is not None and flags[opt]:  # a flag option: set or omitted
                if value is True:
                    args.append(opt)
                continue
            args += [opt, _arg(value)]
        return args + ["--out", str(Path(out) / self.name)]

    def command(self, out: str | Path, quick: bool = False) -> str:
        """The equivalent ``footstep-opt sweep ...`` line."""
        argv = self.argv(out, quick)
        return " ".join(["footstep-opt", "sweep", *map(shlex.quote, argv)])


def _arg(value: Any) -> str:
    if isinstance(value, list):
        return ",".join(_arg(v) for v in value)
    if isinstance(value, bool):
        return "on" if value else "off"
    return str(value)


def default_studies() -> Path:
    """The shipped study list."""
    return Path(str(resources.files("footstep_opt.experiments") / "studies.toml"))


def _scalar_ok(v: Any) -> bool:
    if isinstance(v, list):
        return bool(v) and all(isinstance(x, str | int | float | bool) for x in v)
    return isinstance(v, str | int | float | bool)


def _check_value(where: str, key: str, v: Any) -> None:
    from footstep_opt.experiments.sweep import parse_seeds

    if key == "seeds":
        if not isinstance(v, str):
            raise StudyError(f'{where}: seeds: expected a string "A:B", got {v!r}')
        try:
            parse_seeds(v)
        except ValueError as exc:
            raise StudyError(f"{where}: seeds: {exc}") from None
    elif key == "sim":
        if v not in ("rom", "mujoco"):
            raise StudyError(f"{where}: sim: expected rom or mujoco, got {v!r}")
    elif key in ("profile", "planner", "backend"):
        items = v if isinstance(v, list) else [v]
        if not items or not all(isinstance(x, str) and x for x in items):
            raise StudyError(f"{where}: {key}: expected a string or a list of strings, got {v!r}")
    elif key == "trials":
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise StudyError(f"{where}: trials: expected an integer >= 1, got {v!r}")
    elif not _scalar_ok(v):
        raise StudyError(f"{where}: {key}: expected a string, number, boolean or list, got {v!r}")


def parse_study(table: Any, index: int, source: str) -> Study:
    """One ``[[study]]`` table (``index`` from 1) as a :class:`Study`."""
    if not isinstance(table, dict):
        raise StudyError(f"{source}: study {index}: expected a table")
    name = table.get("name")
    where = f"{source}: study {index}" + (f" ({name})" if isinstance(name, str) else "")
    for key in REQUIRED:
        if key not in table:
            raise StudyError(f"{where}: {key}: missing (every study needs {', '.join(REQUIRED)})")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise StudyError(f"{where}: name: expected letters, digits, _ . - only, got {name!r}")
    if not isinstance(table["title"], str) or not table["title"].strip():
        raise StudyError(f"{where}: title: expected a non-empty string")
    for key in ("quick", "headline"):
        if key in table and not isinstance(table[key], bool):
            raise StudyError(f"{where}: {key}: expected true or false, got {table[key]!r}")
    options, overrides = {}, {}
    for key, v in table.items():
        if key in META:
            continue
        base = key.removeprefix("quick_")
        if key.replace("-", "_") in RUNNER or base.replace("-", "_") in RUNNER:
            raise StudyError(f"{where}: {key}: set by footstep-opt report itself, not a study key")
        if key.startswith("quick_"):
            if base in META:
                raise StudyError(f"{where}: {key}: {base} has no quick override")
            _check_value(where, key if base != "seeds" else "seeds", v)
            overrides[base] = v
        else:
            _check_value(where, key, v)
            options[key] = v
    quick = table.get("quick", bool(overrides))
    return Study(
        name=name,
        title=table["title"].strip(),
        options=options,
        quick=quick,
        headline=table.get("headline", False),
        overrides=overrides,
        source=source,
    )


def load_studies(path: str | Path | None = None) -> list[Study]:
    """The studies of ``path`` (default: the shipped list); a :class:`StudyError` naming the
    file, the study and the field when it is malformed."""
    p = Path(path) if path is not None else default_studies()
    source = str(path) if path is not None else "studies.toml"
    try:
        doc = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise StudyError(f"{source}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{source}: invalid TOML: {exc}") from None
    unknown = sorted(set(doc) - {"study"})
    if unknown:
        raise StudyError(f"{source}: {unknown[0]}: unknown top-level key (expected [[study]])")
    tables = doc.get("study")
    if not isinstance(tables, list) or not tables:
        raise StudyError(f"{source}: study: no [[study]] table")
    studies = [parse_study(t, i, source) for i, t in enumerate(tables, 1)]
    seen: set[str] = set()
    for s in studies:
        if s.name in seen:
            raise StudyError(f"{source}: study {s.name}: name: used twice")
        seen.add(s.name)
    return studies


def select(studies: list[Study], only: str | None, quick: bool) -> list[Study]:
    """The studies ``--only`` (a comma list of names) and ``--quick`` select."""
    chosen = studies
    if only:
        names = [n.strip() for n in only.split(",") if n.strip()]
        known = {s.name for s in studies}
        for n in names:
            if n not in known:
                raise StudyError(
                    f"--only: unknown study {n!r} (the list has {', '.join(sorted(known))})"
                )
        chosen = [s for s in studies if s.name in names]
    if quick:
        chosen = [s for s in chosen if s.quick]
    if not chosen:
        why = " (no study of the list is quick)" if quick else ""
        raise StudyError("no study selected" + why)
    return chosen


# ---------------------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------------------


def group_stats(group: dict[str, Any], rmse_values: list[float] | None = None) -> dict[str, Any]:
    """``k``, ``n``, ``ci`` (Wilson 95%), ``rmse`` (median), ``iqr`` and ``fail_step`` (the
    median failing stone) of an aggregate group; the IQR is the aggregate's
    ``rmse_iqr_m`` (``[q25, q75]``, as its width q75 - q25) when it has one, else computed
    from ``rmse_values``."""
    from footstep_opt.analysis.figures import wilson_interval

    n = int(group.get("episodes") or 0)
    k = group.get("completed")
    if not isinstance(k, int) or isinstance(k, bool):
        k = round((group.get("success_rate") or 0.0) * n)
    iqr = group.get("rmse_iqr_m")
    if isinstance(iqr, list | tuple):  # the aggregate's [q25, q75]: the range's width
        iqr = float(iqr[1] - iqr[0]) if len(iqr) == 2 and None not in iqr else None
    if iqr is None and rmse_values:
        q1, q3 = np.percentile(rmse_values, [25, 75])
        iqr = float(q3 - q1)
    steps = group.get("failure_steps") or []
    return {
        "k": k,
        "n": n,
        "ci": wilson_interval(k, n),
        "rmse": group.get("rmse_median_m"),
        "iqr": iqr,
        "fail_step": float(np.median(steps)) if steps else None,
    }


def group_key(row: dict[str, Any]) -> tuple:
    """The aggregate group (its key columns) an ``episodes.csv`` row belongs to."""
    from footstep_opt.experiments.sweep import GROUP_KEYS, aggregate

    g = aggregate([row])["groups"][0]
    return tuple(str(g[k]) for k in GROUP_KEYS)


def rmse_by_group(rows: list[dict[str, Any]]) -> dict[tuple, list[float]]:
    """The completed episodes' ``rmse_m`` per group key."""
    out: dict[tuple, list[float]] = {}
    for r in rows:
        if str(r.get("completed")) != "True":
            continue
        try:
            v = float(r.get("rmse_m"))
        except (TypeError, ValueError):
            continue
        if np.isfinite(v):
            out.setdefault(group_key(r), []).append(v)
    return out


def machine_line(prov: dict[str, Any] | None) -> str:
    """The machine and stack of a provenance record, on one line."""
    if not prov:
        return "Machine: unknown (no provenance)"
    b = prov.get("blas") or {}
    kernel = b.get("architecture") or "unknown"
    env = b.get("openblas_coretype")
    blas = f"{b.get('library') or 'BLAS ?'} {b.get('version') or ''}".strip()
    blas += f", core type {kernel}" + (f" (OPENBLAS_CORETYPE={env})" if env else "")
    commit = prov.get("git_commit")
    code = f"footstep_opt {prov.get('footstep_opt')}"
    if commit:
        code += f" at {commit[:10]}" + (" (modified)" if prov.get("git_dirty") else "")
    pk = prov.get("packages") or {}
    libs = ", ".join(f"{n} {v}" for n, v in pk.items() if v)
    return (
        f"Machine: {prov.get('cpu_model') or 'CPU unknown'}; {blas}; {code}; "
        f"Python {prov.get('python')}; {libs}"
    )


def _m(v: float | None, fmt: str = "{:.4f}") -> str:
    return "-" if v is None else fmt.format(v)


def study_table(doc: dict[str, Any], rmse_values: dict[tuple, list[float]]) -> str:
    """The Markdown table of one study's aggregate."""
    from footstep_opt.experiments.sweep import GROUP_KEYS

    lines = [
        "| planner | backend | profile | N | options | completed | 95% CI | "
        "RMSE median (m) | RMSE IQR (m) | failing stone median | errors |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in doc["groups"]:
        st = group_stats(g, rmse_values.get(tuple(str(g[k]) for k in GROUP_KEYS)))
        lo, hi = st["ci"]
        lines.append(
            f"| {g['planner']} | {g['backend']} | {g['profile']} | {g['horizon']} | "
            f"{g['options']} | {st['k']}/{st['n']} | [{lo:.2f}, {hi:.2f}] | {_m(st['rmse'])} | "
            f"{_m(st['iqr'])} | {_m(st['fail_step'], '{:g}')} | {g.get('errors', 0)} |"
        )
    return "\n".join(lines)


def study_block(study: Study, out: str | Path, quick: bool, ran: bool) -> str:
    """One study's section: title, command, table and machine line."""
    from footstep_opt.experiments.sweep import read_rows

    lines = [f"### {study.title}", "", f"Command: `{study.command(out)}`", ""]
    if not ran:
        why = "not in the `--quick` subset" if quick else "not selected"
        lines += [f"Not run by this report ({why}).", ""]
        return "\n".join(lines)
    if quick:
        lines += [f"Figures from the `--quick` subset: `{study.command(out, quick=True)}`", ""]
    d = Path(out) / study.name
    doc = json.loads((d / "aggregate.json").read_text())
    rows = read_rows(d / "episodes.csv")
    lines += [study_table(doc, rmse_by_group(rows)), "", machine_line(doc.get("provenance")), ""]
    return "\n".join(lines)


def render(
    studies: list[Study],
    ran: set[str],
    out: str | Path,
    quick: bool,
    command: str,
    wall_s: float | None = None,
    stats: dict[str, dict[str, Any]] | None = None,
) -> str:
    """The Markdown of ``studies`` (those in ``ran`` with their tables); ``stats``:
    :func:`run_report`'s, for the episode counts of the header."""
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    head = f"Generated by `{command}` ({when}"
    if wall_s is not None:
        head += f", wall time {wall_s:.0f} s"
    if stats:
        mine = [v for k, v in stats.items() if any(s.name == k for s in studies)]
        n, r = sum(v["episodes"] for v in mine), sum(v["run"] for v in mine)
        head += f"; {r} of these {n} episodes run by it, the rest resumed from the folder"
    head += ")."
    head += (
        " Completed is k/K episodes with the Wilson 95% interval; RMSE over the stones "
        "reached, of the completed episodes; IQR the interquartile range of their RMSEs."
    )
    blocks = [head, ""] + [study_block(s, out, quick, s.name in ran) for s in studies]
    return "\n".join(blocks).rstrip() + "\n"


def replace_section(text: str, tag: str, body: str, source: str) -> str:
    """``text`` with the part between ``tag``'s markers replaced by ``body``."""
    start, end = MARKERS[tag]
    i, j = text.find(start), text.find(end)
    if i < 0 or j < 0 or j < i:
        raise StudyError(f"{source}: no {start} ... {end} section to rewrite")
    return text[: i + len(start)] + "\n\n" + body.rstrip() + "\n\n" + text[j:]


def section(text: str, tag: str) -> str | None:
    """The generated section ``tag`` of ``text`` (None when it has none)."""
    start, end = MARKERS[tag]
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        return None
    return text[i + len(start) : j]


def write_docs(
    root: str | Path, results: str = "", headline: str = "", dry: bool = False
) -> list[Path]:
    """Rewrite the generated sections of ``root/docs/results.md`` and ``root/README.md``
    (``dry``: only check that both files have their markers)."""
    from footstep_opt.episode import write_atomic

    targets = [(Path(root) / "docs" / "results.md", "results", results)]
    targets.append((Path(root) / "README.md", "headline", headline))
    new = []
    for path, tag, body in targets:  # both checked before either is written
        if not path.exists():
            raise StudyError(f"--write-docs: {path}: no such file")
        new.append((path, replace_section(path.read_text(), tag, body, str(path))))
    if dry:
        return []
    for path, text in new:
        write_atomic(path, text)
    return [p for p, _ in new]
