"""The tables of the studies that are no sweep: ``bench``, ``certify`` and ``viability``
(:data:`BODIES`, each rendered from the files its command writes, docs/outputs.md), and
the agreement of a sweep's perturbed trials with trial 0 (:func:`trials_table`).

Each body is a list of Markdown lines: a sentence of what was run, the table(s) and the
machine line of the provenance the command's output records
(:func:`~footstep_opt.experiments.report.machine_lines`).
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.episode import read_bool
from footstep_opt.experiments.machine import machine_lines

Study = Any
"""A :class:`footstep_opt.experiments.report.Study` (not imported: that module imports this
one)."""


def _g(v: float | None, fmt: str = "{:.3g}") -> str:
    return "-" if v is None else fmt.format(v)


def _machine(doc: dict[str, Any], unit: str) -> list[str]:
    return machine_lines([doc.get("provenance")], unit=unit)


def _read_csv(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------------------
# bench
# ---------------------------------------------------------------------------------------


def bench_tables(doc: dict[str, Any]) -> list[str]:
    """The backend table of a ``bench.json`` document and, when it has one, its median solve
    time against the horizon N."""
    lines = [
        f"{doc['instances']} random instances (seed {doc['seed']}), N = {doc['horizon']}, "
        f"z bounds {doc['z_bounds']}, every backend cold, each solve the faster of two.",
        "",
        "| backend | median (ms) | p99 (ms) | x faster than IPOPT | solved | "
        "cost within 1e-4 of IPOPT | cost gap max | lower bound excess max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, e in doc["backends"].items():
        lb = (e.get("lower_bound_excess_vs_ipopt") or {}).get("max")
        lines.append(
            f"| `{name}` | {_g(e['median_ms'])} | {_g(e['p99_ms'])} | "
            f"{_g(e['speedup_vs_ipopt'])} | {e['solved']:.2f} | "
            f"{_g(e.get('gap_below_1e-4'), '{:.2f}')} | "
            f"{_g(e['cost_gap_vs_ipopt']['max'], '{:.1e}')} | {_g(lb, '{:.1e}')} |"
        )
    table = doc.get("scaling_median_ms")
    if table:
        ns = list(table)
        names = list(dict.fromkeys(n for col in table.values() for n in col))
        lines += [
            "",
            "Median solve time (ms) against the horizon N:",
            "",
            "| backend | " + " | ".join(f"N = {n}" for n in ns) + " |",
            "|---|" + "---|" * len(ns),
        ]
        for name in names:
            cells = [_g(table[n].get(name)) for n in ns]
            lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return lines


def bench_body(study: Study, d: Path) -> list[str]:
    """A bench study's section body (``d/bench.json``)."""
    doc = json.loads((d / "bench.json").read_text())
    return [*bench_tables(doc), "", *_machine(doc, "benchmark"), ""]


# ---------------------------------------------------------------------------------------
# certify
# ---------------------------------------------------------------------------------------


def _certify_counts(doc: dict[str, Any], rows: list[dict[str, str]]) -> str:
    n = doc["instances"]
    if rows:
        feasible = sum(r.get("bnb_status") == "optimal" for r in rows)
        cert = sum(bool(read_bool(r.get("certified"))) for r in rows)
        return f"finds a feasible point on {feasible}, certifies {cert} of them"
    return f"certifies {doc['global']['certified']:.3f} of those with a feasible point (of {n})"


