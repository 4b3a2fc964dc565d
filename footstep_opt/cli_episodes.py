"""Sub-commands that run closed-loop episodes (``run``, ``sweep``, ``viability``)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the episode sub-commands to the ``footstep-opt`` parser."""
