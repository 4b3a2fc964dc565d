"""Entry points of installed distributions: the one loop that reads a group of them."""

from __future__ import annotations

import importlib.metadata
import warnings
from collections.abc import Callable


def read_group(group: str, add: Callable[[str, str], None]) -> list[str]:
    """Call ``add(name, "module:attribute")`` for each entry point of ``group``.

    An entry point whose value names no attribute, or that ``add`` refuses with a
    ``ValueError`` (a bad or taken name), is skipped with a warning that names it.

    Returns
    -------
    list of str
        The names added.
    """
    added = []
    for ep in importlib.metadata.entry_points(group=group):
        try:
            if not ep.attr:
                raise ValueError(f"value {ep.value!r} is not 'module:attribute'")
            add(ep.name, f"{ep.module}:{ep.attr}")
        except ValueError as exc:
            warnings.warn(f"entry point {ep.name!r} of {group}: {exc}", stacklevel=3)
            continue
        added.append(ep.name)
    return added