def certify_tables(doc: dict[str, Any], rows: list[dict[str, str]]) -> list[str]:
    """The tables of a ``certify.json`` document (``rows``: its ``instances.csv``, for the
    counts)."""
    g = doc["global"]
    src = doc.get("source") or f"{doc['instances']} random instances (seed {doc['seed']})"
    lines = [
        f"{src}: {doc['instances']} instances, N = {doc['horizon']}, z bounds "
        f"{doc['z_bounds']}, stones {doc['stones']}. `bnb` (limit {doc['bnb_time_limit_s']:g} s "
        f"per instance) {_certify_counts(doc, rows)} and proves {doc['infeasible']} infeasible; "
        f"its time median {g['median_ms']:.3g} ms, p99 {g['p99_ms']:.3g} ms, nodes median "
        f"{g['nodes_median']:g}, gap max {_g(g['gap_max'], '{:.1e}')}.",
        "",
        "| local backend | global (within 1e-6) on the certified | not global | worst gap | "
        "failed | median (ms) |",
        "|---|---|---|---|---|---|",
    ]
    for name, e in doc["local"].items():
        glob = round(e["global_fraction"] * e["compared"])
        lines.append(
            f"| `{name}` | {glob}/{e['compared']} | {e['not_global']} | "
            f"{_g(e['worst_gap'], '{:.1e}')} | {e['failed']} | {_g(e['median_ms'])} |"
        )
    if doc.get("relaxations"):
        lines += [
            "",
            "| relaxation | lower bound / global optimum, median | min | above the optimum | "
            "median (ms) |",
            "|---|---|---|---|---|",
        ]
        for name, e in doc["relaxations"].items():
            lines.append(
                f"| `{name}` | {_g(e['lb_ratio_median'], '{:.4f}')} | "
                f"{_g(e['lb_ratio_min'], '{:.4f}')} | {e['lb_above_global']} | "
                f"{_g(e['median_ms'])} |"
            )
    s = doc.get("scip")
    if s:
        lines += [
            "",
            f"SCIP on the first {s['instances']} instance(s) (limit {s['time_limit_s']:g} s): "
            f"solved {s['solved']}, time median {s['median_ms']:.0f} ms, gap median "
            f"{_g(s['gap_median'], '{:.2g}')} (`bnb` median {s['bnb_median_ms_same_instances']:.3g}"
            f" ms on them). Instances where `bnb`'s optimum is above SCIP's point: "
            f"{s['bnb_above_scip']}; where SCIP's bound is above `bnb`'s optimum: "
            f"{s['scip_bound_above_bnb']}; where SCIP's point is lower only by violating a z "
            f"bound: {s['scip_lower_by_z_violation']}.",
        ]
    return lines


def certify_body(study: Study, d: Path) -> list[str]:
    """A certify study's section body (``d/certify.json``, ``d/instances.csv``)."""
    doc = json.loads((d / "certify.json").read_text())
    rows = _read_csv(d / "instances.csv")
    return [*certify_tables(doc, rows), "", *_machine(doc, "certification"), ""]


# ---------------------------------------------------------------------------------------
# viability
# ---------------------------------------------------------------------------------------


def viability_table(profile: str, rows: list[dict[str, str]]) -> list[str]:
    """The one-row table of a ``viability.csv``."""
    n = len(rows)

    def count(col: str) -> int:
        return sum(bool(read_bool(r.get(col))) for r in rows)

    rmse = [float(r["rmse_m"]) for r in rows if r.get("rmse_m")]
    solve = [float(r["solve_s"]) for r in rows if r.get("solve_s")]
    seeds = [int(r["seed"]) for r in rows if r.get("seed")]
    span = f"{min(seeds)}-{max(seeds)}" if seeds else "-"
    statuses = sorted({r.get("status", "") for r in rows} - {"viable"})
    return [
        "| profile | seeds | viable | viable, strict bounds | certified | RMSE median (m) | "
        "solve median (ms) | other verdicts |",
        "|---|---|---|---|---|---|---|---|",
        f"| {profile} | {span} | {count('viable')}/{n} | {count('viable_strict')}/{n} | "
        f"{count('certified')}/{n} | {_g(float(np.median(rmse)) if rmse else None, '{:.2g}')} | "
        f"{_g(1e3 * float(np.median(solve)) if solve else None)} | "
        + (", ".join(statuses) or "none")
        + " |",
    ]


