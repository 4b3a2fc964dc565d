"""Study lists and their reports: ``footstep-opt report`` (docs/reproducing.md).

A study list (TOML, the shipped one is ``footstep_opt/experiments/studies.toml``) holds
``[[study]]`` tables (:func:`load_studies`), each one ``footstep-opt`` command: a
``sweep`` (the default), a ``bench`` (solver timings), a ``certify`` (global optima by
``bnb``) or a ``viability`` (the full-preview oracle), chosen by the study's ``command``
key (:data:`KINDS`: each kind's required keys and the options the report sets itself). A
report (:mod:`footstep_opt.cli.report`) runs or resumes every selected study into
``OUT/<name>`` through that command's own code path, then renders one Markdown section per
study (:func:`render`): the study's exact command, its table and the machine line. A
sweep's table has per group completed k/K with its Wilson 95% interval, the RMSE median
and interquartile range and the solve times; the other kinds' tables are those of
:mod:`footstep_opt.experiments.report_kinds`. The machine line (CPU model, BLAS kernel,
versions) names the code that ran the episodes or the command, from the provenance the
outputs record (:func:`machine_lines`). :func:`write_docs` puts the sections between the
marker comments of ``docs/results.md`` and ``README.md``.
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

from footstep_opt.experiments.machine import code_label, machine_line, machine_lines

__all__ = ["code_label", "machine_line", "machine_lines"]  # the machine lines' home: .machine


@dataclass(frozen=True)
class Kind:
    """What a study of one ``command`` needs: ``required`` keys (after ``name`` and
    ``title``; they lead its command line in this order), ``runner`` options the report
    sets itself (not allowed in a study), and ``one_of``: keys of which at least one must
    be given (none when empty)."""

    required: tuple[str, ...]
    runner: tuple[str, ...]
    one_of: tuple[str, ...] = ()
    output: str = ""
    """The file whose presence tells that the command finished (a sweep: its aggregate)."""


KINDS: dict[str, Kind] = {
    "sweep": Kind(
        ("sim", "profile", "planner", "backend", "seeds"),
        ("out", "workers", "engine", "scheduler"),
        output="aggregate.json",
    ),
    "bench": Kind(("instances", "seed"), ("out",), output="bench.json"),
    "certify": Kind((), ("out",), one_of=("instances", "episodes"), output="certify.json"),
    "viability": Kind(("profile", "seeds"), ("out", "workers"), output="viability.csv"),
    "recover": Kind(("from",), ("out", "workers"), output="recover.csv"),
}
"""The commands a study can be (its ``command`` key, default ``sweep``)."""

REQUIRED = ("name", "title", *KINDS["sweep"].required)
"""The keys every sweep study has; they lead its sweep command in this order (without
name, title)."""
META = ("name", "title", "quick", "headline", "command", "max_workers")
"""Keys that describe the study, not its command's options."""
RUNNER = KINDS["sweep"].runner
"""Sweep options the report sets itself (not allowed in a sweep study)."""
STUDY_FILE = "study.json"
"""The record a finished bench, certify or viability study leaves in its folder: the
command it ran (a report runs it again only when the command changed)."""
MARKERS = {
    "results": ("<!-- report:results -->", "<!-- /report:results -->"),
    "headline": ("<!-- report:headline -->", "<!-- /report:headline -->"),
}
"""The generated sections of ``docs/results.md`` (results) and ``README.md`` (headline)."""


class StudyError(ValueError):
    """A malformed study list or study (the message names the file, study and field)."""


