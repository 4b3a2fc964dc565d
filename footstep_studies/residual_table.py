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
from collections import defaultdict
from pathlib import Path

import numpy as np

from footstep_opt.episode import read_bool
from footstep_opt.experiments.sweep import completed, read_rows

BOUND_M = 0.01


def read(path: str) -> list[dict]:
    return [r for r in read_rows(Path(path)) if not r.get("error")]


def _res(r: dict) -> list[float] | None:
    """The per-axis model residual RMS (x, y) of a row, m (None when undefined)."""
    x, y = r.get("model_residual_rms_x_m"), r.get("model_residual_rms_y_m")
    return None if x in (None, "") or y in (None, "") else [float(x), float(y)]


def table(rows: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["planner"], r["profile"], "on" if read_bool(r["ankle"]) else "off")].append(r)
    lines = [
        "| planner | profile | ankle | completed | RMSE median (m) | residual median x / y (m) "
        f"| residual max x / y (m) | at or below {BOUND_M} m on both axes "
        "| residual pooled x / y (m, completed) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(groups):
        rs = groups[key]
        done = [r for r in rs if completed(r)]
        rmse = f"{np.median([float(r['rmse_m']) for r in done]):.4f}" if done else "-"
        res = np.array([_res(r) for r in rs if _res(r)], dtype=float).reshape(-1, 2)
        med, top = np.median(res, axis=0), res.max(axis=0)
        within = int(np.sum(np.all(res <= BOUND_M, axis=1)))
        pooled = "-"
        done_res = [r for r in done if _res(r)]
        if done_res:
            rr = np.array([_res(r) for r in done_res], dtype=float)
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
        if o is not None and (completed(o), o["rmse_m"]) != (completed(r), r["rmse_m"]):
            out.append(
                f"{key(r)}: completed {completed(r)} / {completed(o)}, RMSE {r['rmse_m']} / "
                f"{o['rmse_m']}, residual {_res(r)} / {_res(o)}"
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
