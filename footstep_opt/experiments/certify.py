"""Certified global optima: how often are the local solvers' answers the best ones?

For each instance, ``bnb`` gives the global optimum with a certificate (its gap; status
``"optimal"``; ``"time_limit"`` or ``"node_limit"`` when it stopped at a limit before, with
its incumbent and gap, counted apart and not compared against). Every
local backend (IPOPT, SQP on several QP solvers, RTI) and every relaxation then runs on the
same instance:

* local backends: the fraction of certified instances on which their cost is within
  ``1e-6`` relative of the global optimum, and their worst relative gap;
* relaxations: their lower bound divided by the global optimum (median, min) and time;
* SCIP (when pyscipopt is installed), on the first ``scip_instances`` with a time limit:
  its time, statuses and gap (computed as ``bnb``'s), and the two cross-checks (``bnb``
  above SCIP's best point, SCIP's bound above ``bnb``'s optimum), which must both be zero.

Instances are the random Profile II-like ones of :mod:`.instance_gen` or the planner calls
of a ROM episode (:func:`episode_instances`). The ``certify.json`` schema is documented in
docs/outputs.md.
"""

from __future__ import annotations

import copy
import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.episode import csv_cells
from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.instance import ProblemInstance
from footstep_opt.provenance import provenance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.bnb import ATOL, RTOL

LOCAL_BACKENDS = ["ipopt", "sqp-osqp", "sqp-clarabel", "sqp-daqp", "sqp-osqp-rti"]
RELAXATIONS = ["mccormick-osqp", "mccormick-clarabel", "mccormick-daqp"]
GLOBAL_REL = 1e-6
"""A local answer is global when its cost is within this relative distance of bnb's."""

SCIP_FEAS_M = 1e-8
"""z-bound violation (m) beyond which a SCIP point is not counted against bnb."""

HIST_EDGES = (0.0, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1, np.inf)


def _progress(it, total, desc, enabled):
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, file=sys.stderr, leave=False)


def _num(v: Any, spec: str) -> str:
    """``spec.format(v)`` of a number, ``-`` for None (rounded report figures)."""
    return "-" if v is None else spec.format(v)


def episode_instances(
    profile: str = "II", seed: int = 0, backend: str = "ipopt", steps: int | None = None
) -> tuple[list[ProblemInstance], list[np.ndarray | None], str, str]:
    """The problem instances of every planner call of one ROM episode (its own planner's
    calls, not the reference approach's), the warm start each call had, and the episode's
    ``(z_bounds, stones)``."""
    from footstep_opt.experiments.spec import EpisodeSpec, planner_for, run_spec

    spec = EpisodeSpec(sim="rom", profile=profile, backend=backend, seed=seed, steps=steps)
    planner = planner_for(spec)
    inner = getattr(planner, "planner", planner)  # not the reference approach's calls
    log: list[ProblemInstance] = []
    starts: list[np.ndarray | None] = []
    backend = inner.backend
    solve = backend.solve

    def recording_solve(inst, warm_start=None, **kw):
        # The planner's own warm start (its previous plan, shifted) or the backend's last
        # solution, as the loop would use it.
        ws = warm_start if warm_start is not None else backend._last_x
        log.append(copy.deepcopy(inst))
        starts.append(None if ws is None else np.array(ws, dtype=float))
        return solve(inst, warm_start=warm_start, **kw)

    backend.solve = recording_solve
    try:
        run_spec(spec, planner=planner)
    finally:
        del backend.solve
    return log, starts, inner.options.z_bounds, inner.options.stones


def _rel_gap(cost: float, ref: float) -> float:
    return (cost - ref) / max(abs(ref), 1e-9)


