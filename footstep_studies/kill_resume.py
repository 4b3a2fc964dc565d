"""Kill a running sweep with SIGKILL at random moments, resume it each time, and compare
with an uninterrupted sweep: every episode exactly once, the same aggregate.

    python -m footstep_studies.kill_resume --kills 20 --seeds 60 --out runs/kill_resume

A small fast reduced-order sweep (Profile II, ALIP-MPC on ``sqp-osqp``, the first 2 stones,
seeds ``0..seeds-1``) runs as ``python -m footstep_opt.cli sweep ...`` in a subprocess; once
it has written a new row, it is killed after a further random time in ``[min_s, max_s]`` s
(uniform, seeded by ``--seed``: a moment inside the episodes, not inside the interpreter's
start-up, whatever the machine's speed), then started again on the same directory,
``--kills`` times, and finally run to the end. The
uninterrupted reference sweep runs in ``OUT/reference``. The aggregates are compared
without their wall-time fields (``solve_ms_median``, ``solve_ms_p99``: solve times differ
between any two runs); every other field must be identical. Exit status 0 when they are.
Feeds the resume guarantee of docs/outputs.md, "`sweep`: `episodes.csv`";
``tests/test_sweep_crash.py`` runs it with 3 kills.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

TIMING = ("solve_ms_median", "solve_ms_p99")


def _cmd(out: Path, seeds: int, steps: int, backend: str) -> list[str]:
    return [
        sys.executable, "-m", "footstep_opt.cli", "sweep", "--sim", "rom", "--profile", "II",
        "--planner", "mpc", "--backend", backend, "--steps", str(steps),
        "--seeds", f"0:{seeds}", "--workers", "1", "--out", str(out),
    ]  # fmt: skip


def _rows(out: Path) -> list[dict[str, str]]:
    from footstep_opt.experiments.sweep import read_rows

    return read_rows(out / "episodes.csv")


def _strip(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return [{k: v for k, v in g.items() if k not in TIMING} for g in doc["groups"]]


def kill_and_resume(
    out: Path,
    kills: int = 20,
    seeds: int = 30,
    seed: int = 0,
    min_s: float = 0.0,
    max_s: float = 0.5,
    steps: int = 2,
    backend: str = "sqp-osqp",
    log=sys.stderr,
) -> dict[str, Any]:
    """Run the sweep into ``out`` with ``kills`` SIGKILLs, then to completion.

    Returns
    -------
    dict
        ``kills`` (processes killed while running), ``rows_at_kill`` (complete rows in
        ``episodes.csv`` after each kill), ``torn_repairs`` (resumes that dropped a torn
        last row), ``stale_locks`` (resumes that took over the killed sweep's lock).
    """
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    rng = random.Random(seed)
    env = dict(os.environ)
    report: dict[str, Any] = {"kills": 0, "rows_at_kill": [], "torn_repairs": 0, "stale_locks": 0}
    err_path = out.parent / f".{out.name}.stderr"
    out.parent.mkdir(parents=True, exist_ok=True)

    def scan() -> None:
        text = err_path.read_text(errors="replace") if err_path.exists() else ""
        report["torn_repairs"] += text.count("torn last row")
        report["stale_locks"] += text.count("stale lock")

    while report["kills"] < kills:
        with err_path.open("w") as ferr:
            n_before = len(_rows(out))
            if n_before >= seeds:
                print(f"every episode was written before kill {report['kills'] + 1}: "
                      "stop killing", file=log)  # fmt: skip
                break
            proc = subprocess.Popen(_cmd(out, seeds, steps, backend), stdout=subprocess.DEVNULL,
                                    stderr=ferr, env=env)  # fmt: skip
            wait = rng.uniform(min_s, max_s)
            # the random moment counts from the sweep's first new row: a kill inside the
            # interpreter's start-up would test nothing, and its length varies with the load
            while proc.poll() is None and len(_rows(out)) <= n_before:
                time.sleep(0.01)
            try:
                proc.wait(timeout=wait)
                finished = True
            except subprocess.TimeoutExpired:
                proc.kill()  # SIGKILL
                proc.wait()
                finished = False
        scan()
        if finished:
            if proc.returncode != 0:
                raise RuntimeError(f"sweep exited with {proc.returncode}: {err_path.read_text()}")
            print(f"the sweep finished before kill {report['kills'] + 1}; restarting it "
                  "on a fresh directory is not a resume: stop here", file=log)  # fmt: skip
            break
        report["kills"] += 1
        report["rows_at_kill"].append(len(_rows(out)))
        print(f"kill {report['kills']}/{kills} {wait:.2f} s after a new row: "
              f"{report['rows_at_kill'][-1]} rows", file=log)  # fmt: skip
    with err_path.open("w") as ferr:
        code = subprocess.run(_cmd(out, seeds, steps, backend), stdout=subprocess.DEVNULL,
                              stderr=ferr, env=env).returncode  # fmt: skip
    scan()
    if code != 0:
        raise RuntimeError(f"final resume exited with {code}: {err_path.read_text()}")
    err_path.unlink(missing_ok=True)
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=60, help="episodes (seeds 0..N-1)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    ap.add_argument("--min-s", type=float, default=0.0, help="kill delay after a new row, s")
    ap.add_argument("--max-s", type=float, default=0.5)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--backend", default="sqp-osqp")
    ap.add_argument("--out", default="runs/kill_resume")
    a = ap.parse_args(argv)
    out = Path(a.out)
    t0 = time.perf_counter()
    rep = kill_and_resume(out / "killed", a.kills, a.seeds, a.seed, a.min_s, a.max_s, a.steps,
                          a.backend)  # fmt: skip
    ref = out / "reference"
    if ref.exists():
        shutil.rmtree(ref)
    subprocess.run(_cmd(ref, a.seeds, a.steps, a.backend), check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    rows = _rows(out / "killed")
    seeds = sorted(int(r["seed"]) for r in rows)
    once = seeds == list(range(a.seeds))
    doc_k = json.loads((out / "killed" / "aggregate.json").read_text())
    doc_r = json.loads((ref / "aggregate.json").read_text())
    same = _strip(doc_k) == _strip(doc_r)
    print(f"kills: {rep['kills']} (rows after each: {rep['rows_at_kill']})")
    print(f"torn rows repaired on resume: {rep['torn_repairs']}; stale locks taken over: "
          f"{rep['stale_locks']}")  # fmt: skip
    print(f"episodes: {len(rows)} rows for {a.seeds} episodes; every episode exactly once: "
          f"{once}")  # fmt: skip
    print(f"aggregate identical to the uninterrupted sweep (wall-time fields aside): {same}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0 if (once and same and rep["kills"] == a.kills) else 1


if __name__ == "__main__":
    sys.exit(main())
