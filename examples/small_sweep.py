"""A small reduced-order sweep, read back with pandas (or the csv module without it).

Run: ``python examples/small_sweep.py [OUT_DIR]``. Two backends on Profile II, 4 seeds,
4 stones each: writes ``OUT_DIR/episodes.csv`` (one row per episode) and
``OUT_DIR/aggregate.json`` (docs/outputs.md), then prints the success rate and the median
RMSE per backend from the CSV. The same sweep from the command line::

    footstep-opt sweep --profile II --backend sqp-osqp,fixed-timing-osqp --seeds 0:4 \\
        --steps 4 --out OUT_DIR
"""

from __future__ import annotations

import csv
import statistics
import sys
import tempfile
from pathlib import Path

from footstep_opt import api


def main(out: Path) -> None:
    doc = api.sweep(out, profile="II", backend=["sqp-osqp", "fixed-timing-osqp"],
                    seeds=range(4), steps=4)  # fmt: skip
    print(f"{sum(g['episodes'] for g in doc['groups'])} episodes -> {out / 'episodes.csv'}")
    try:
        import pandas as pd
    except ImportError:
        pd = None
    if pd is not None:
        df = pd.read_csv(out / "episodes.csv")
        df["completed"] = df["completed"].astype(str).isin(["True", "1", "true"])
        table = df.groupby("backend").agg(
            episodes=("seed", "size"), success=("completed", "mean"), rmse_m=("rmse_m", "median")
        )
        print(table.to_string())
        return
    with (out / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    print("backend            episodes  success  rmse_m (median)")
    for b in sorted({r["backend"] for r in rows}):
        rs = [r for r in rows if r["backend"] == b]
        ok = [r["completed"] in ("True", "1", "true") for r in rs]
        rmse = [float(r["rmse_m"]) for r in rs if r["rmse_m"]]
        med = f"{statistics.median(rmse):.4f}" if rmse else "-"
        print(f"{b:<18} {len(rs):>8}  {sum(ok) / len(rs):>7.2f}  {med}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()))