def field_viability_table(profile: str, rows: list[dict[str, str]]) -> list[str]:
    """The one-row table of a stone-field ``viability.csv`` (the field oracle's verdicts)."""
    n = len(rows)
    verdicts = [r.get("verdict", "") for r in rows]
    seeds = [int(r["seed"]) for r in rows if r.get("seed")]
    span = f"{min(seeds)}-{max(seeds)}" if seeds else "-"
    steps = [int(r["steps"]) for r in rows if r.get("steps") and r.get("verdict") == "crossable"]
    solve = [float(r["solve_s"]) for r in rows if r.get("solve_s")]
    blocked = [r["seed"] for r in rows if r.get("verdict") == "not crossable"]
    return [
        "| profile | seeds | crossable | not crossable (certified) | unknown | "
        "steps after the approach, median [min, max] | solve median (s) | not crossable |",
        "|---|---|---|---|---|---|---|---|",
        f"| {profile} | {span} | {verdicts.count('crossable')}/{n} | "
        f"{verdicts.count('not crossable')}/{n} | {verdicts.count('unknown')}/{n} | "
        + (f"{int(np.median(steps))} [{min(steps)}, {max(steps)}]" if steps else "-")
        + f" | {_g(float(np.median(solve)) if solve else None, '{:.2g}')} | "
        + (", ".join(f"seed {s}" for s in blocked) or "none")
        + " |",
    ]


def viability_body(study: Study, d: Path) -> list[str]:
    """A viability study's section body (``d/viability.csv``, ``d/viability.json``)."""
    rows = _read_csv(d / "viability.csv")
    meta = d / "viability.json"
    doc = json.loads(meta.read_text()) if meta.exists() else {}
    profile = doc.get("profile") or str(study.options.get("profile"))
    table = field_viability_table if doc.get("kind") == "field" else viability_table
    return [*table(profile, rows), "", *_machine(doc, "verdicts"), ""]


# ---------------------------------------------------------------------------------------
# recover
# ---------------------------------------------------------------------------------------


