"""Sub-command ``recover``: the reactive recoverability oracle over a run or sweep folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from footstep_opt.cli.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``recover`` to the ``footstep-opt`` parser."""
    p = sub.add_parser(
        "recover",
        help="which pushes left a recoverable state; where failed episodes lost one",
        description=(
            "For each episode of a run folder (footstep-opt run) or sweep folder "
            "(footstep-opt sweep): whether every post-push state admits a crossing plan "
            "(recoverable), and for a failed episode the last planner call whose state "
            "did. Writes OUT/recover.csv and OUT/recover.json. A sweep's episodes are run "
            "again from their specs (their planner calls are not stored)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--from", dest="src", required=True, metavar="DIR", help="run or sweep folder")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (1 .. 64)")
    p.set_defaults(func=cmd_recover)


def cmd_recover(args: argparse.Namespace) -> int:
    from footstep_opt.experiments.recover import RecoverError, format_table, recover

    if not 1 <= args.workers <= 64:
        raise UserError(f"--workers: need 1 .. 64, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file, not a folder")
    try:
        rows = recover(args.src, out, workers=args.workers, progress=sys.stderr.isatty())
    except RecoverError as exc:
        raise UserError(str(exc)) from None
    print(format_table(rows))
    print(f"-> {out / 'recover.csv'}, {out / 'recover.json'}")
    return 0
