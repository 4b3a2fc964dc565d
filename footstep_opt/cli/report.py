"""Sub-commands of the results pages: ``report`` (run a study list, write its tables) and
``compare-runs`` (do two report or sweep folders agree?)."""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import sys
import time
from contextlib import redirect_stdout
from pathlib import Path
from typing import TYPE_CHECKING, Any

from footstep_opt.cli.episodes import register as register_episodes
from footstep_opt.cli.episodes import sweep_specs
from footstep_opt.cli.errors import UserError
from footstep_opt.cli.options import episode_from, err

if TYPE_CHECKING:
    from footstep_opt.experiments.report import Study


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``report`` and ``compare-runs`` to the ``footstep-opt`` parser."""
    p = sub.add_parser(
        "report",
        help="run or resume a study list (sweeps, bench, certify, viability) and write its "
        "results tables",
    )
    p.add_argument(
        "--studies", default=None, help="study list TOML (default: the shipped studies.toml)"
    )
    p.add_argument(
        "--quick", action="store_true", help="only the quick studies, with their quick_ keys"
    )
    p.add_argument("--only", default=None, help="comma list of study names, run in that order")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument(
        "--write-docs",
        action="store_true",
        help="also rewrite the generated sections of docs/results.md and README.md",
    )
    p.add_argument(
        "--root", default=".", help="where docs/results.md and README.md are (--write-docs)"
    )
    p.add_argument("--out", required=True, help="one folder per study: OUT/NAME")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser(
        "compare-runs",
        help="compare two report or sweep folders group by group (exit 1 when they differ)",
    )
    p.add_argument("dir_a", metavar="DIR_A", help="report or sweep folder")
    p.add_argument("dir_b", metavar="DIR_B", help="report or sweep folder")
    p.add_argument("--out", default=None, help="also write the Markdown table to this file")
    p.set_defaults(func=cmd_compare_runs)


class _SweepParser(argparse.ArgumentParser):
    """The sweep command's parser, with the command line's one-line errors."""

    def error(self, message: str):  # type: ignore[override]
        raise UserError(f"{self.prog}: {message}")


def sweep_parser() -> argparse.ArgumentParser:
    """A parser of the episode commands (``footstep-opt sweep ...`` among them)."""
    parser = _SweepParser(prog="footstep-opt")
    register_episodes(parser.add_subparsers(dest="command", required=True))
    return parser


def command_parser() -> argparse.ArgumentParser:
    """A parser of the commands a study can be (``sweep``, ``viability``, ``bench``,
    ``certify``, ``recover``, with their groups' other commands), with the command line's
    one-line errors."""
    from footstep_opt.cli.certify import register as register_certify
    from footstep_opt.cli.recover import register as register_recover
    from footstep_opt.cli.solvers import register as register_solvers

    parser = _SweepParser(prog="footstep-opt")
    sub = parser.add_subparsers(dest="command", required=True)
    for register in (register_episodes, register_solvers, register_certify, register_recover):
        register(sub)
    return parser


def command_flags(kind: str) -> dict[str, bool]:
    """``footstep-opt <kind>``'s options: ``{option: is a flag (takes no value)}``."""
    parser = command_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {o: a.nargs == 0 for a in sub.choices[kind]._actions for o in a.option_strings}


def sweep_flags() -> dict[str, bool]:
    """``footstep-opt sweep``'s options: ``{option: is a flag (takes no value)}``."""
    return command_flags("sweep")


def parse_command(study: Study, out: str | Path, quick: bool, workers: int | None = None):
    """The parsed ``footstep-opt <command>`` arguments of ``study`` (a :class:`StudyError`
    when the command refuses them); ``workers`` is passed on to the commands that take it."""
    from footstep_opt.experiments.report import KINDS, StudyError

    argv = study.argv(out, quick, flags=command_flags(study.kind))
    if workers is not None and "workers" in KINDS[study.kind].runner:
        argv += ["--workers", str(study.workers(workers))]
    try:
        return command_parser().parse_args([study.kind, *argv])
    except UserError as exc:
        raise StudyError(f"{study.source}: study {study.name}: {exc}") from None


def parse_sweep(study: Study, out: str | Path, quick: bool, workers: int | None = None):
    """The parsed ``footstep-opt sweep`` arguments of a sweep study (:func:`parse_command`)."""
    return parse_command(study, out, quick, workers)


def dry_run(study: Study, out: str | Path, quick: bool = False) -> list:
    """The checked work of ``study``, built but not run: a sweep's episodes, a viability's
    seeds, a bench's or certify's parsed arguments (one item); a :class:`StudyError` when
    the command would refuse them."""
    from footstep_opt.cli.certify import check_certify
    from footstep_opt.cli.episodes import viability_seeds
    from footstep_opt.cli.solvers import check_bench
    from footstep_opt.experiments.report import StudyError

    args = parse_command(study, out, quick)
    try:
        if study.kind == "bench":
            check_bench(args)
            return [args]
        if study.kind == "certify":
            check_certify(args)
            return [args]
        if study.kind == "viability":
            return viability_seeds(args)
        if study.kind == "recover":
            return [args]  # its sweep study runs before it
        specs = sweep_specs(args)
        models: dict = {}
        return [episode_from(x, models) for x in specs]
    except UserError as exc:
        raise StudyError(f"{study.source}: study {study.name}: {exc}") from None


def _recorded(study: Study, out: str | Path, quick: bool) -> bool:
    """Has a bench, certify or viability study's folder the finished output of this very
    command (its ``study.json`` and the command's output file)?"""
    from footstep_opt.experiments.report import KINDS, STUDY_FILE, same_command

    d = Path(out) / study.name
    try:
        rec = json.loads((d / STUDY_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return False
    same = same_command(str(rec.get("command", "")), study.command(out, quick))
    done = d / KINDS[study.kind].output
    if study.kind == "recover" and same and done.exists():
        # judged again when its sweep has other episodes than those judged
        from footstep_opt.experiments.sweep import read_rows

        src = Path(out) / str(study.options.get("from")) / "episodes.csv"
        with done.open(newline="", encoding="utf-8") as fh:
            judged = sum(1 for _ in csv.DictReader(fh))
        return not src.exists() or len(read_rows(src)) == judged
    return same and done.exists()


def folder_complete(study: Study, out: str | Path) -> bool:
    """Does ``OUT/<name>`` hold the finished outputs of the study's full command (every
    episode of a sweep without an error, the aggregate of exactly those; the recorded
    command of another kind)? Such a study is rendered though not selected."""
    from footstep_opt.experiments.sweep import _row_key, read_rows

    d = Path(out) / study.name
    if study.kind != "sweep":
        return _recorded(study, out, quick=False)
    if not (d / "aggregate.json").exists():
        return False
    try:
        keys = {x.key() for x in sweep_specs(parse_command(study, out, quick=False))}
        doc = json.loads((d / "aggregate.json").read_text())
    except (UserError, json.JSONDecodeError, OSError):
        return False
    done = {_row_key(r) for r in read_rows(d / "episodes.csv") if not r.get("error")}
    return keys <= done and sum(g["episodes"] for g in doc["groups"]) == len(keys)


def run_study(study: Study, out: str | Path, quick: bool, workers: int) -> dict[str, Any]:
    """Run or resume ``study`` (its command in this process, the command's output on
    stderr). A sweep resumes episode by episode and returns ``OUT/<name>/aggregate.json``;
    another kind runs again only when its folder lacks the finished output of this command
    (:data:`~footstep_opt.experiments.report.STUDY_FILE`), and returns ``{"ran": bool}``."""
    from footstep_opt.experiments.report import StudyError

    d = Path(out) / study.name
    if study.kind != "sweep" and _recorded(study, out, quick):
        print(f"{study.name}: finished in {d} (the same command), not run again", file=sys.stderr)
        return {"ran": False}
    args = parse_command(study, out, quick, workers)
    with redirect_stdout(sys.stderr):
        rc = args.func(args)
    if rc:
        raise StudyError(f"study {study.name}: the {study.kind} exited with status {rc}")
    if study.kind == "sweep":
        return json.loads((d / "aggregate.json").read_text())
    return {"ran": True}


def record_run(study: Study, out: str | Path, quick: bool, stat: dict[str, Any]) -> None:
    """Add this report's run of ``study`` (``stat``: its :func:`run_report` figures) to
    ``OUT/<name>/study.json``: the command and every report run of it (a changed command
    starts the list anew), so that a resumed study's section still tells how long its
    outputs took to make."""
    from footstep_opt.episode import write_atomic
    from footstep_opt.experiments.report import STUDY_FILE, same_command

    path = Path(out) / study.name / STUDY_FILE
    command = study.command(out, quick)
    try:
        rec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        rec = {}
    if not same_command(str(rec.get("command", "")), command):
        rec = {"command": command, "runs": []}
    rec["command"] = command  # the same but for --out: the folder's current path
    when = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    rec["runs"].append({"finished": when, **stat})
    write_atomic(path, json.dumps(rec, indent=2) + "\n")


def run_report(
    studies: list[Study], out: str | Path, quick: bool, workers: int, log=None
) -> dict[str, dict[str, Any]]:
    """Check every study's command, then run each (progress on ``log``, default stderr);
    returns per study ``wall_s`` and ``workers``, for a sweep ``episodes`` and ``run`` (the
    episodes this call ran, not resumed from the folder), for another kind ``ran``."""
    from footstep_opt.experiments.report import KINDS
    from footstep_opt.experiments.sweep import _row_key, read_rows

    log = log or sys.stderr
    for s in studies:  # every selected study is checked before anything runs
        dry_run(s, out, quick)
    stats: dict[str, dict[str, Any]] = {}
    for i, s in enumerate(studies, 1):
        print(f"[{i}/{len(studies)}] {s.name}: {s.command(out, quick)}", file=log, flush=True)
        csv_path = Path(out) / s.name / "episodes.csv"
        done = {_row_key(r) for r in read_rows(csv_path) if not r.get("error")}
        t0 = time.perf_counter()
        doc = run_study(s, out, quick, workers)
        w = s.workers(workers) if "workers" in KINDS[s.kind].runner else 1
        stat: dict[str, Any] = {"workers": w}
        if s.kind == "sweep":
            n = sum(g["episodes"] for g in doc["groups"])
            # the sweep runs exactly its episodes not done before (errored ones again)
            keys = {x.key() for x in sweep_specs(parse_command(s, out, quick))}
            ran = len(keys - done)
            stat |= {"episodes": n, "run": ran}
            what = f"{n} episodes ({ran} run, the rest resumed), {len(doc['groups'])} groups"
        else:
            stat["ran"] = doc["ran"]
            what = "run" if doc["ran"] else "resumed"
        stat["wall_s"] = time.perf_counter() - t0
        stats[s.name] = stat
        record_run(s, out, quick, stat)
        print(
            f"[{i}/{len(studies)}] {s.name}: {what}, {stat['wall_s']:.1f} s", file=log, flush=True
        )
    return stats


def _report_command(args: argparse.Namespace) -> str:
    parts = ["footstep-opt", "report"]
    if args.studies:
        parts += ["--studies", args.studies]
    if args.quick:
        parts.append("--quick")
    if args.only:
        parts += ["--only", args.only]
    parts += ["--workers", str(args.workers), "--out", args.out]
    if args.write_docs:
        parts.append("--write-docs")
    return " ".join(map(shlex.quote, parts))


def cmd_report(args: argparse.Namespace) -> int:
    from footstep_opt.episode import write_atomic
    from footstep_opt.experiments.report import (
        StudyError,
        load_studies,
        render,
        select,
        write_docs,
    )

    if args.workers < 1:
        raise err("--workers: must be at least 1")
    t0 = time.perf_counter()
    try:
        studies = load_studies(args.studies)
        chosen = select(studies, args.only, args.quick)
        if args.write_docs:  # the markers are there before hours of episodes
            write_docs(args.root, dry=True)
        stats = run_report(chosen, args.out, args.quick, args.workers)
    except StudyError as exc:
        raise err(str(exc)) from None
    wall = time.perf_counter() - t0
    ran = {s.name for s in chosen}
    earlier = {s.name for s in studies if s.name not in ran and folder_complete(s, args.out)}
    command = _report_command(args)
    results = render(studies, ran, args.out, args.quick, command, wall, stats, earlier)
    top = [s for s in studies if s.headline]
    headline = render(top, ran, args.out, args.quick, command, wall, stats, earlier)
    out = Path(args.out)
    write_atomic(out / "results.md", results)
    write_atomic(out / "headline.md", headline)
    written = [out / "results.md", out / "headline.md"]
    if args.write_docs:
        try:
            written += write_docs(args.root, results, headline)
        except StudyError as exc:
            raise err(str(exc)) from None
    print(results)
    print(f"report: {len(chosen)} studies in {wall:.1f} s", file=sys.stderr)
    print("-> " + ", ".join(map(str, written)))
    return 0


def cmd_compare_runs(args: argparse.Namespace) -> int:
    from footstep_opt.episode import write_atomic
    from footstep_opt.experiments.compare_runs import CompareError, compare

    try:
        ok, text = compare(args.dir_a, args.dir_b)
    except CompareError as exc:
        raise err(str(exc)) from None
    if args.out:
        write_atomic(args.out, text)
    print(text, end="")
    return 0 if ok else 1
