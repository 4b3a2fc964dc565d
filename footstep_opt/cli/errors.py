"""The command line's error type: one line ``error: ...`` on stderr, exit status 2."""

from __future__ import annotations


class UserError(Exception):
    """An error in what the user asked for; printed as one line, never as a traceback."""