@dataclass
class Study:
    """One ``[[study]]``: ``options`` are its command's keys in file order, ``overrides``
    its ``quick_<key>`` replacements, ``kind`` the command (a key of :data:`KINDS`),
    ``max_workers`` the most workers it runs with whatever the report's ``--workers``."""

    name: str
    title: str
    options: dict[str, Any]
    quick: bool = False
    headline: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)
    source: str = "studies.toml"
    kind: str = "sweep"
    max_workers: int | None = None

    def command_options(self, quick: bool = False) -> dict[str, Any]:
        """The command's keys, with the ``quick_`` overrides when ``quick``; the kind's
        required keys first."""
        opts = dict(self.options)
        if quick:
            opts.update(self.overrides)
        lead = [k for k in KINDS[self.kind].required if k in opts]
        return {k: opts[k] for k in lead + [k for k in opts if k not in lead]}

    def sweep_options(self, quick: bool = False) -> dict[str, Any]:
        """The sweep keys (:meth:`command_options`; the name of the sweep-only lists)."""
        return self.command_options(quick)

    def workers(self, workers: int) -> int:
        """The workers the study runs with when the report has ``workers``."""
        return min(workers, self.max_workers) if self.max_workers else workers

    def argv(
        self, out: str | Path, quick: bool = False, flags: dict[str, bool] | None = None
    ) -> list[str]:
        """The ``footstep-opt <command>`` arguments (without the command) into
        ``out/<name>``. ``flags``: the command's options (``{option: takes no value}``); a
        key that is none of them is refused. Without ``flags`` every key is passed on as
        ``--key value``."""
        args: list[str] = []
        for key, value in self.command_options(quick).items():
            opt = "--" + key.replace("_", "-")
            if flags is not None and opt not in flags:
                raise StudyError(
                    f"{self.source}: study {self.name}: {key}: footstep-opt {self.kind} has "
                    f"no option {opt}"
                )
            if flags is not None and flags[opt]:  # a flag option: set or omitted
                if value is True:
                    args.append(opt)
                continue
            if self.kind == "recover" and key == "from":  # a sweep study of the same list
                value = str(Path(out) / str(value))
            args += [opt, _arg(value)]
        return args + ["--out", str(Path(out) / self.name)]

    def command(self, out: str | Path, quick: bool = False) -> str:
        """The equivalent ``footstep-opt <command> ...`` line."""
        argv = self.argv(out, quick)
        return " ".join(["footstep-opt", self.kind, *map(shlex.quote, argv)])


def same_command(a: str, b: str) -> bool:
    """Are two command lines the same but for their ``--out`` (a folder moved or reached by
    another path holds the same outputs)?"""

    def strip(line: str) -> list[str]:
        argv = shlex.split(line)
        if "--out" in argv:
            i = argv.index("--out")
            argv = argv[:i] + argv[i + 2 :]
        return argv

    return strip(a) == strip(b)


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


INTEGER_KEYS = {"instances": 1, "trials": 1, "seed": 0, "scip_instances": 0}
"""Keys that take one integer, with its least value."""


