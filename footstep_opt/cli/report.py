"""Sub-commands of the results pages: ``report`` (run a study list, write its tables) and
``compare-runs`` (do two report or sweep folders agree?)."""

from __future__ import annotations

import argparse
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
        "report", help="run or resume a study list as sweeps and write its results tables"
    )
    p.add_argument(
        "--studies", default=None, help="study list TOML (default: the shipped studies.toml)"
    )
    p.add_argument(
        "--quick", action="store_true", help="only the quick studies, with their quick_ keys"
    )
    p.add_argument("--only", default=None, help="comma list of study names")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument(
        "--write-docs",
        action="store_true",
        help="also rewrite the generated sections of docs/results.md and README.md",
    )
    p.add_argument(
        "--root", default=".", help="where docs/results.md and README.md are (--write-docs)"
    )
    p.add_argument("--out", required=True, help="one sweep folder per study: OUT/NAME")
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


def sweep_flags() -> dict[str, bool]:
    """``footstep-opt sweep``'s options: ``{option: is a flag (takes no value)}``."""
    sub = next(a for a in sweep_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {o: a.nargs == 0 for a in sub.choices["sweep"]._actions for o in a.option_strings}


def parse_sweep(study: Study, out: str | Path, quick: bool, workers: int | None = None):
    """The parsed ``footstep-opt sweep`` arguments of ``study`` (a :class:`StudyError` when
    the sweep command refuses them)."""
    from footstep_opt.experiments.report import StudyError

    argv = study.argv(out, quick, flags=sweep_flags())
    if workers is not None:
        argv += ["--workers", str(workers)]
    try:
        return sweep_parser().parse_args(["sweep", *argv])
    except UserError as exc:
        raise StudyError(f"{study.source}: study {study.name}: {exc}") from None


def dry_run(study: Study, out: str | Path, quick: bool = False) -> list:
    """The checked episodes of ``study``'s sweep, built but not run."""
    from footstep_opt.experiments.report import StudyError

    args = parse_sweep(study, out, quick)
    try:
        specs = sweep_specs(args)
        models: dict = {}
        return [episode_from(x, models) for x in specs]
    except UserError as exc:
        raise StudyError(f"{study.source}: study {study.name}: {exc}") from None


def run_study(study: Study, out: str | Path, quick: bool, workers: int) -> dict[str, Any]:
    """Run or resume ``study``'s sweep (the sweep command in this process, its output on
    stderr); returns ``OUT/<name>/aggregate.json``."""
    from footstep_opt.experiments.report import StudyError

    args = parse_sweep(study, out, quick, workers)
    with redirect_stdout(sys.stderr):
        rc = args.func(args)
    if rc:
        raise StudyError(f"study {study.name}: the sweep exited with status {rc}")
    return json.loads((Path(out) / study.name / "aggregate.json").read_text())


def run_report(
    studies: list[Study], out: str | Path, quick: bool, workers: int, log=None
) -> dict[str, dict[str, Any]]:
    """Check every study's sweep, then run each (progress on ``log``, default stderr);
    returns per study ``wall_s``, ``episodes`` and ``run`` (the episodes this call ran, not
    resumed from the folder)."""
    from footstep_opt.experiments.sweep import read_rows

    log = log or sys.stderr
    for s in studies:  # every selected study is checked before anything runs
        dry_run(s, out, quick)
    stats: dict[str, dict[str, Any]] = {}
    for i, s in enumerate(studies, 1):
        print(f"[{i}/{len(studies)}] {s.name}: {s.command(out, quick)}", file=log, flush=True)
        csv_path = Path(out) / s.name / "episodes.csv"
        before = len(read_rows(csv_path))
        t0 = time.perf_counter()
        doc = run_study(s, out, quick, workers)
        n = sum(g["episodes"] for g in doc["groups"])
        ran = len(read_rows(csv_path)) - before
        stats[s.name] = {"wall_s": time.perf_counter() - t0, "episodes": n, "run": ran}
        print(
            f"[{i}/{len(studies)}] {s.name}: {n} episodes ({ran} run, the rest resumed), "
            f"{len(doc['groups'])} groups, {stats[s.name]['wall_s']:.1f} s",
            file=log,
            flush=True,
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
    command = _report_command(args)
    results = render(studies, ran, args.out, args.quick, command, wall, stats)
    top = [s for s in studies if s.headline]
    headline = render(top, ran, args.out, args.quick, command, wall, stats)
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