def recover_table(doc: dict[str, Any]) -> list[str]:
    """The table of a ``recover.json``: per group the pushed episodes, how many were
    recoverable after every push, certified not, unknown, and the success among the
    recoverable ones with its Wilson 95% interval."""
    lines = [
        "| sim | planner | backend | N | options | pushed | recoverable after every push | "
        "not recoverable (certified) | unknown | completed among recoverable [95% CI] | "
        "lost a recoverable state | oracle contradicted |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in doc.get("groups", []):
        ci = g.get("success_recoverable_ci95")
        rate = (
            f"{g['completed_recoverable']}/{g['recoverable']} [{ci[0]:.2f}, {ci[1]:.2f}]"
            if ci
            else "-"
        )
        lines.append(
            f"| {g['sim']} | {g['planner']} | {g['backend']} | {g['horizon']} | "
            f"{g['options']} | {g['pushed']} | {g['recoverable']} | {g['unrecoverable']} | "
            f"{g['unknown']} | {rate} | {g['lost']} | {g['disagreements']} |"
        )
    return lines


def recover_body(study: Study, d: Path) -> list[str]:
    """A recover study's section body (``d/recover.json``)."""
    doc = json.loads((d / "recover.json").read_text())
    return [*recover_table(doc), "", *_machine(doc, "verdicts"), ""]


BODIES: dict[str, Callable[[Study, Path], list[str]]] = {
    "bench": bench_body,
    "certify": certify_body,
    "viability": viability_body,
    "recover": recover_body,
}
"""The section body of each kind of study but ``sweep``."""


# ---------------------------------------------------------------------------------------
# Trials of a sweep
# ---------------------------------------------------------------------------------------


def _outcome(r: dict[str, str]) -> tuple[bool, int | None]:
    from footstep_opt.experiments.sweep import completed, failure_step

    return completed(r), failure_step(r)


def trial_agreement(rows: list[dict[str, str]]) -> dict[str, dict[str, int]]:
    """Do a sweep's perturbed trials keep the outcome of trial 0? Per label (planner/backend,
    profile, options) over the ``episodes.csv`` ``rows``: ``trials`` (t > 0),
    ``same_outcome``, ``same_step``, ``step_within_1``, ``seeds`` (episodes with trial 0
    and further trials), ``seeds_all_agree``."""
    by: dict[tuple, dict[int, tuple]] = defaultdict(dict)
    from footstep_opt.experiments.episode_table import tidy

    for r in map(tidy, rows):
        if r.get("error"):
            continue
        case = (r.get("L_m"), r.get("W_m"), r.get("seed"))
        label = f"{r['planner']}/{r['backend']} {r.get('profile')} {r.get('options')}"
        by[(label, case)][int(r.get("trial") or 0)] = _outcome(r)
    out: dict[str, dict[str, int]] = {}
    for (label, _), trials in sorted(by.items(), key=str):
        if 0 not in trials or len(trials) < 2:
            continue
        c = out.setdefault(
            label,
            dict.fromkeys(("trials", "same_outcome", "same_step", "step_within_1", "seeds"), 0)
            | {"seeds_all_agree": 0},
        )
        ok0, step0 = trials[0]
        agree_all = True
        for t, (ok, step) in trials.items():
            if t == 0:
                continue
            c["trials"] += 1
            c["same_outcome"] += ok == ok0
            c["same_step"] += step == step0
            near = step == step0 or (
                step is not None and step0 is not None and abs(step - step0) <= 1
            )
            c["step_within_1"] += near
            agree_all &= ok == ok0
        c["seeds"] += 1
        c["seeds_all_agree"] += agree_all
    return out


def trials_table(rows: list[dict[str, str]]) -> str | None:
    """The trial-agreement table of a sweep with perturbed trials (None without any)."""
    res = trial_agreement(rows)
    if not res:
        return None
    lines = [
        "Perturbed trials against trial 0 (the same course and planner, docs/loops.md#trials):",
        "",
        "| planner/backend profile options | episodes | trials t > 0 | trial 0's outcome | "
        "same failing stone | failing stone within one | episodes whose trials all agree |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, c in res.items():
        n = c["trials"]
        lines.append(
            f"| {label} | {c['seeds']} | {n} | {c['same_outcome']}/{n} | {c['same_step']}/{n} | "
            f"{c['step_within_1']}/{n} | {c['seeds_all_agree']}/{c['seeds']} |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# stone fields: success among the crossable fields
# ---------------------------------------------------------------------------------------

FIELD_ORACLE_STUDY = "field_viability"
"""The study whose ``viability.csv`` says which fields can be crossed (its folder sits
beside the sweep's in the report's output folder)."""


def crossable_table(rows: list[dict[str, str]], viability_csv: Path) -> str | None:
    """Per planner group of a sweep on stone fields: the episodes completed among the
    fields the oracle found crossable (Wilson 95% interval), and the not crossable ones
    it completed (which must be 0: the oracle's certificate); None without the oracle's
    file or field rows."""
    from footstep_opt.analysis.figures import wilson_interval
    from footstep_opt.experiments.sweep import GROUP_KEYS

    if not viability_csv.exists():
        return None
    verdict = {r["seed"]: r.get("verdict", "") for r in _read_csv(viability_csv)}
    groups: dict[tuple, list[tuple[str, bool]]] = {}
    for r in rows:
        if r.get("profile") != "field" or str(r.get("seed")) not in verdict:
            continue
        key = tuple(str(r.get(k, "")) for k in GROUP_KEYS)
        groups.setdefault(key, []).append(
            (verdict[str(r["seed"])], bool(read_bool(r.get("completed"))))
        )
    if not groups:
        return None
    lines = [
        "Among the fields the [field oracle](field_oracle.md) found crossable:",
        "",
        "| planner | backend | crossable fields completed | 95% CI | not crossable completed |",
        "|---|---|---|---|---|",
    ]
    for key, eps in groups.items():
        ok = [c for v, c in eps if v == "crossable"]
        bad = [c for v, c in eps if v == "not crossable"]
        lo, hi = wilson_interval(sum(ok), len(ok)) if ok else (0.0, 0.0)
        lines.append(
            f"| {key[0]} | {key[1]} | {sum(ok)}/{len(ok)} | [{lo:.2f}, {hi:.2f}] | "
            f"{sum(bad)}/{len(bad)} |"
        )
    return "\n".join(lines)
