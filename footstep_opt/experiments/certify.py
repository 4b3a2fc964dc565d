"""Certified global optima: how often are the local solvers' answers the best ones?

For each instance, ``bnb`` gives the global optimum with a certificate (its gap; status
``"optimal"``; ``"time_limit"`` or ``"node_limit"`` when it stopped at a limit before, with
its incumbent and gap, counted apart and not compared against). Every
local backend (IPOPT, SQP on several QP solvers, RTI) and every relaxation then runs on the
same instance:

* local backends: the fraction of certified instances on which their cost is within
  ``1e-6`` relative of the global optimum, and their worst relative gap;
* relaxations: their lower bound divided by the global optimum (median, min) and time;
* SCIP and Gurobi (when pyscipopt / gurobipy is installed), on the first
  ``scip_instances`` / ``gurobi_instances`` with a time limit: their time, statuses and
  gap (computed as ``bnb``'s), and the cross-checks (``bnb`` above the reference's best
  point, the reference's bound above ``bnb``'s optimum, a reference point where ``bnb``
  proved infeasibility), which must all be zero.

Instances are random ones of :mod:`.instance_gen` (the Profile II-like ``paper``
generator or the ``wide`` one) or the planner calls of a ROM episode
(:func:`episode_instances`). The ``certify.json`` schema is documented in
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
from footstep_opt.experiments.instance_gen import generate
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


class _Backends:
    """Backends of one name per ``(N, z_bounds, stones)``, built on first use (an instance
    of the wide generator has its own horizon and modes)."""

    def __init__(self, make):
        self._make = make
        self._built: dict = {}

    def __call__(self, key):
        if key not in self._built:
            self._built[key] = self._make(*key)
        return self._built[key]


def _key(inst: ProblemInstance, z_bounds: str, stones: str) -> tuple[int, str, str]:
    """``(N, z_bounds, stones)`` of an instance: its own modes (``meta``) where it has them."""
    m = inst.meta or {}
    return inst.horizon, m.get("z_bounds", z_bounds), m.get("stones", stones)


def _solve_all(insts, bnb, backs, starts, progress, z_bounds, stones) -> list[dict[str, Any]]:
    """One row per instance: ``bnb``'s result, then every other backend's on it."""
    rows: list[dict[str, Any]] = []
    for i, inst in enumerate(_progress(insts, len(insts), "certify", progress)):
        ws = starts[i] if starts is not None else None
        key = _key(inst, z_bounds, stones)
        b0 = bnb(key)
        b0.reset()
        g = b0.solve(inst, warm_start=ws)
        row: dict[str, Any] = {
            "instance": i,
            "horizon": key[0],
            "z_bounds": key[1],
            "stones": key[2],
            "bnb_status": g.status,
            "bnb_cost": g.cost,
            "bnb_lb": g.lower_bound,
            "bnb_gap": g.gap,
            "bnb_nodes": g.nodes,
            "bnb_ms": g.solve_ms,
            "certified": g.status == "optimal",
        }
        for name, make in backs.items():
            b = make(key)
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
    horizon: int | None = 4,
    z_bounds: str | None = "hard",
    stones: str | None = "paper",
    time_limit: float = 1.0,
    local: list[str] | None = None,
    relaxations: list[str] | None = None,
    scip_instances: int = 20,
    scip_time_limit: float = 10.0,
    insts: list[ProblemInstance] | None = None,
    progress: bool = True,
    starts: list[np.ndarray | None] | None = None,
    generator: str = "paper",
    gurobi_instances: int = 0,
    gurobi_time_limit: float = 10.0,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The whole study; returns ``(certify.json document, per-instance rows)``.

    ``generator``: ``"paper"`` or ``"wide"`` (:func:`~.instance_gen.generate`); with
    ``"wide"``, a None ``horizon``, ``z_bounds`` or ``stones`` is drawn per instance.
    ``starts``: one warm start per instance (the planner's, for logged planner calls),
    given to ``bnb`` and every local backend as the loop gives it; default: cold starts.
    """
    local = list(LOCAL_BACKENDS if local is None else local)
    relaxations = list(RELAXATIONS if relaxations is None else relaxations)
    given = insts is not None
    if insts is None:
        insts = generate(generator, instances, seed, horizon, z_bounds, stones)
    zb0, st0 = z_bounds or "hard", stones or "paper"
    n = len(insts)
    bnb = _Backends(lambda *k: make_backend("bnb", *k, time_limit=time_limit))
    backs = {
        name: _Backends(lambda *k, name=name: make_backend(name, *k))
        for name in local + relaxations
    }
    rows = _solve_all(insts, bnb, backs, starts, progress, zb0, st0)

    cert = [r for r in rows if r["certified"]]
    # Instances with a plan: certified, or the incumbent of a search stopped at a limit.
    feasible = [r for r in rows if r["bnb_cost"] is not None]
    bnb_ms = [r["bnb_ms"] for r in rows]
    local_doc, hist = _local_summary(local, cert, rows)
    horizons = sorted({r["horizon"] for r in rows})
    modes = sorted({(r["z_bounds"], r["stones"]) for r in rows})
    doc: dict[str, Any] = {
        "instances": n,
        "seed": seed,
        "generator": None if given else generator,
        "horizon": horizons[0] if len(horizons) == 1 else None,
        "z_bounds": modes[0][0] if len({m[0] for m in modes}) == 1 else "mixed",
        "stones": modes[0][1] if len({m[1] for m in modes}) == 1 else "mixed",
        "horizons": {str(N): sum(r["horizon"] == N for r in rows) for N in horizons},
        "modes": {f"{a}/{b}": sum((r["z_bounds"], r["stones"]) == (a, b) for r in rows)
                  for a, b in modes},  # fmt: skip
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
            "feasible": len(feasible),
            "time_limit": sum(r["bnb_status"] == "time_limit" for r in rows),
            "node_limit": sum(r["bnb_status"] == "node_limit" for r in rows),
            "failed": sum(r["bnb_status"] == "failed" for r in rows),
            "median_ms": float(np.median(bnb_ms)),
            "p90_ms": float(np.percentile(bnb_ms, 90)),
            "p99_ms": float(np.percentile(bnb_ms, 99)),
            "max_ms": float(np.max(bnb_ms)),
            "nodes_median": float(np.median([r["bnb_nodes"] or 0 for r in rows])),
            "gap_median": _med([r["bnb_gap"] for r in feasible]),
            "gap_max": _max([r["bnb_gap"] for r in feasible]),
        },
        "local": local_doc,
        "relaxations": _relaxation_summary(relaxations, cert, rows),
    }
    doc["gap_histogram"] = {"edges": [str(e) for e in HIST_EDGES], "counts": hist}
    scip = _reference_block(
        "scip", insts, rows, zb0, st0, scip_instances, scip_time_limit, progress
    )
    if scip is not None:
        doc["scip"] = scip
    gurobi = _reference_block(
        "gurobi", insts, rows, zb0, st0, gurobi_instances, gurobi_time_limit, progress
    )
    if gurobi is not None:
        doc["gurobi"] = gurobi
    return doc, rows


