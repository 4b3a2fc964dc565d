"""Solver benchmark: every backend on the same random walking instances.

Each instance is solved by every backend without a warm start carried over from another
instance (see :func:`solve_all` for how times are taken). Reported per
backend: solve time median and p99 (ms), the fraction solved, the relative cost gap and
the first-step deviation against IPOPT, and for relaxations how far their lower bound
sits below the IPOPT cost. A second table gives the median solve time against N.
"""

from __future__ import annotations

import csv
import io
import json
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.instance import ProblemInstance
from footstep_opt.provenance import provenance
from footstep_opt.solvers import BACKENDS, BackendName, make_backend
from footstep_opt.solvers.base import STATUSES, Solution

BENCH_BACKENDS = [
    *(b for b in BACKENDS if b != "bnb"),
    *(str(BackendName("sqp", q, rti=True)) for q in ("osqp", "clarabel")),
]
"""The backends (bnb has its own study, ``certify``) plus the RTI mode of both SQPs."""


def qp_variants(qp_solvers: list[str]) -> list[str]:
    """The QP families on further QP solvers: ``sqp-Q``, ``sqp-Q-rti``, ``mccormick-Q``,
    ``fixed-timing-Q`` for each ``Q`` (osqp and clarabel are already in the list)."""
    out = []
    for q in qp_solvers:
        if q in ("osqp", "clarabel"):
            continue
        out += [
            str(BackendName(method, q, rti))
            for method, rti in (("sqp", False), ("sqp", True), ("mccormick", False),
                                ("fixed-timing", False))
        ]  # fmt: skip
    return out


SCALING_HORIZONS = (1, 2, 4, 8, 16)


def _progress(iterable, total: int, desc: str, enabled: bool):
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, file=sys.stderr, leave=False)


def solve_all(
    instances: list[ProblemInstance],
    names: list[str],
    z_bounds: str = "hard",
    stones: str = "paper",
    progress: bool = True,
    desc: str = "bench",
) -> dict[str, list[Solution]]:
    """Solve every instance with every backend (no warm start across instances).

    Each backend runs over all instances in one block, as it would inside a planner loop
    (its workspace stays warm in the caches); the blocks run in order, then once more in
    reverse order, and each solve keeps the faster of its two times, so slow drifts of the
    machine's load do not favour the backends that happen to run first.
    """
    horizon = instances[0].horizon
    backends = {n: make_backend(n, horizon, z_bounds, stones) for n in names}
    out: dict[str, list[Solution]] = {n: [] for n in names}
    best: dict[str, list[float]] = {n: [np.inf] * len(instances) for n in names}
    order = [*names, *reversed(names)]
    for n in _progress(order, len(order), desc, progress):
        b = backends[n]
        b.reset()
        b.solve(instances[0])  # the first call sets up the solver workspace
        sols = []
        for i, inst in enumerate(instances):
            b.reset()
            sol = b.solve(inst)
            best[n][i] = min(best[n][i], sol.solve_ms)
            sols.append(sol)
        if not out[n]:
            out[n] = sols
    for n in names:
        for sol, t in zip(out[n], best[n], strict=True):
            sol.solve_ms = t
    return out


def _stats(v: list[float]) -> dict[str, float | None]:
    if not v:
        return {"median": None, "max": None}
    return {"median": float(np.median(v)), "max": float(np.max(v))}


def summarize(results: dict[str, list[Solution]], ref: str = "ipopt") -> dict[str, Any]:
    """Per-backend figures of :func:`solve_all` results (the ``bench.json`` fields of
    docs/outputs.md)."""
    base = results[ref]
    out: dict[str, Any] = {}
    ref_ms = float(np.median([s.solve_ms for s in base]))
    for name, sols in results.items():
        t = np.array([s.solve_ms for s in sols])
        gaps, devs, lb_excess = [], [], []
        for s, r in zip(sols, base, strict=True):
            if s.ok and r.ok:
                den = max(abs(r.cost), 1e-9)
                gaps.append((s.cost - r.cost) / den)
                devs.append(float(np.linalg.norm(s.u[0] - r.u[0])))
                if s.lower_bound is not None:
                    lb_excess.append((s.lower_bound - r.cost) / den)
        entry: dict[str, Any] = {
            "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)),
            "solved": float(np.mean([s.ok for s in sols])),
            "cost_gap_vs_ipopt": _stats(gaps),
            "u1_dev_vs_ipopt_m": _stats(devs),
            "speedup_vs_ipopt": ref_ms / float(np.median(t)),
            "gap_below_1e-4": float(np.mean(np.array(gaps) < 1e-4)) if gaps else None,
            "statuses": {k: sum(s.status == k for s in sols) for k in STATUSES},
        }
        if lb_excess:
            entry["lower_bound_excess_vs_ipopt"] = _stats(lb_excess)
        out[name] = entry
    return out


INSTANCE_COLUMNS: tuple[str, ...] = (
    "instance",
    "backend",
    "status",
    "solved",
    "cost",
    "lower_bound",
    "solve_ms",
    "iterations",
    "z_violation_m",
    "cost_gap_vs_ipopt",
    "u1_dev_vs_ipopt_m",
)
"""Columns of ``bench_instances.csv`` (docs/outputs.md)."""


