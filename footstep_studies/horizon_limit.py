"""Failed planner calls against the horizon N: where the ``--horizon`` limit comes from.

    python -m footstep_studies.horizon_limit --horizons 16,24,28,32 --profile II --seed 1000

Runs the ALIP-MPC (IPOPT, the default options) on one reduced-order episode per N through
the library (the command line refuses N above ``footstep_opt.limits.MAX_HORIZON``) and
prints, per N, the failed planner calls out of the counted calls, whether the course was
completed, the RMSE and the median solve time. Feeds the horizon limit of docs/cli.md
("Limits"): the largest N whose calls all solve.
"""

from __future__ import annotations

import argparse
import sys


def measure(horizon: int, profile: str = "II", seed: int = 0, backend: str = "ipopt") -> dict:
    """One ROM episode at ``horizon``: ``{"N", "failures", "calls", "completed", "rmse_m",
    "solve_ms_median"}`` (m, ms)."""
    from footstep_opt.alip import ALIPParams
    from footstep_opt.planner import build_planner, planner_options
    from footstep_opt.rom import run_episode
    from footstep_opt.terrain import make_course

    planner = build_planner("mpc", backend, planner_options("mpc", horizon), ALIPParams())
    res = run_episode(make_course(profile, seed), planner, seed)
    s = res.summary
    return {
        "N": horizon,
        "failures": s["solver_failures"],
        "calls": res.planner_calls,
        "completed": s["completed"],
        "rmse_m": s["rmse_m"],
        "solve_ms_median": s["solve_ms"]["median"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", default="16,24,28,32", help="comma list of N")
    ap.add_argument("--profile", default="II", help="course (default II)")
    ap.add_argument(
        "--seed", type=int, default=1000, help="seed (default 1000: a tuning course)"
    )
    ap.add_argument("--backend", default="ipopt", help="MPC backend (default ipopt)")
    args = ap.parse_args(argv)
    print("| N | failed calls | completed | RMSE (m) | solve median (ms) |")
    print("|---|---|---|---|---|")
    for n in (int(x) for x in args.horizons.split(",")):
        m = measure(n, args.profile, args.seed, args.backend)
        rmse = "-" if m["rmse_m"] is None else f"{m['rmse_m']:.4f}"
        print(
            f"| {n} | {m['failures']}/{m['calls']} | {m['completed']} | {rmse} | "
            f"{m['solve_ms_median']:.2f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
