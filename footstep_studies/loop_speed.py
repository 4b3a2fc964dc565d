"""Real-time factor of the MuJoCo loop alone on flat ground, for one or more code trees.

Usage::

    python -m footstep_studies.loop_speed --out DIR [--rounds R (3)] [--L 0.3]
        [--tree NAME=PATH ...]

Runs ``footstep-opt run --sim mujoco --profile flat --planner mpc --backend ipopt`` (the
command of the real-time criterion, docs/loops.md) once per tree and round, the trees alternated
within each round so that a change in the machine's speed falls on all of them alike. A
tree is a source checkout (at the commit to measure) put first on
``PYTHONPATH``; without ``--tree`` the installed package is measured. Each episode runs in
its own process from ``DIR`` (not from a source tree, whose package would shadow the
path).

Prints, per tree, the real-time factor (median, min, max over the rounds), the median wall
time per 1 ms tick and its parts (``summary.json``'s ``timing_us_per_tick``), and the ratio
of its median real-time factor to the first tree's: the figure that carries over to a
machine of another speed. Writes ``DIR/loop_speed.json``. A machine shared with other work
gives meaningless absolute figures: run it alone. Feeds docs/loops.md (the loop's
real-time factor and its per-tick parts).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

PARTS = (
    "sim", "contacts", "estimation", "command", "qp_build", "qp_solve", "planner", "checks",
    "monitor", "other", "total",
)  # fmt: skip
"""``timing_us_per_tick`` parts, in the loop's order (a tree without a part prints nan)."""


def parse_tree(text: str) -> tuple[str, Path | None]:
    """``NAME=PATH`` (a source tree) or ``NAME`` alone (the installed package)."""
    name, _, path = text.partition("=")
    if not name:
        raise argparse.ArgumentTypeError(f"tree must be NAME=PATH, got {text!r}")
    if not path:
        return name, None
    p = Path(path).resolve()
    if not (p / "footstep_opt" / "__init__.py").is_file():
        raise argparse.ArgumentTypeError(f"{p} has no footstep_opt package")
    return name, p


def run_once(tree: Path | None, out: Path, L: float | None) -> dict:
    """One flat episode with ``tree`` first on the path; its ``summary.json``."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tree), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
    # the console script's entry point, which older trees (a cli module) have as well
    entry = "import sys; from footstep_opt.cli import main; sys.exit(main())"
    cmd = [sys.executable, "-c", entry, "run", "--sim", "mujoco"]
    cmd += ["--profile", "flat", "--planner", "mpc", "--backend", "ipopt", "--out", str(out)]
    if L is not None:
        cmd += ["--L", str(L)]
    proc = subprocess.run(cmd, cwd=out.parent, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return json.loads((out / "summary.json").read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--L", type=float, default=None, help="step length, m (default: flat's)")
    ap.add_argument("--tree", type=parse_tree, action="append", default=None)
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    trees = args.tree or [("installed", None)]
    names = [n for n, _ in trees]
    if len(set(names)) != len(names):
        ap.error("tree names must differ")
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, list[dict]] = {n: [] for n in names}
    for r in range(args.rounds):
        for name, tree in trees:
            s = run_once(tree, out / f"{name}_{r}", args.L)
            t = s.get("timing_us_per_tick", {})
            runs[name].append({"realtime_factor": s["realtime_factor"], **t})
            print(
                f"round {r + 1}/{args.rounds} {name}: real-time factor "
                f"{s['realtime_factor']:.3f}, {t.get('total', float('nan')):.0f} us/tick",
                file=sys.stderr,
                flush=True,
            )
    base = float(np.median([x["realtime_factor"] for x in runs[names[0]]]))
    table = {}
    print(f"| tree | real-time factor median (min-max) | ratio to {names[0]} | "
          + " | ".join(f"{p} (us)" for p in PARTS) + " |")  # fmt: skip
    print("|---|---|---|" + "---|" * len(PARTS))
    for name in names:
        rtf = np.array([x["realtime_factor"] for x in runs[name]])
        parts = {p: float(np.median([x.get(p, np.nan) for x in runs[name]])) for p in PARTS}
        med = float(np.median(rtf))
        table[name] = {
            "realtime_factor": {"median": med, "min": float(rtf.min()), "max": float(rtf.max())},
            "ratio": med / base,
            "us_per_tick_median": parts,
            "runs": runs[name],
        }
        print(
            f"| {name} | {med:.3f} ({rtf.min():.3f}-{rtf.max():.3f}) | {med / base:.2f} | "
            + " | ".join(f"{parts[p]:.0f}" for p in PARTS)
            + " |"
        )
    meta = {"rounds": args.rounds, "L": args.L, "trees": {n: str(p) for n, p in trees}}
    (out / "loop_speed.json").write_text(json.dumps({**meta, "trees_measured": table}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
