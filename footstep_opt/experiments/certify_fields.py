"""``certify --fields``: the region-choice search on random stone-field instances.

Instance ``i`` of a run with seed ``S`` is ``random_field_instance(S + i)``
(:mod:`footstep_opt.experiments.field_instances`). Per instance:


* ``FieldSearch`` (``bnb``, timing free) with the time limit: status, cost, bound, gap,
  nodes, time;
* the **greedy** baseline: the planner's greedy stones
  (:func:`footstep_opt.field_planning.greedy_choice`: step by step the candidate nearest
  to the gait within reach of what the steps before can take), then ``bnb`` on that one
  choice (the same search with one candidate per step), and its cost gap to the joint
  optimum;
* ``miqp-fixed`` and ``miqp-t1`` (``FieldSearch`` with the timing at nominal, or free for
  step 1 only): their optimum's cost gap to the joint optimum (what choosing the timing
  jointly buys);
* on the first ``scip_instances`` / ``gurobi_instances``: the MIQCP of
  :mod:`footstep_opt.solvers.field_miqcp` (default form) on SCIP / Gurobi: time, status,
  gap (as ``bnb``'s), and the cross-checks: ``bnb``'s certified optimum above the solver's
  best point beyond tolerance (``max(1e-6, 1e-4 |cost|)``, ``bnb``'s certificate), and the
  solver's bound above ``bnb``'s certified optimum beyond the same tolerance; both must be 0.

Gaps of a baseline are ``(cost - joint) / max(|joint|, 1e-9)`` on the instances where
``bnb`` certified the joint optimum and the baseline has a plan. The ``fields`` block of
``certify.json`` is documented in docs/outputs.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from footstep_opt.experiments.field_instances import random_field_instance
from footstep_opt.field_instance import FieldInstance
from footstep_opt.provenance import provenance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.bnb import ATOL, RTOL
from footstep_opt.solvers.field_bnb import FieldSearch


def _tol(c: float) -> float:
    return max(ATOL, RTOL * abs(c))


def _pct(v, q):
    return float(np.percentile(v, q)) if len(v) else None


def greedy_instance(finst: FieldInstance) -> FieldInstance:
    """The instance of the planner's greedy stones only (one candidate per step)."""
    from footstep_opt.field_planning import greedy_choice

    g = greedy_choice(finst)
    return FieldInstance(
        finst.base,
        [a[j : j + 1] for a, j in zip(finst.lo, g, strict=True)],
        [a[j : j + 1] for a, j in zip(finst.hi, g, strict=True)],
        [i[j : j + 1] for i, j in zip(finst.ids, g, strict=True)],
        anchor=finst.anchor,
        side=finst.side,
    )


def _gap_stats(gaps: list[float]) -> dict[str, Any]:
    g = [x for x in gaps if x is not None]
    return {
        "compared": len(g),
        "median": float(np.median(g)) if g else None,
        "mean": float(np.mean(g)) if g else None,
        "p90": _pct(g, 90),
        "max": float(np.max(g)) if g else None,
        "worse_1e-3": int(sum(x > 1e-3 for x in g)),
        "below_joint_beyond_tolerance": int(sum(x < -RTOL for x in g)),
    }


