"""The ``footstep-opt`` command line (its contracts are documented in docs/cli.md and
docs/outputs.md).

One module per group of sub-commands, each with a ``register(sub)``:
:mod:`~footstep_opt.cli.solvers` (``solve``, ``bench``), :mod:`~footstep_opt.cli.episodes`
(``run``, ``sweep``, ``viability``, ``plot``), :mod:`~footstep_opt.cli.studies`
(``compare``, ``paper``), :mod:`~footstep_opt.cli.calibrate` (``calibrate``),
:mod:`~footstep_opt.cli.certify` (``certify``), :mod:`~footstep_opt.cli.tune` (``tune``),
:mod:`~footstep_opt.cli.report` (``report``, ``compare-runs``),
:mod:`~footstep_opt.cli.recover` (``recover``);
shared episode options in :mod:`~footstep_opt.cli.options`.

Every user error (bad instance, bad profile, bad option) prints one line ``error: ...``
on stderr and exits with status 2; nothing raises a traceback at the user.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading

from footstep_opt.cli import (
    calibrate,
    certify,
    episodes,
    recover,
    report,
    solvers,
    studies,
    tune,
)
from footstep_opt.cli.errors import UserError
from footstep_opt.cli.options import check_sizes
from footstep_opt.cli.outdir import check_outputs
from footstep_opt.instance import InstanceError
from footstep_opt.terrain import ProfileError

__all__ = ["UserError", "build_parser", "main"]

#: The groups of sub-commands, in the order ``--help`` lists them.
COMMAND_GROUPS = (solvers, certify, episodes, recover, studies, report, calibrate, tune)


class _Parser(argparse.ArgumentParser):
    """argparse with the project's error format: one line ``error: <where>: <what>``
    (argparse's own prints the usage and ``prog: error: ...`` on two lines)."""

    def error(self, message: str):  # type: ignore[override]
        raise UserError(f"{self.prog}: {message}")


def check_values(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Every single-value option holds one value: argparse reads ``--opt=--`` as an empty
    list, never converted by the option's type."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for a in sub.choices[args.command]._actions:
        if a.option_strings and a.nargs is None and isinstance(getattr(args, a.dest, None), list):
            raise UserError(f"{a.option_strings[-1]}: expected one value, got none")


MUJOCO_COMMANDS = ("calibrate", "tune")
"""Commands that always run the MuJoCo loop (the others do with ``--sim mujoco``)."""


def check_mujoco(args: argparse.Namespace) -> None:
    """A command that runs the MuJoCo loop needs ``mujoco`` to import: a bad ``MUJOCO_GL``
    (or a missing GL library) is one error line before any work."""
    if getattr(args, "sim", None) != "mujoco" and args.command not in MUJOCO_COMMANDS:
        return
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure is the same user error
        gl = os.environ.get("MUJOCO_GL")
        where = f"MUJOCO_GL={gl}" if gl is not None else "mujoco"
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(
            f"{where}: mujoco cannot start ({msg}); unset MUJOCO_GL, or set it to egl or "
            "osmesa for rendering without a display"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    """The ``footstep-opt`` argument parser with every sub-command."""
    from footstep_opt import __version__
    from footstep_opt.cli.helptext import DefaultsFormatter, document

    parser = _Parser(
        prog="footstep-opt",
        description="N-step ALIP/DCM foot placement MPC with adaptive step duration. "
        "Exit status: 0 done, 1 done with failures to look at (a sweep whose episodes "
        "raised, compare-runs finding differences), 2 a user error (one line on stderr, "
        "nothing computed), 130 interrupted.",
        formatter_class=DefaultsFormatter,
    )
    parser.add_argument(
        "--version", action="version", version=f"footstep-opt {__version__}",
        help="print the package version and exit",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True)
    for group in COMMAND_GROUPS:
        group.register(sub)
    for name, sp in sub.choices.items():
        document(name, sp)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``footstep-opt`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        check_values(parser, args)
        check_sizes(args)
        check_mujoco(args)
        check_outputs(args)  # before any work: nothing computed is then lost
        return int(args.func(args) or 0)
    except (UserError, InstanceError, ProfileError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        import signal

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command is ending anyway
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
