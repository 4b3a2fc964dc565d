"""Completed tuning episodes against the MPC's step weight base (ROM).

The study's output comes from :mod:`footstep_studies.planner_beta`.

Usage: ``python -m footstep_studies.plot_beta STUDY.json [STUDY.json ...] OUT_PREFIX`` (writes
``OUT_PREFIX.png`` and ``.pdf``; several study files are merged, a base measured twice keeps
its last row). Draws the figure of docs/decisions.md, "The step weight base".
"""

from __future__ import annotations

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SETS = (("pushed", "Profile II, 2 random pushes 25-100 N"),
        ("straight", "L = 0.4, W = 0, 2 random pushes 50-100 N"),
        ("unpushed", "Profile II, no push"))  # fmt: skip


def main(paths: list[str], out: str) -> None:
    rows: dict[float, dict] = {}
    for p in paths:
        with open(p) as f:
            for r in json.load(f)["rows"]:
                rows[float(r["beta_base"])] = r
    bases = sorted(rows)
    n = 40  # seeds 1000-1039 per set
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for key, label in SETS:
        ax.plot(bases, [rows[b][key] / n for b in bases], marker="o", label=label)
    ax.axvline(10.0, color="0.6", ls=":", lw=1)
    ax.text(10.0, 0.02, " paper", color="0.4", fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("step weight base B  (beta^k = B^(4-k))")
    ax.set_ylabel("completed (40 tuning seeds each)")
    ax.set_ylim(0, 1.05)
    ax.set_title("ALIP-MPC (IPOPT) in the ROM: step weights on tuning courses", fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(f"{out}.{ext}", dpi=150)
    print(f"{out}.png {out}.pdf")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1:-1], sys.argv[-1])
