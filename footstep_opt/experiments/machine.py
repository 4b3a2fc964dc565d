"""The machine line of a study's table: the CPU, BLAS kernel and versions of a provenance
record (:func:`footstep_opt.provenance.provenance`) and the commit(s) of the code that ran
the episodes or the command (:func:`machine_lines`)."""

from __future__ import annotations

import json
from collections import Counter
from typing import Any


def _machine(prov: dict[str, Any]) -> str:
    b = prov.get("blas") or {}
    kernel = b.get("architecture") or "unknown"
    env = b.get("openblas_coretype")
    blas = f"{b.get('library') or 'BLAS ?'} {b.get('version') or ''}".strip()
    return blas + f", core type {kernel}" + (f" (OPENBLAS_CORETYPE={env})" if env else "")


def code_label(prov: dict[str, Any]) -> str:
    """``footstep_opt <version> at <commit>`` (``(modified)`` when the checkout differed
    from the commit) of a provenance record."""
    commit = prov.get("git_commit")
    code = f"footstep_opt {prov.get('footstep_opt')}"
    if commit:
        code += f" at {commit[:10]}" + (" (modified)" if prov.get("git_dirty") else "")
    else:
        code += " (no git commit recorded)"
    return code


def machine_line(prov: dict[str, Any] | None, code: str | None = None) -> str:
    """The machine and stack of a provenance record, on one line; ``code`` replaces the
    record's own code label (:func:`code_label`)."""
    if not prov:
        return "Machine: unknown (no provenance)"
    pk = prov.get("packages") or {}
    libs = ", ".join(f"{n} {v}" for n, v in pk.items() if v)
    return (
        f"Machine: {prov.get('cpu_model') or 'CPU unknown'}; {_machine(prov)}; "
        f"{code or code_label(prov)}; Python {prov.get('python')}; {libs}"
    )


def _machine_key(prov: dict[str, Any]) -> str:
    keep = {k: v for k, v in prov.items() if k not in ("footstep_opt", "git_commit", "git_dirty")}
    return json.dumps(keep, sort_keys=True)


def machine_lines(
    provs: list[dict[str, Any] | None],
    fallback: dict[str, Any] | None = None,
    unit: str = "episodes",
) -> list[str]:
    """The machine lines of outputs run by the processes of ``provs`` (one record per
    episode; None for an episode whose row has none). The code part names the commit(s)
    that ran them, with the count of each when they differ; one line per distinct machine
    and stack. ``fallback``: the record of the process that aggregated them, for the
    machine when no episode has one."""
    known = [p for p in provs if p]
    missing = len(provs) - len(known)
    if not known:
        if fallback is None:
            return ["Machine: unknown (no provenance)"]
        code = (
            f"the code that ran the {len(provs)} {unit} is not recorded (written before "
            f"the outputs recorded it; aggregated by {code_label(fallback)})"
        )
        return [machine_line(fallback, code)]
    machines: dict[str, list[dict[str, Any]]] = {}
    for p in known:
        machines.setdefault(_machine_key(p), []).append(p)
    lines = []
    for group in machines.values():
        codes = Counter(code_label(p) for p in group)
        if len(codes) == 1 and len(machines) == 1 and not missing:
            code = next(iter(codes))
        else:
            code = f"{unit} run by " + ", ".join(f"{c} ({n})" for c, n in codes.items())
            if missing and group is next(iter(machines.values())):
                code += f", {missing} by code not recorded (run before the outputs recorded it)"
        line = machine_line(group[0], code)
        if len(machines) > 1:
            line = line.replace("Machine:", f"Machine of {len(group)} {unit}:", 1)
        lines.append(line)
    return lines