def _reference_block(name, insts, rows, z_bounds, stones, count, limit, progress):
    """A global reference solver (``scip`` or ``gurobi``) beside bnb on the first ``count``
    instances (None without its package, or with ``count`` 0).

    Cross-checks, on the instances bnb certified: ``bnb_above_<name>``, where bnb's cost
    exceeds the reference's best point (beyond 1e-6 relative for SCIP, as it always was;
    beyond bnb's certification tolerance ``max(1e-6, 1e-4 |cost|)`` for Gurobi, the most a
    certified incumbent may be above the optimum), a point that violates a z bound by more
    than :data:`SCIP_FEAS_M` counted apart (``<name>_lower_by_z_violation``); and
    ``<name>_bound_above_bnb``, where the reference's bound exceeds bnb's optimum (beyond
    ``max(1e-6, 1e-6 |cost|)`` for SCIP, the certification tolerance for Gurobi). Also
    ``<name>_feasible_bnb_infeasible``: instances bnb proved infeasible on which the
    reference found a point (with hard z bounds, within 1e-6 m of every one).
    """
    if count <= 0:
        return None
    try:
        if name == "scip":
            from footstep_opt.solvers.scip import SCIPBackend as cls
        else:
            from footstep_opt.solvers.gurobi import GurobiBackend as cls
    except ImportError:
        return None
    make = _Backends(lambda *k: cls(*k, time_limit=limit))
    times, gaps, above, bound_above, solved, lower_by_z, wrong_infeasible = [], [], 0, 0, 0, 0, 0
    statuses: dict[str, int] = {}
    certified = 0
    tol_rel = GLOBAL_REL if name == "scip" else RTOL
    sub = list(zip(insts[:count], rows[:count], strict=True))
    for inst, r in _progress(sub, len(sub), name, progress):
        s = make(_key(inst, z_bounds, stones)).solve(inst)
        times.append(s.solve_ms)
        r[f"{name}_status"], r[f"{name}_cost"], r[f"{name}_lb"] = s.status, s.cost, s.lower_bound
        r[f"{name}_ms"], r[f"{name}_gap"] = s.solve_ms, s.gap
        r[f"{name}_certified"] = bool(s.ok and s.info.get("certified"))
        r[f"{name}_z_violation"] = s.z_violation if s.ok else None
        statuses[s.status] = statuses.get(s.status, 0) + 1
        certified += r[f"{name}_certified"]
        if s.gap is not None:
            gaps.append(s.gap)
        # A point of the reference where bnb proved infeasibility: any point with soft z
        # bounds (every plan is feasible there), one within 1e-6 m of them with hard ones.
        soft = r["z_bounds"] == "soft"
        if s.ok and r["bnb_status"] == "infeasible" and (soft or s.z_violation <= 1e-6):
            wrong_infeasible += 1
        if s.ok and r["bnb_cost"] is not None:
            solved += 1
            # Only a certified bnb answer claims to be global (an incumbent at a limit may
            # well be above the reference's point).
            tol = max(ATOL, tol_rel * abs(s.cost)) if name != "scip" else tol_rel * abs(s.cost)
            lower = r["certified"] and r["bnb_cost"] > s.cost + tol
            # The references accept points within their feasibility tolerance (1e-6): a z
            # bound violated by 1e-6 m can buy a 1e-6 relative lower cost. Counted apart.
            if lower and s.z_violation > SCIP_FEAS_M:
                lower_by_z += 1
            else:
                above += lower
        if s.lower_bound is not None and r["bnb_cost"] is not None and r["certified"]:
            btol = 1e-6 if name == "scip" else RTOL
            bound_above += s.lower_bound > r["bnb_cost"] + max(ATOL, btol * abs(r["bnb_cost"]))
    return {
        "instances": len(sub),
        "time_limit_s": limit,
        "median_ms": float(np.median(times)),
        "p90_ms": float(np.percentile(times, 90)),
        "max_ms": float(np.max(times)),
        "gap_median": _med(gaps),
        "statuses": statuses,
        "certified": certified,
        "solved": solved,
        f"bnb_above_{name}": int(above),
        f"{name}_lower_by_z_violation": int(lower_by_z),
        f"{name}_bound_above_bnb": int(bound_above),
        f"{name}_feasible_bnb_infeasible": int(wrong_infeasible),
        "bnb_certified_same_instances": sum(r["certified"] for _, r in sub),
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
    hz = doc.get("horizons") or {}
    N = doc["horizon"] if doc["horizon"] is not None else f"{min(hz, key=int)}..{max(hz, key=int)}"
    gen = f"{doc['generator']} generator, " if doc.get("generator") else ""
    lines = [
        f"{doc['instances']} instances ({gen}seed {doc['seed']}, N = {N}, "
        f"z bounds {doc['z_bounds']}, stones {doc['stones']}; {doc['infeasible']} infeasible)",
        f"bnb: certified {g['certified']:.3f} of feasible (gap <= 1e-4 rel or 1e-6 abs, "
        f"limit {doc['bnb_time_limit_s']} s; not certified: {g['time_limit']} at the time "
        f"limit, {g['node_limit']} at the node limit), median {g['median_ms']:.1f} ms, "
        f"p90 {_num(g.get('p90_ms'), '{:.1f}')} ms, p99 {g['p99_ms']:.1f} ms, max "
        f"{_num(g.get('max_ms'), '{:.1f}')} ms, nodes median {g['nodes_median']:.0f}",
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
    for name in ("scip", "gurobi"):
        if name not in doc:
            continue
        s = doc[name]
        lines += [
            "",
            f"{name}: {s['instances']} instances, limit {s['time_limit_s']} s: certified "
            f"{s['certified']}, statuses {s['statuses']}, median {s['median_ms']:.0f} ms, "
            f"p90 {_num(s.get('p90_ms'), '{:.0f}')} ms, max {_num(s.get('max_ms'), '{:.0f}')} "
            f"ms, gap median {_num(s['gap_median'], '{:.3g}')}, bnb above {name} "
            f"{s[f'bnb_above_{name}']}, {name} bound above bnb {s[f'{name}_bound_above_bnb']}"
            f", {name} feasible where bnb infeasible "
            f"{_num(s.get(f'{name}_feasible_bnb_infeasible'), '{}')} "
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
