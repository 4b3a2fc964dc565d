"""Sub-commands of the results pages: ``report`` (run a study list, write its tables) and
``compare-runs`` (do two report or sweep folders agree?)."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from footstep_opt.cli.options import err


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
        run_report,
        select,
        write_docs,
    )

    if args.workers < 1:
        raise err("--workers: must be at least 1")
    t0 = time.perf_counter()
    try:
        studies = load_studies(args.studies)
        chosen = select(studies, args.only, args.quick)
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
