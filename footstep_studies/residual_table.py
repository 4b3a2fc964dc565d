"""Success, step error and model residual per group of a MuJoCo sweep (docs/results.md).

Usage: ``python -m footstep_studies.residual_table DIR/episodes.csv [--against OTHER.csv]``

Per (planner, profile, ankle strategy): completed episodes, the RMSE median of the completed
ones, the median and max of ``model_residual_rms_m`` per axis (m) and the number of
episodes at or below 0.01 m on both axes (the residual bound of docs/loops.md), and the
residual RMS pooled over every step of the completed episodes (from their RMS and step
counts: exact when, as on one profile, every completed episode has the same number of
steps). ``--against``: also list the
episodes (planner, profile, seed) whose outcome or RMSE differs between the two files, as
for a sweep with and without ``--ankle on``. Feeds the MuJoCo tables of docs/results.md.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict

import numpy as np

BOUND_M = 0.01


def read(path: str) -> list[dict]:
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if not r.get("error")]


def table(rows: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["planner"], r["profile"], "on" if r["spec_ankle"] == "True" else "off")].append(r)
    lines = [
        "| planner | profile | ankle | completed | RMSE median (m) | residual median x / y (m) "
        f"| residual max x / y (m) | at or below {BOUND_M} m on both axes "
        "| residual pooled x / y (m, completed) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(groups):
        rs = groups[key]
        done = [r for r in rs if r["completed"] == "True"]
        rmse = f"{np.median([float(r['rmse_m']) for r in done]):.4f}" if done else "-"
        res = np.array(
            [json.loads(r["model_residual_rms_m"]) for r in rs if r["model_residual_rms_m"]],
            dtype=float,
        ).reshape(-1, 2)
        med, top = np.median(res, axis=0), res.max(axis=0)
        within = int(np.sum(np.all(res <= BOUND_M, axis=1)))
        pooled = "-"
        done_res = [r for r in done if r["model_residual_rms_m"]]
        if done_res:
            rr = np.array([json.loads(r["model_residual_rms_m"]) for r in done_res], dtype=float)
            n = np.array([float(r["steps_completed"]) for r in done_res])
            pr = np.sqrt((n[:, None] * rr**2).sum(axis=0) / n.sum())
            pooled = f"{pr[0]:.4f} / {pr[1]:.4f}"
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {len(done)}/{len(rs)} | {rmse} | "
            f"{med[0]:.4f} / {med[1]:.4f} | {top[0]:.4f} / {top[1]:.4f} | {within}/{len(res)} "
            f"| {pooled} |"
        )
    return "\n".join(lines)


def differences(rows: list[dict], other: list[dict]) -> list[str]:
    """Episodes, by (planner, profile, seed), whose outcome or RMSE differs."""

    def key(r: dict) -> tuple:
        return (r["planner"], r["profile"], int(r["seed"]))

    theirs = {key(r): r for r in other}
    out = []
    for r in rows:
        o = theirs.get(key(r))
        if o is not None and (o["completed"], o["rmse_m"]) != (r["completed"], r["rmse_m"]):
            out.append(
                f"{key(r)}: completed {r['completed']} / {o['completed']}, RMSE {r['rmse_m']} / "
                f"{o['rmse_m']}, residual {r['model_residual_rms_m']} / {o['model_residual_rms_m']}"
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("episodes", help="a sweep's episodes.csv")
    ap.add_argument("--against", help="another sweep's episodes.csv: list the differences")
    a = ap.parse_args()
    rows = read(a.episodes)
    if not rows:
        ap.error(f"{a.episodes}: no episodes")
    print(table(rows))
    if a.against:
        diff = differences(rows, read(a.against))
        print(f"\n{len(diff)} episodes differ" + (":" if diff else ""))
        for line in diff:
            print(" ", line)


if __name__ == "__main__":
    main()