def _solve_all(insts, bnb, backs, starts, progress) -> list[dict[str, Any]]:
    """One row per instance: ``bnb``'s result, then every other backend's on it."""
    rows: list[dict[str, Any]] = []
    for i, inst in enumerate(_progress(insts, len(insts), "certify", progress)):
        ws = starts[i] if starts is not None else None
        bnb.reset()
        g = bnb.solve(inst, warm_start=ws)
        row: dict[str, Any] = {
            "instance": i,
            "bnb_status": g.status,
            "bnb_cost": g.cost,
            "bnb_lb": g.lower_bound,
            "bnb_gap": g.gap,
            "bnb_nodes": g.nodes,
            "bnb_ms": g.solve_ms,
            "certified": g.status == "optimal",
        }
        for name, b in backs.items():
            b.reset()
            s = b.solve(inst, warm_start=ws)
            row[f"{name}_status"] = s.status
            row[f"{name}_cost"] = s.cost
            row[f"{name}_ms"] = s.solve_ms
            if b.relaxation:
                row[f"{name}_lb"] = s.lower_bound
        rows.append(row)
    return rows


def _local_summary(local, cert, rows) -> tuple[dict[str, Any], dict[str, list[int]]]:
    """Per local backend: how often it found the certified optimum, and its gap histogram."""
    out: dict[str, Any] = {}
    hist: dict[str, list[int]] = {}
    for name in local:
        gaps, above_bnb, failed = [], 0, 0
        for r in cert:
            c = r[f"{name}_cost"]
            if c is None:
                failed += 1
                continue
            gap = _rel_gap(c, r["bnb_cost"])
            gaps.append(max(gap, 0.0))
            above_bnb += gap < -max(RTOL, ATOL / max(abs(r["bnb_cost"]), 1e-9))
        gl = [g <= GLOBAL_REL for g in gaps]
        out[name] = {
            "global_fraction": float(np.sum(gl) / max(len(cert), 1)),
            "worst_gap": _max(gaps),
            "not_global": int(len(gaps) - np.sum(gl)),
            "failed": failed,
            "compared": len(cert),
            "below_bnb_beyond_tolerance": int(above_bnb),
            "median_ms": float(np.median([r[f"{name}_ms"] for r in rows])),
        }
        hist[name] = np.histogram(np.array(gaps), bins=np.array(HIST_EDGES))[0].tolist()
    return out, hist


def _relaxation_summary(relaxations, cert, rows) -> dict[str, Any]:
    """Per relaxation: its lower bound against the certified optimum, and its time."""
    out: dict[str, Any] = {}
    for name in relaxations:
        ratios = [
            r[f"{name}_lb"] / r["bnb_cost"]
            for r in cert
            if r.get(f"{name}_lb") is not None and abs(r["bnb_cost"]) > 1e-9
        ]
        above = sum(
            1
            for r in cert
            if r.get(f"{name}_lb") is not None
            and r[f"{name}_lb"] > r["bnb_cost"] + max(ATOL, RTOL * abs(r["bnb_cost"]))
        )
        out[name] = {
            "lb_ratio_median": _med(ratios),
            "lb_ratio_min": _min(ratios),
            "median_ms": float(np.median([r[f"{name}_ms"] for r in rows])),
            "lb_above_global": int(above),
        }
    return out


