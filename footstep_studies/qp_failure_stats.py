"""Success and failing stone per planner variant from sweep CSVs (ALIP-QP against ALIP-MPC).

Usage: python -m footstep_studies.qp_failure_stats DIR/episodes.csv [...]

Per (profile, planner and horizon, QP weights, QP target, ankle strategy): episodes,
completed, and the failing stone (``failure.step``, the 1-based stone of the failed step; a
completed episode counts as n_stones + 1) as median and quartiles, and the fraction of
episodes that reach stone 14 (fail there or later, or complete: at least as far as the
paper's ALIP-QP on Profile II). Feeds the ALIP-QP tables of docs/baseline.md and
docs/results.md.
"""

import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from footstep_opt.episode import read_bool
from footstep_opt.experiments.sweep import completed, failure_step, read_rows


def main(paths: list[str]) -> str:
    groups: dict[tuple, list[float]] = defaultdict(list)
    done: dict[tuple, int] = defaultdict(int)
    for path in paths:
        for r in read_rows(Path(path)):
            if r.get("error"):
                continue
            key = (
                r["profile"],
                f"{r['planner']} N={r['horizon']}",
                r.get("qp_weights") or "-",
                r.get("qp_target") or "-",
                "on" if read_bool(r.get("ankle")) else "off",
            )
            step = failure_step(r)
            if completed(r):
                stone = float(r["steps_total"]) + 1
                done[key] += 1
            else:
                stone = float(step) if step is not None else np.nan
            groups[key].append(stone)
    lines = [
        "| profile | planner | QP weights | QP target | ankle | episodes | completed | failing "
        "stone median [q1, q3] | reach stone 14 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(groups):
        s = np.asarray(groups[key])
        q1, med, q3 = np.nanpercentile(s, [25, 50, 75])
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {key[4]} | {len(s)} | {done[key]} | "
            f"{med:g} [{q1:g}, {q3:g}] | {np.mean(s >= 14):.2f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    print(main(sys.argv[1:]))