def instance_rows(results: dict[str, list[Solution]], ref: str = "ipopt") -> list[dict[str, Any]]:
    """One row per (instance, backend) of :func:`solve_all` results (:data:`INSTANCE_COLUMNS`):
    the status, whether it gave a plan (``solved``, 0/1), its cost (13) and lower bound,
    its time (ms), and against ``ref`` on the same instance the relative cost gap and the
    first step's distance (m), empty when either has no plan."""
    base = results[ref]
    rows = []
    for i, r in enumerate(base):
        for name, sols in results.items():
            s = sols[i]
            both = s.ok and r.ok
            gap = (s.cost - r.cost) / max(abs(r.cost), 1e-9) if both else None
            dev = float(np.linalg.norm(s.u[0] - r.u[0])) if both else None
            rows.append(
                {
                    "instance": i,
                    "backend": name,
                    "status": s.status,
                    "solved": int(s.ok),
                    "cost": s.cost,
                    "lower_bound": s.lower_bound,
                    "solve_ms": s.solve_ms,
                    "iterations": s.iterations,
                    "z_violation_m": s.z_violation,
                    "cost_gap_vs_ipopt": gap,
                    "u1_dev_vs_ipopt_m": dev,
                }
            )
    return rows


def run_bench(
    instances: int,
    seed: int,
    horizon: int = 4,
    z_bounds: str = "hard",
    scaling: bool = True,
    scaling_instances: int = 40,
    progress: bool = True,
    qp_solvers: list[str] | None = None,
) -> dict[str, Any]:
    """The whole benchmark; returns the ``bench.json`` document, with the per-instance rows
    (:func:`instance_rows`) under ``instance_rows`` (written by :func:`write_bench` as
    ``bench_instances.csv``, not into ``bench.json``).

    ``qp_solvers`` adds the QP families on those QP solvers (default: DAQP, the persistent
    active-set engine; the one-shot qpsolvers paths are slow and opt-in).
    """
    if instances < 1:
        raise ValueError("--instances must be at least 1")
    rng = np.random.default_rng(seed)
    insts = [random_instance(rng, horizon) for _ in range(instances)]
    names = BENCH_BACKENDS + qp_variants(["daqp"] if qp_solvers is None else qp_solvers)
    results = solve_all(insts, names, z_bounds, progress=progress)
    doc: dict[str, Any] = {
        "instances": instances,
        "seed": seed,
        "horizon": horizon,
        "z_bounds": z_bounds,
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "provenance": provenance(),
        "backends": summarize(results),
        "instances_csv": "bench_instances.csv",
        "instance_rows": instance_rows(results),
    }
    if scaling:
        table: dict[str, dict[str, float]] = {}
        for N in SCALING_HORIZONS:
            r = np.random.default_rng(seed + 1000 * N)
            ins = [random_instance(r, N) for _ in range(scaling_instances)]
            names = ["alip-qp"] if N == 1 else []
            names += BENCH_BACKENDS
            res = solve_all(ins, names, z_bounds, progress=progress, desc=f"N={N}")
            table[str(N)] = {n: float(np.median([s.solve_ms for s in v])) for n, v in res.items()}
        doc["scaling_median_ms"] = table
    return doc


def format_table(doc: dict[str, Any]) -> str:
    """Human-readable summary of a ``bench.json`` document."""
    lines = [
        f"{doc['instances']} instances, N = {doc['horizon']}, z bounds {doc['z_bounds']}",
        f"{'backend':22s} {'median ms':>9s} {'p99 ms':>8s} {'x faster':>8s} {'solved':>6s} "
        f"{'gap med':>9s} {'gap max':>9s} {'gap<1e-4':>8s} {'du1 max m':>9s} {'LB excess':>9s}",
    ]

    def f(v, fmt="{:9.2e}"):
        return fmt.format(v) if v is not None else f"{'-':>9s}"

    for name, e in doc["backends"].items():
        lb = e.get("lower_bound_excess_vs_ipopt", {}).get("max")
        lines.append(
            f"{name:22s} {e['median_ms']:9.3f} {e['p99_ms']:8.3f} {e['speedup_vs_ipopt']:8.1f} "
            f"{e['solved']:6.2f} {f(e['cost_gap_vs_ipopt']['median'])} "
            f"{f(e['cost_gap_vs_ipopt']['max'])} {f(e['gap_below_1e-4'], '{:8.2f}')} "
            f"{f(e['u1_dev_vs_ipopt_m']['max'])} {f(lb)}"
        )
    if "scaling_median_ms" in doc:
        table = doc["scaling_median_ms"]
        names = list(table[str(SCALING_HORIZONS[-1])])
        lines.append("")
        lines.append("median solve time (ms) against horizon N")
        lines.append(f"{'backend':22s} " + " ".join(f"{'N=' + n:>8s}" for n in table))
        for name in ["alip-qp", *names]:
            row = [table[n].get(name) for n in table]
            if all(v is None for v in row):
                continue
            lines.append(
                f"{name:22s} "
                + " ".join(f"{v:8.3f}" if v is not None else f"{'-':>8s}" for v in row)
            )
    return "\n".join(lines)


def write_bench(doc: dict[str, Any], out_dir: str | Path) -> Path:
    """Write ``bench.json`` (the document without its ``instance_rows``), ``bench.txt`` and,
    when the document has them, ``bench_instances.csv`` (one row per instance and backend;
    empty cells: no value); returns the ``bench.json`` path."""
    from footstep_opt.episode import json_safe, write_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = doc.get("instance_rows")
    if rows is not None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=INSTANCE_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows({k: _csv(v) for k, v in r.items()} for r in rows)
        write_atomic(out / "bench_instances.csv", buf.getvalue())
    path = out / "bench.json"
    summary = {k: v for k, v in doc.items() if k != "instance_rows"}
    path.write_text(json.dumps(json_safe(summary), indent=2))
    (out / "bench.txt").write_text(format_table(doc) + "\n")
    return path


def _csv(v: Any) -> Any:
    """A CSV cell: None and non-finite floats empty, floats at full precision."""
    if v is None:
        return ""
    if isinstance(v, float | np.floating):
        return repr(float(v)) if np.isfinite(v) else ""
    return v