def run_certify_fields(
    instances: int,
    seed: int,
    time_limit: float = 1.0,
    scip_instances: int = 20,
    gurobi_instances: int = 20,
    scip_time_limit: float = 10.0,
    gurobi_time_limit: float = 10.0,
    progress: bool = False,
    insts: list[FieldInstance] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The study (module docstring); returns ``(certify.json document, rows)``."""
    from footstep_opt.experiments.certify import _progress

    if insts is None:
        insts = [random_field_instance(seed + i) for i in range(instances)]
    n = len(insts)
    N = insts[0].horizon
    b = make_backend("bnb", N, "soft", "field", time_limit=time_limit)
    joint = FieldSearch(b, "free")
    fixed = FieldSearch(b, "fixed")
    first = FieldSearch(b, "first")
    rows: list[dict[str, Any]] = []
    for i, f in enumerate(_progress(insts, n, "fields", progress)):
        b.reset()
        s = joint.solve(f)
        r: dict[str, Any] = {
            "instance": i,
            "candidates": "-".join(map(str, f.counts)),
            "bnb_status": s.status,
            "bnb_cost": s.cost,
            "bnb_lb": s.lower_bound,
            "bnb_gap": s.gap,
            "bnb_nodes": s.nodes,
            "bnb_ms": s.solve_ms,
            "certified": s.status == "optimal",
            "choice": "-".join(map(str, s.info.get("choice", []))),
        }
        for name, search, inst in (
            ("greedy", joint, greedy_instance(f)),
            ("miqp_fixed", fixed, f),
            ("miqp_t1", first, f),
        ):
            b.reset()
            o = search.solve(inst)
            r[f"{name}_status"], r[f"{name}_cost"] = o.status, o.cost
            r[f"{name}_ms"] = o.solve_ms
            r[f"{name}_gap"] = (
                (o.cost - s.cost) / max(abs(s.cost), 1e-9)
                if r["certified"] and o.cost is not None
                else None
            )
        rows.append(r)
    cert = [r for r in rows if r["certified"]]
    feasible = [r for r in rows if r["bnb_cost"] is not None]
    ms = [r["bnb_ms"] for r in rows if r["bnb_status"] != "infeasible"]
    counts: dict[str, int] = {}
    for f in insts:
        for c in f.counts:
            counts[str(c)] = counts.get(str(c), 0) + 1
    block: dict[str, Any] = {
        "instances": n,
        "seed": seed,
        "generator": "footstep_opt.experiments.field_instances.random_field_instance(seed + i)",
        "time_limit_s": time_limit,
        "candidates_per_step": counts,
        "infeasible": sum(r["bnb_status"] == "infeasible" for r in rows),
        "certified": len(cert) / max(len(feasible), 1),
        "certified_count": len(cert),
        "feasible": len(feasible),
        "time_limit": sum(r["bnb_status"] == "time_limit" for r in rows),
        "node_limit": sum(r["bnb_status"] == "node_limit" for r in rows),
        "median_ms": _pct(ms, 50),
        "p90_ms": _pct(ms, 90),
        "p99_ms": _pct(ms, 99),
        "max_ms": float(np.max(ms)) if ms else None,
        "nodes_median": _pct([r["bnb_nodes"] or 0 for r in rows], 50),
        "nodes_p99": _pct([r["bnb_nodes"] or 0 for r in rows], 99),
        "nodes_max": int(max((r["bnb_nodes"] or 0) for r in rows)),
        "gap_max": max((r["bnb_gap"] for r in feasible if r["bnb_gap"] is not None), default=None),
        "greedy": {
            **_gap_stats([r["greedy_gap"] for r in cert]),
            "no_plan": sum(r["greedy_cost"] is None for r in cert),
        },
        "miqp_fixed": _gap_stats([r["miqp_fixed_gap"] for r in cert]),
        "miqp_t1": _gap_stats([r["miqp_t1_gap"] for r in cert]),
    }
    for solver, count, limit in (
        ("scip", scip_instances, scip_time_limit),
        ("gurobi", gurobi_instances, gurobi_time_limit),
    ):
        got = _reference_block(solver, insts, rows, count, limit, progress)
        if got is not None:
            block[solver] = got
    roots = _root_bounds_block(insts, rows, max(scip_instances, gurobi_instances))
    if roots is not None:
        block["root_bounds"] = roots
    doc = {"kind": "fields", "provenance": provenance(), "fields": block}
    return doc, rows


def _root_bounds_block(insts, rows, count) -> dict[str, Any] | None:
    """The two MIQCP forms' root bounds (their continuous relaxations with McCormick
    envelopes, :func:`~footstep_opt.solvers.field_miqcp.root_bound`) as fractions of the
    certified optimum, on the certified ones of the first ``count`` instances (None
    without gurobipy or with ``count`` 0): which form gives the tighter bound."""
    if count <= 0:
        return None
    try:
        import gurobipy  # noqa: F401

        from footstep_opt.solvers.field_miqcp import root_bound
    except ImportError:
        return None
    ratio: dict[str, list[float]] = {"hull": [], "bigm": []}
    for f, r in zip(insts[:count], rows[:count], strict=True):
        if not r["certified"] or not r["bnb_cost"]:
            continue
        got = {form: root_bound(f, form) for form in ratio}
        if any(v is None for v in got.values()):
            continue
        for form, v in got.items():
            ratio[form].append(v / r["bnb_cost"])
    h, m = np.array(ratio["hull"]), np.array(ratio["bigm"])
    return {
        "compared": len(h),
        "hull_median": _pct(h, 50),
        "bigm_median": _pct(m, 50),
        "hull_tighter": int(np.sum(h > m + 1e-6)),
        "equal": int(np.sum(np.abs(h - m) <= 1e-6)),
        "bigm_tighter": int(np.sum(m > h + 1e-6)),
    }


def _reference_block(solver, insts, rows, count, limit, progress):
    """The MIQCP on ``solver`` beside bnb on the first ``count`` instances (None when
    ``count`` is 0 or the package is missing)."""
    from footstep_opt.experiments.certify import _progress
    from footstep_opt.solvers.field_miqcp import DEFAULT_FORM, FieldMIQCP

    if count <= 0:
        return None
    try:
        m = FieldMIQCP(insts[0].horizon, "soft", solver, DEFAULT_FORM, time_limit=limit)
    except ImportError:
        return None
    sub = list(zip(insts[:count], rows[:count], strict=True))
    times, gaps, statuses = [], [], {}
    above = bound_above = certified = solved = 0
    for f, r in _progress(sub, len(sub), solver, progress):
        s = m.solve_field(f)
        times.append(s.solve_ms)
        statuses[s.status] = statuses.get(s.status, 0) + 1
        r[f"{solver}_status"], r[f"{solver}_cost"] = s.status, s.cost
        r[f"{solver}_lb"], r[f"{solver}_ms"] = s.lower_bound, s.solve_ms
        r[f"{solver}_gap"] = s.info.get("gap")
        certified += bool(s.info.get("certified"))
        if s.info.get("gap") is not None:
            gaps.append(s.info["gap"])
        if s.cost is not None and r["certified"]:
            solved += 1
            above += r["bnb_cost"] > s.cost + _tol(s.cost)
        if s.lower_bound is not None and r["certified"]:
            bound_above += s.lower_bound > r["bnb_cost"] + _tol(r["bnb_cost"])
    return {
        "instances": len(sub),
        "form": DEFAULT_FORM,
        "time_limit_s": limit,
        "median_ms": float(np.median(times)),
        "max_ms": float(np.max(times)),
        "statuses": statuses,
        "certified": certified,
        "gap_median": float(np.median(gaps)) if gaps else None,
        "gap_max": float(np.max(gaps)) if gaps else None,
        "compared": solved,
        "bnb_above_best_point": int(above),
        "bound_above_bnb": int(bound_above),
        "bnb_median_ms_same_instances": float(np.median([r["bnb_ms"] for _, r in sub])),
    }


def _n(v, spec):
    return "-" if v is None else spec.format(v)


def format_fields(doc: dict[str, Any]) -> str:
    """The text report of a ``fields`` document."""
    f = doc["fields"]
    lines = [
        f"{f['instances']} random field instances (seed {f['seed']}; candidates per step "
        f"{f['candidates_per_step']}; {f['infeasible']} infeasible)",
        f"bnb (FieldSearch, limit {f['time_limit_s']} s): certified {f['certified']:.3f} of "
        f"feasible ({f['certified_count']}/{f['feasible']}; {f['time_limit']} at the time "
        f"limit, {f['node_limit']} at the node limit), median {_n(f['median_ms'], '{:.1f}')} "
        f"ms, p90 {_n(f['p90_ms'], '{:.1f}')}, p99 {_n(f['p99_ms'], '{:.1f}')}, max "
        f"{_n(f['max_ms'], '{:.1f}')} ms; nodes median {_n(f['nodes_median'], '{:.0f}')}, p99 "
        f"{_n(f['nodes_p99'], '{:.0f}')}, max {f['nodes_max']}",
    ]
    for key, label in (
        ("greedy", "greedy (the greedy stones, then bnb)"),
        ("miqp_fixed", "miqp-fixed (timing nominal)"),
        ("miqp_t1", "miqp-t1 (step 1 timing free)"),
    ):
        g = f[key]
        lines.append(
            f"{label}: cost gap to the joint optimum median {_n(g['median'], '{:.2e}')}, "
            f"mean {_n(g['mean'], '{:.2e}')}, p90 {_n(g['p90'], '{:.2e}')}, max "
            f"{_n(g['max'], '{:.2e}')}, > 1e-3 on {g['worse_1e-3']} of {g['compared']}, below "
            f"the joint optimum {g['below_joint_beyond_tolerance']}"
            + (f", no plan {g['no_plan']}" if "no_plan" in g else "")
        )
    for solver in ("scip", "gurobi"):
        if solver not in f:
            continue
        s = f[solver]
        lines.append(
            f"{solver} ({s['form']} MIQCP, limit {s['time_limit_s']} s) on {s['instances']}: "
            f"median {s['median_ms']:.0f} ms, max {s['max_ms']:.0f} ms, statuses "
            f"{s['statuses']}, within bnb's tolerance {s['certified']}, gap median "
            f"{_n(s['gap_median'], '{:.2e}')}; bnb above its best point {s['bnb_above_best_point']}"
            f", its bound above bnb {s['bound_above_bnb']} (of {s['compared']}; bnb median "
            f"{s['bnb_median_ms_same_instances']:.1f} ms on them)"
        )
    if "root_bounds" in f:
        r = f["root_bounds"]
        lines.append(
            f"root bounds / optimum on {r['compared']} certified instances: hull median "
            f"{_n(r['hull_median'], '{:.4f}')}, big-M median {_n(r['bigm_median'], '{:.4f}')};"
            f" hull tighter on {r['hull_tighter']}, equal on {r['equal']}, big-M tighter on "
            f"{r['bigm_tighter']}"
        )
    return "\n".join(lines)
