"""Sensitivity of the MuJoCo ankle strategy to its dead band and CoP limit.

Runs ALIP-MPC (IPOPT) with ``--ankle on`` on the push test (seed 0) and on Profile III
(seeds 0..S-1, the profile where the robot fails most) for each (band, limit) setting, in
parallel, and prints one Markdown row per setting: push test outcome, Profile III success,
RMSE median over completed episodes and the median time the ankle was active.

    python -m footstep_studies.ankle_band --seeds 10 --workers 2 --out runs/ankle_band

Writes ``DIR/ankle_band.csv`` (one row per episode) and ``DIR/ankle_band.md``. Feeds
docs/decisions.md, "The ankle strategy's dead band and CoP limit" (the shipped band and
limit).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from footstep_opt.experiments.spec import EpisodeSpec, run_spec

SETTINGS = [  # (band x, band y), (limit x, limit y), m
    ((0.01, 0.01), (0.06, 0.02)),
    ((0.03, 0.03), (0.06, 0.02)),
    ((0.05, 0.05), (0.06, 0.02)),
    ((0.03, 0.03), (0.03, 0.01)),
    ((0.03, 0.03), (0.09, 0.03)),
]


def _one(job: tuple[str, int, tuple, tuple]) -> dict:
    profile, seed, band, limit = job
    spec = EpisodeSpec(sim="mujoco", profile=profile, planner="mpc", seed=seed, ankle=True)
    s = run_spec(spec, ankle_options={"ankle_band": band, "cop_limit": limit}).summary
    return {
        "band_x": band[0],
        "band_y": band[1],
        "limit_x": limit[0],
        "limit_y": limit[1],
        "profile": profile,
        "seed": seed,
        "completed": s["completed"],
        "steps_completed": s["steps_completed"],
        "rmse_m": s["rmse_m"],
        "ankle_active_s": s["ankle_active_s"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="Profile III seeds 0..S-1")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/ankle_band")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [("push", 0, b, lim) for b, lim in SETTINGS]
    jobs += [("III", s, b, lim) for b, lim in SETTINGS for s in range(a.seeds)]
    rows = []
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        futs = [pool.submit(_one, j) for j in jobs]
        for i, f in enumerate(as_completed(futs), 1):
            rows.append(f.result())
            print(f"\r{i}/{len(jobs)} episodes", end="", file=sys.stderr)
    print(file=sys.stderr)
    with (out / "ankle_band.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| band x, y (mm) | CoP limit x, y (mm) | push test | Profile III success | "
        "III RMSE median (m) | III ankle active, median (s) |",
        "|---|---|---|---|---|---|",
    ]
    for band, lim in SETTINGS:
        mine = [r for r in rows if (r["band_x"], r["band_y"]) == band
                and (r["limit_x"], r["limit_y"]) == lim]  # fmt: skip
        push = next(r for r in mine if r["profile"] == "push")
        iii = [r for r in mine if r["profile"] == "III"]
        ok = [r for r in iii if r["completed"]]
        rmse = statistics.median(r["rmse_m"] for r in ok) if ok else float("nan")
        act = statistics.median(r["ankle_active_s"] for r in iii)
        p = "completed" if push["completed"] else f"failed ({push['steps_completed']} stones)"
        lines.append(
            f"| {band[0] * 1e3:.0f}, {band[1] * 1e3:.0f} | {lim[0] * 1e3:.0f}, "
            f"{lim[1] * 1e3:.0f} | {p} | {len(ok)}/{len(iii)} | {rmse:.4f} | {act:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    (out / "ankle_band.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