def run_certify(
    instances: int,
    seed: int,
    horizon: int = 4,
    z_bounds: str = "hard",
    stones: str = "paper",
    time_limit: float = 1.0,
    local: list[str] | None = None,
    relaxations: list[str] | None = None,
    scip_instances: int = 20,
    scip_time_limit: float = 10.0,
    insts: list[ProblemInstance] | None = None,
    progress: bool = True,
    starts: list[np.ndarray | None] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The whole study; returns ``(certify.json document, per-instance rows)``.

    ``starts``: one warm start per instance (the planner's, for logged planner calls),
    given to ``bnb`` and every local backend as the loop gives it; default: cold starts.
    """
    local = list(LOCAL_BACKENDS if local is None else local)
    relaxations = list(RELAXATIONS if relaxations is None else relaxations)
    if insts is None:
        rng = np.random.default_rng(seed)
        insts = [random_instance(rng, horizon) for _ in range(instances)]
    horizon = insts[0].horizon
    n = len(insts)
    bnb = make_backend("bnb", horizon, z_bounds, stones, time_limit=time_limit)
    backs = {name: make_backend(name, horizon, z_bounds, stones) for name in local + relaxations}
    rows = _solve_all(insts, bnb, backs, starts, progress)

    cert = [r for r in rows if r["certified"]]
    # Instances with a plan: certified, or the incumbent of a search stopped at a limit.
    feasible = [r for r in rows if r["bnb_cost"] is not None]
    bnb_ms = [r["bnb_ms"] for r in rows]
    local_doc, hist = _local_summary(local, cert, rows)
    doc: dict[str, Any] = {
        "instances": n,
        "seed": seed,
        "horizon": horizon,
        "z_bounds": z_bounds,
        "stones": stones,
        "bnb_time_limit_s": time_limit,
        "provenance": provenance(),
        "infeasible": sum(r["bnb_status"] == "infeasible" for r in rows),
        "ipopt_median_ms": (
            float(np.median([r["ipopt_ms"] for r in rows])) if "ipopt" in backs else None
        ),
        "global": {
            "backend": "bnb",
            "certified": len(cert) / max(len(feasible), 1),
            "certified_of_all": len(cert) / n,
            "time_limit": sum(r["bnb_status"] == "time_limit" for r in rows),
            "node_limit": sum(r["bnb_status"] == "node_limit" for r in rows),
            "median_ms": float(np.median(bnb_ms)),
            "p99_ms": float(np.percentile(bnb_ms, 99)),
            "nodes_median": float(np.median([r["bnb_nodes"] or 0 for r in rows])),
            "gap_median": _med([r["bnb_gap"] for r in feasible]),
            "gap_max": _max([r["bnb_gap"] for r in feasible]),
        },
        "local": local_doc,
        "relaxations": _relaxation_summary(relaxations, cert, rows),
    }
    doc["gap_histogram"] = {"edges": [str(e) for e in HIST_EDGES], "counts": hist}
    scip = _scip_block(insts, rows, z_bounds, stones, scip_instances, scip_time_limit, progress)
    if scip is not None:
        doc["scip"] = scip
    return doc, rows


def _scip_block(insts, rows, z_bounds, stones, count, limit, progress):
    """SCIP beside bnb on the first ``count`` instances (None without pyscipopt)."""
    try:
        from footstep_opt.solvers.scip import SCIPBackend
    except ImportError:
        return None
    if count <= 0:
        return None
    b = SCIPBackend(insts[0].horizon, z_bounds, stones, time_limit=limit)
    times, gaps, above, bound_above, solved, scip_infeasible = [], [], 0, 0, 0, 0
    statuses: dict[str, int] = {}
    certified = 0
    sub = list(zip(insts[:count], rows[:count], strict=True))
    for inst, r in _progress(sub, len(sub), "scip", progress):
        s = b.solve(inst)
        times.append(s.solve_ms)
        r["scip_status"], r["scip_cost"], r["scip_lb"] = s.status, s.cost, s.lower_bound
        r["scip_ms"], r["scip_gap"] = s.solve_ms, s.gap
        r["scip_certified"] = bool(s.ok and s.info.get("certified"))
        r["scip_z_violation"] = s.z_violation if s.ok else None
        statuses[s.status] = statuses.get(s.status, 0) + 1
        certified += r["scip_certified"]
        if s.gap is not None:
            gaps.append(s.gap)
        if s.ok and r["bnb_cost"] is not None:
            solved += 1
            # Only a certified bnb answer claims to be global (an incumbent at a limit may
            # well be above SCIP's point).
            lower = r["certified"] and r["bnb_cost"] > s.cost + GLOBAL_REL * abs(s.cost)
            # SCIP accepts points within its feasibility tolerance (1e-6): a z bound
            # violated by 1e-6 m can buy a 1e-6 relative lower cost. Counted apart.
            if lower and s.z_violation > SCIP_FEAS_M:
                scip_infeasible += 1
            else:
                above += lower
        if s.lower_bound is not None and r["bnb_cost"] is not None and r["certified"]:
            bound_above += s.lower_bound > r["bnb_cost"] + max(ATOL, 1e-6 * abs(r["bnb_cost"]))
    return {
        "instances": len(sub),
        "time_limit_s": limit,
        "median_ms": float(np.median(times)),
        "gap_median": _med(gaps),
        "statuses": statuses,
        "certified": certified,
        "solved": solved,
        "bnb_above_scip": int(above),
        "scip_lower_by_z_violation": int(scip_infeasible),
        "scip_bound_above_bnb": int(bound_above),
        "bnb_median_ms_same_instances": float(np.median([r["bnb_ms"] for _, r in sub])),
    }


def _med(v):
    v = [x for x in v if x is not None]
    return float(np.median(v)) if v else None


def _max(v):
    v = [x for x in v if x is not None]
    return float(np.max(v)) if v else None


def _min(v):
    v = [x for x in v if x is not None]
    return float(np.min(v)) if v else None


def format_report(doc: dict[str, Any]) -> str:
    """Human-readable summary of a ``certify.json`` document (with the gap histogram)."""
    g = doc["global"]
    lines = [
        f"{doc['instances']} instances (seed {doc['seed']}, N = {doc['horizon']}, "
        f"z bounds {doc['z_bounds']}, stones {doc['stones']}; {doc['infeasible']} infeasible)",
        f"bnb: certified {g['certified']:.3f} of feasible (gap <= 1e-4 rel or 1e-6 abs, "
        f"limit {doc['bnb_time_limit_s']} s; not certified: {g['time_limit']} at the time "
        f"limit, {g['node_limit']} at the node limit), median {g['median_ms']:.1f} ms, "
        f"p99 {g['p99_ms']:.1f} ms, nodes median {g['nodes_median']:.0f}",
        f"ipopt median {_num(doc['ipopt_median_ms'], '{:.2f}')} ms",
        "",
        f"{'local backend':18s} {'global':>7s} {'not':>5s} {'worst gap':>10s} {'ms':>8s}",
    ]
    for name, e in doc["local"].items():
        wg = f"{e['worst_gap']:10.2e}" if e["worst_gap"] is not None else f"{'-':>10s}"
        lines.append(
            f"{name:18s} {e['global_fraction']:7.3f} {e['not_global']:5d} {wg} "
            f"{e['median_ms']:8.3f}"
        )
    lines += ["", f"{'relaxation':18s} {'lb/opt med':>10s} {'min':>8s} {'ms':>8s}"]
    for name, e in doc["relaxations"].items():
        med = e["lb_ratio_median"]
        mn = e["lb_ratio_min"]
        lines.append(
            f"{name:18s} {med if med is None else f'{med:10.4f}'} "
            f"{mn if mn is None else f'{mn:8.4f}'} {e['median_ms']:8.3f}"
        )
    if "scip" in doc:
        s = doc["scip"]
        lines += [
            "",
            f"scip: {s['instances']} instances, limit {s['time_limit_s']} s: certified "
            f"{s['certified']}, statuses {s['statuses']}, median "
            f"{s['median_ms']:.0f} ms, gap median {_num(s['gap_median'], '{:.3g}')}, "
            f"bnb above scip {s['bnb_above_scip']}, scip bound above bnb "
            f"{s['scip_bound_above_bnb']} "
            f"(bnb median {s['bnb_median_ms_same_instances']:.1f} ms on them)",
        ]
    h = doc["gap_histogram"]
    edges = h["edges"]
    lines += ["", "relative gap to the global optimum (counts per bin)"]
    labels = [f"[{edges[i]},{edges[i + 1]})" for i in range(len(edges) - 1)]
    lines.append(f"{'':18s} " + " ".join(f"{lb:>13s}" for lb in labels))
    for name, counts in h["counts"].items():
        lines.append(f"{name:18s} " + " ".join(f"{c:13d}" for c in counts))
    return "\n".join(lines)


def write_certify(doc: dict[str, Any], rows: list[dict[str, Any]], out_dir: str | Path) -> Path:
    """Write ``certify.json``, ``certify.txt`` (report and histogram) and ``instances.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "certify.json"
    path.write_text(json.dumps(doc, indent=2))
    (out / "certify.txt").write_text(format_report(doc) + "\n")
    write_rows(rows, out / "instances.csv")
    return path


def write_rows(rows: list[dict[str, Any]], path: str | Path) -> None:
    """One CSV row per instance (the union of the rows' keys; booleans 0/1)."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(map(csv_cells, rows))  # booleans 0/1, as every CSV of the project