def _check_value(where: str, key: str, v: Any, kind: str = "sweep") -> None:
    from footstep_opt.experiments.sweep import parse_seeds

    if key == "seeds":
        if not isinstance(v, str):
            raise StudyError(f'{where}: seeds: expected a string "A:B", got {v!r}')
        try:
            parse_seeds(v)
        except ValueError as exc:
            raise StudyError(f"{where}: seeds: {exc}") from None
    elif key == "sim" and kind == "sweep":
        if v not in ("rom", "mujoco"):
            raise StudyError(f"{where}: sim: expected rom or mujoco, got {v!r}")
    elif key == "from" and kind == "recover":
        if not isinstance(v, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", v):
            raise StudyError(f"{where}: from: expected the name of a sweep study, got {v!r}")
    elif key == "profile" and kind == "viability":
        if not isinstance(v, str) or not v:
            raise StudyError(f"{where}: profile: expected one profile (a string), got {v!r}")
    elif key in ("profile", "planner", "backend") and kind == "sweep":
        items = v if isinstance(v, list) else [v]
        if not items or not all(isinstance(x, str) and x for x in items):
            raise StudyError(f"{where}: {key}: expected a string or a list of strings, got {v!r}")
    elif key in INTEGER_KEYS:
        least = INTEGER_KEYS[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise StudyError(f"{where}: {key}: expected an integer >= {least}, got {v!r}")
    elif not _scalar_ok(v):
        raise StudyError(f"{where}: {key}: expected a string, number, boolean or list, got {v!r}")


def _study_kind(table: dict[str, Any], where: str) -> Kind:
    kind = table.get("command", "sweep")
    if kind not in KINDS:
        raise StudyError(f"{where}: command: expected one of {', '.join(KINDS)}, got {kind!r}")
    spec = KINDS[kind]
    for key in ("name", "title", *spec.required):
        if key not in table:
            need = ", ".join(("name", "title", *spec.required))
            raise StudyError(f"{where}: {key}: missing (every {kind} study needs {need})")
    if spec.one_of and not any(k in table for k in spec.one_of):
        raise StudyError(
            f"{where}: {spec.one_of[0]}: missing (a {kind} study needs one of "
            f"{', '.join(spec.one_of)})"
        )
    mw = table.get("max_workers")
    if mw is not None and (isinstance(mw, bool) or not isinstance(mw, int) or mw < 1):
        raise StudyError(f"{where}: max_workers: expected an integer >= 1, got {mw!r}")
    return spec


def parse_study(table: Any, index: int, source: str) -> Study:
    """One ``[[study]]`` table (``index`` from 1) as a :class:`Study`."""
    if not isinstance(table, dict):
        raise StudyError(f"{source}: study {index}: expected a table")
    name = table.get("name")
    where = f"{source}: study {index}" + (f" ({name})" if isinstance(name, str) else "")
    spec = _study_kind(table, where)
    kind = table.get("command", "sweep")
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
        if key.replace("-", "_") in spec.runner or base.replace("-", "_") in spec.runner:
            raise StudyError(f"{where}: {key}: set by footstep-opt report itself, not a study key")
        if key.startswith("quick_"):
            if base in META:
                raise StudyError(f"{where}: {key}: {base} has no quick override")
            _check_value(where, key if base not in ("seeds", *INTEGER_KEYS) else base, v, kind)
            overrides[base] = v
        else:
            _check_value(where, key, v, kind)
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
        kind=kind,
        max_workers=table.get("max_workers"),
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
    """The studies ``--only`` (a comma list of names, run in that order) and ``--quick``
    select (in the list's order without ``--only``)."""
    chosen = studies
    if only:
        names = [n.strip() for n in only.split(",") if n.strip()]
        known = {s.name for s in studies}
        for n in names:
            if n not in known:
                raise StudyError(
                    f"--only: unknown study {n!r} (the list has {', '.join(sorted(known))})"
                )
        by = {s.name: s for s in studies}
        chosen = [by[n] for n in dict.fromkeys(names)]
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
    from footstep_opt.experiments.sweep import completed

    out: dict[tuple, list[float]] = {}
    for r in rows:
        if not completed(r):
            continue
        try:
            v = float(r.get("rmse_m"))
        except (TypeError, ValueError):
            continue
        if np.isfinite(v):
            out.setdefault(group_key(r), []).append(v)
    return out


def row_provenance(rows: list[dict[str, Any]]) -> list[dict[str, Any] | None]:
    """The provenance of each episode of ``episodes.csv`` rows (the last row of an
    episode wins, an error row never over a result; None when the row has none)."""
    from footstep_opt.experiments.episode_table import row_provenance as provenance_of
    from footstep_opt.experiments.sweep import compact

    return [provenance_of(r) for r in compact(rows)]


def _m(v: float | None, fmt: str = "{:.4f}") -> str:
    return "-" if v is None else fmt.format(v)


def study_table(doc: dict[str, Any], rmse_values: dict[tuple, list[float]]) -> str:
    """The Markdown table of one sweep study's aggregate."""
    from footstep_opt.experiments.sweep import GROUP_KEYS

    lines = [
        "| planner | backend | profile | N | options | completed | 95% CI | "
        "RMSE median (m) | RMSE IQR (m) | failing stone median | errors | "
        "solve median / p99 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in doc["groups"]:
        st = group_stats(g, rmse_values.get(tuple(str(g[k]) for k in GROUP_KEYS)))
        lo, hi = st["ci"]
        solve = f"{_m(g.get('solve_ms_median'), '{:.3g}')} / {_m(g.get('solve_ms_p99'), '{:.3g}')}"
        lines.append(
            f"| {g['planner']} | {g['backend']} | {g['profile']} | {g['horizon']} | "
            f"{g['options']} | {st['k']}/{st['n']} | [{lo:.2f}, {hi:.2f}] | {_m(st['rmse'])} | "
            f"{_m(st['iqr'])} | {_m(st['fail_step'], '{:g}')} | {g.get('errors', 0)} | "
            f"{solve} |"
        )
    return "\n".join(lines)


def _sweep_body(study: Study, d: Path) -> list[str]:
    from footstep_opt.experiments.report_kinds import (
        FIELD_ORACLE_STUDY,
        crossable_table,
        trials_table,
    )
    from footstep_opt.experiments.sweep import read_rows

    doc = json.loads((d / "aggregate.json").read_text())
    rows = read_rows(d / "episodes.csv")
    lines = [study_table(doc, rmse_by_group(rows)), ""]
    trials = trials_table(rows)
    if trials:
        lines += [trials, ""]
    crossable = crossable_table(rows, d.parent / FIELD_ORACLE_STUDY / "viability.csv")
    if crossable:
        lines += [crossable, ""]
    return lines + machine_lines(row_provenance(rows), doc.get("provenance")) + [""]


def _s(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds >= 10 else f"{seconds:.1f} s"


def _wall_line(study: Study, out: str | Path, quick: bool, stat: dict[str, Any] | None) -> str:
    """How long the study took: the report runs of its command that made its outputs (from
    ``study.json``), then what this report did."""
    try:
        rec = json.loads((Path(out) / study.name / STUDY_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        rec = {}
    same = same_command(str(rec.get("command", "")), study.command(out, quick))
    runs = rec.get("runs", []) if same else []
    work = [r for r in runs if r.get("run") or r.get("ran")]
    parts = []
    if work:
        total = sum(r["wall_s"] for r in work)
        workers = sorted({int(r.get("workers", 1)) for r in work})
        per = "/".join(map(str, workers)) + (" worker" if workers == [1] else " workers")
        n = sum(int(r.get("run", 0)) for r in work)
        what = f"{n} episodes" if study.kind == "sweep" else "the command"
        times = "1 report run" if len(work) == 1 else f"{len(work)} report runs"
        parts.append(f"Wall time: {_s(total)} for {what} ({times}, {per})")
    elif stat and not (stat.get("run") or stat.get("ran")):
        parts.append("Wall time: not recorded for the runs that made its outputs")
    if stat:
        if "episodes" in stat:
            now = f"this report ran {stat['run']} of its {stat['episodes']} episodes"
        else:
            now = "this report ran it" if stat.get("ran") else "this report resumed it"
        parts.append(f"{now} in {_s(stat['wall_s'])}")
    if not parts:
        return "Wall time: not recorded."
    if not parts[0].startswith("Wall time"):
        parts[0] = "Wall time: " + parts[0]
    return "; ".join(parts) + "."


def study_block(
    study: Study,
    out: str | Path,
    quick: bool,
    ran: bool,
    stat: dict[str, Any] | None = None,
    earlier: bool = False,
) -> str:
    """One study's section: title, command, table and machine line. ``earlier``: the study
    was not run by this report but its folder holds the finished outputs of its command
    (rendered, and said so)."""
    from footstep_opt.experiments.report_kinds import BODIES

    lines = [f"### {study.title}", "", f"Command: `{study.command(out)}`", ""]
    if not ran and not earlier:
        why = "not in the `--quick` subset" if quick else "not selected"
        lines += [f"Not run by this report ({why}).", ""]
        return "\n".join(lines)
    if earlier:
        why = "not in the `--quick` subset" if quick else "not selected"
        lines += [
            f"Not run by this report ({why}); the table is the folder's earlier run of "
            "this command.",
            "",
        ]
    elif quick:
        lines += [f"Figures from the `--quick` subset: `{study.command(out, quick=True)}`", ""]
    lines += [_wall_line(study, out, quick and not earlier, stat if ran else None), ""]
    d = Path(out) / study.name
    body = _sweep_body if study.kind == "sweep" else BODIES[study.kind]
    lines += body(study, d)
    return "\n".join(lines)


def render(
    studies: list[Study],
    ran: set[str],
    out: str | Path,
    quick: bool,
    command: str,
    wall_s: float | None = None,
    stats: dict[str, dict[str, Any]] | None = None,
    earlier: set[str] | None = None,
) -> str:
    """The Markdown of ``studies`` (those in ``ran`` with their tables, and those in
    ``earlier``, not run but finished in the folder, too); ``stats``: :func:`run_report`'s,
    for the episode counts of the header and each study's wall time."""
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    head = f"Generated by `{command}` ({when}"
    if wall_s is not None:
        head += f", wall time {wall_s:.0f} s"
    stats = stats or {}
    mine = [v for k, v in stats.items() if any(s.name == k for s in studies)]
    sweeps = [v for v in mine if "episodes" in v]
    if sweeps:
        n, r = sum(v["episodes"] for v in sweeps), sum(v["run"] for v in sweeps)
        head += f"; {r} of these {n} episodes run by it, the rest resumed from the folder"
    head += ")."
    head += (
        " Completed is k/K episodes with the Wilson 95% interval; RMSE over the stones "
        "reached, of the completed episodes; IQR the interquartile range of their RMSEs; "
        "solve times per planner call (median of the episodes' medians, 99th percentile of "
        "their p99s)."
    )
    earlier = earlier or set()
    blocks = [head, ""] + [
        study_block(s, out, quick, s.name in ran, stats.get(s.name), s.name in earlier - ran)
        for s in studies
    ]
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
