"""What decides whether the MPC survives the pushes it can survive, on ROM tuning courses.

Each candidate planner setting walks the declared tuning set: Profile II, seeds 1000-1099,
``random:2:25:100`` (the scored push sweep's pushes, drawn from seeds no result uses), in
the ROM with zero ankle torque. Every episode is judged by the recoverability oracle
(:func:`footstep_opt.analysis.recovery.classify_episode`); the figure of merit is the
success among the episodes recoverable after every push, the count of episodes that lost a
recoverable state beside it. Settings: the horizon (2, 4, 6), the z bounds (soft, hard),
the step weight base (the default 0.5 against the paper's 10) and the ALIP-QP baseline.

Rule (fixed before running): the planner's default stays unless a setting loses fewer
recoverable episodes on the tuning set. The study reads no scored course and fits nothing
else.

Usage: ``python -m footstep_studies.push_recovery_tuning OUT.json [--seeds 1000:1100]
[--workers 2]`` (about 3 min per setting on one core). Feeds docs/recovery.md.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

from footstep_opt.analysis.recovery import LOST, classify_episode
from footstep_opt.experiments.spec import EpisodeSpec, prepare, run_episode
from footstep_opt.experiments.sweep import parse_seeds

PUSHES = "random:2:25:100"
BASE = EpisodeSpec(sim="rom", profile="II", planner="mpc", backend="ipopt", pushes=PUSHES)
SETTINGS: dict[str, EpisodeSpec] = {
    "default (N=4, soft, base 0.5)": BASE,
    "N=2": replace(BASE, horizon=2),
    "N=6": replace(BASE, horizon=6),
    "hard z bounds": replace(BASE, z_bounds="hard"),
    "step weight base 10 (the paper's)": replace(BASE, beta_base=10.0),
    "ALIP-QP (tuned)": replace(BASE, planner="qp"),
}
"""The candidate settings: every other option at its default."""


def judge(spec: EpisodeSpec) -> dict[str, object]:
    """One tuning episode and the oracle's reading of it."""
    ep = prepare(spec)
    res = run_episode(ep)
    rec = classify_episode(ep.course, res.calls, res.summary, ep.params)
    return {
        "seed": spec.seed,
        "completed": bool(res.summary["completed"]),
        "recoverable": rec.recoverable,
        "lost": rec.label == LOST,
        "lost_reason": rec.lost_reason,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="output JSON")
    ap.add_argument("--seeds", default="1000:1100", help="tuning seeds A:B")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    if any(s < 1000 for s in seeds):
        ap.error("tuning seeds start at 1000: seeds below are scored courses")
    doc: dict[str, object] = {"pushes": PUSHES, "seeds": args.seeds, "settings": {}}
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for name, spec in SETTINGS.items():
            rows = list(pool.map(judge, [replace(spec, seed=s) for s in seeds]))
            rec = [r for r in rows if r["recoverable"] is True]
            done = sum(bool(r["completed"]) for r in rec)
            out = {
                "episodes": len(rows),
                "completed": sum(bool(r["completed"]) for r in rows),
                "recoverable": len(rec),
                "completed_recoverable": done,
                "lost": sum(bool(r["lost"]) for r in rows),
                "unknown": sum(r["recoverable"] is None for r in rows),
                "lost_reasons": sorted({str(r["lost_reason"]) for r in rows if r["lost"]}),
            }
            doc["settings"][name] = out  # type: ignore[index]
            print(
                f"{name:36s} completed {out['completed']}/{out['episodes']}, among recoverable "
                f"{done}/{len(rec)}, lost {out['lost']}, unknown {out['unknown']}",
                flush=True,
            )
    with open(args.out, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
