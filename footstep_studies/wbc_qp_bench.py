"""The whole-body QP's solver benchmark, on QPs logged from the MuJoCo loop itself.

Usage::

    python -m footstep_studies.wbc_qp_bench --out DIR [--profile II] [--seed 0]
        [--ticks 6000] [--every 10]

Walks one MuJoCo episode (ALIP-MPC, IPOPT, the shipped model and loop settings) with the
controller's QP log on (:attr:`footstep_opt.sim.wbc.WholeBodyController.qp_log`), keeps the
first ``--ticks`` ticks' QPs (single and double support, in DAQP's form: simple bounds
on the force variables, then the rows), and solves every one with each candidate:

* ``daqp, core first``: DAQP on the core QP, then on the whole QP when the core's solution
  breaks a torque-limit or friction row;
* ``last active set, else daqp``: the controller's own solve: the QP solved on the last
  solution's active set (per contact set, in the log's order) and kept when it passes the
  whole QP's optimality checks, else ``daqp, core first``
  (:mod:`footstep_opt.sim.active_set`);
* ``daqp, whole QP``: DAQP on the whole QP every tick;
* ``osqp, warm``: OSQP as the controller ran it before (sparse, one instance per contact
  set updated in place every tick, warm-started, tolerances 1e-4, at most 400
  iterations);
* ``proxqp dense, warm``: ProxSuite's dense ProxQP, one instance per contact set, warm
  started from the previous tick's solution (tolerance 1e-6);
* ``piqp dense``, ``quadprog``: cold, set up every tick.

Each candidate gets the QP in its own form (converted before the clock starts), and the
clock covers the calls that update and solve. Prints per candidate the median and 99th
percentile of that wall time per tick, the ticks it failed, and how far its
solution is from OSQP's at tolerances 1e-10 (on every ``--every``-th QP: the largest
difference in the accelerations, rad/s^2 or m/s^2, and in the corner forces, N, and the
largest relative cost excess). Writes ``DIR/wbc_qp_bench.json``. Timings depend on the
machine and its load: read the ratios to the first row. Feeds docs/loops.md#the-whole-body-qp.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

import footstep_opt.sim.loop as loop
from footstep_opt.alip import ALIPParams
from footstep_opt.experiments.spec import EpisodeSpec, course_for
from footstep_opt.planner import make_planner
from footstep_opt.sim.active_set import (
    ActiveSetWork,
    solve_on_active_set,
    state_from_multipliers,
)
from footstep_opt.sim.calibration import MASS, load_model
from footstep_opt.sim.wbc import DUAL_TOL, FREE
from footstep_opt.sim.wbc_kernels import rows_violated


def log_qps(profile: str, seed: int, ticks: int) -> tuple[list[dict], dict]:
    """The first ``ticks`` whole-body QPs of one MuJoCo episode, and its summary."""
    model = load_model()
    params = ALIPParams(mass=MASS, height=model.alip_height)
    opts = loop.MujocoOptions(alip=params, dcm_height=model.dcm_height)
    course = course_for(EpisodeSpec(sim="mujoco", profile=profile, seed=seed))
    planner = make_planner("mpc", "ipopt", 4, params=params, step_model=model)
    log: list[dict] = []

    def hook(w) -> bool:
        if w.wbc.qp_log is None:
            w.wbc.qp_log = log
        return False

    summary = loop.run_mujoco_episode(course, planner, seed, options=opts, tick_hook=hook).summary
    return log[:ticks], summary


def _stacked(rec: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The QP's constraints as one matrix ``[I_nf 0; A]`` with bounds (inf for free)."""
    nf, n = rec["nf"], rec["H"].shape[0]
    C = np.vstack([np.eye(n)[:nf], rec["A"]])
    lo = np.where(rec["bl"] <= -FREE, -np.inf, rec["bl"])
    up = np.where(rec["bu"] >= FREE, np.inf, rec["bu"])
    return C, lo, up


def reference(rec: dict) -> np.ndarray | None:
    """OSQP at tolerances 1e-10 (cold, polished): the benchmark's reference solution."""
    C, lo, up = _stacked(rec)
    s = osqp.OSQP()
    P = sp.csc_matrix(np.triu(rec["H"]))
    s.setup(P, rec["f"], sp.csc_matrix(C), lo, up, eps_abs=1e-10, eps_rel=1e-10,
            max_iter=200000, polishing=True, verbose=False)  # fmt: skip
    r = s.solve()
    return r.x if r.info.status == "solved" else None


class DaqpCoreFirst:
    """The controller's solve: the core QP, then the whole QP if a dropped row breaks."""

    name = "daqp, core first"

    def prepare(self, rec: dict) -> tuple:
        k = rec["nf"] + rec["m_core"]
        H, f, A, bu, bl, sense = (rec[key] for key in ("H", "f", "A", "bu", "bl", "sense"))
        core = (H, f, A[: rec["m_core"]], bu[:k], bl[:k], sense[:k])
        return core, (H, f, A, bu, bl, sense), (rec["nf"], rec["m_core"], A.shape[0])

    def solve(self, data: tuple) -> np.ndarray | None:
        return self.solve_with_multipliers(data)[0]

    @staticmethod
    def solve_with_multipliers(data: tuple) -> tuple[np.ndarray | None, np.ndarray, int]:
        """The solution (None: failed), DAQP's multipliers and how many constraints they
        cover (the core's, or the whole QP's)."""
        core, whole, (nf, m_core, m) = data
        x, _, flag, info = daqp.solve(*core)
        _, _, A, bu, bl, _ = whole
        if flag >= 1 and not rows_violated(A, x, bl, bu, nf, m_core, m, 1e-6):
            return x, info["lam"], nf + m_core
        x, _, flag, info = daqp.solve(*whole)
        return (x if flag >= 1 else None), info["lam"], nf + m


class ActiveSetGuess:
    """The controller's solve: the last solution's active set (per contact set) first,
    accepted when it passes the optimality checks; else DAQP, core first, whose active set
    is the next guess."""

    name = "last active set, else daqp (the controller's)"

    def __init__(self) -> None:
        self.work: dict[tuple[int, int], ActiveSetWork] = {}
        self.fallback = DaqpCoreFirst()

    def prepare(self, rec: dict) -> tuple:
        key = (rec["nf"], rec["A"].shape[0])
        if key not in self.work:
            self.work[key] = ActiveSetWork(rec["H"].shape[0], rec["nf"], rec["A"].shape[0])
        return rec, self.work[key], self.fallback.prepare(rec)

    def solve(self, data: tuple) -> np.ndarray | None:
        rec, w, fb = data
        nf, m = rec["nf"], rec["A"].shape[0]
        if solve_on_active_set(
            rec["H"], rec["f"], rec["A"], rec["bl"], rec["bu"], rec["sense"], nf, m, w.state,
            1e-6, DUAL_TOL, w.x, w.lam, w.Lq, w.Y, w.S, w.rhs, w.w, w.v, w.idx,
        ):  # fmt: skip
            return w.x
        x, lam, k = self.fallback.solve_with_multipliers(fb)
        if x is not None:
            state_from_multipliers(lam, rec["sense"], k, w.state)
        return x


class DaqpWhole:
    name = "daqp, whole QP"

    def prepare(self, rec: dict) -> tuple:
        return tuple(rec[key] for key in ("H", "f", "A", "bu", "bl", "sense"))

    def solve(self, data: tuple) -> np.ndarray | None:
        x, _, flag, _ = daqp.solve(*data)
        return x if flag >= 1 else None


class OsqpWarm:
    """One persistent OSQP per contact set (its dense pattern), values updated in place."""

    name = "osqp, warm (eps 1e-4)"

    def __init__(self) -> None:
        self.solvers: dict[int, tuple[Any, tuple[np.ndarray, np.ndarray]]] = {}

    def prepare(self, rec: dict) -> tuple:
        C, lo, up = _stacked(rec)
        n = rec["H"].shape[0]
        key = rec["nf"]
        if key not in self.solvers:
            iu = np.triu_indices(n)
            order = np.lexsort((iu[0], iu[1]))  # CSC order of the dense upper triangle
            P = sp.csc_matrix((np.ones(len(iu[0])), iu), shape=(n, n))
            s = osqp.OSQP()
            s.setup(P, rec["f"], sp.csc_matrix(np.ones_like(C)), lo, up, eps_abs=1e-4,
                    eps_rel=1e-4, max_iter=400, polishing=False, warm_starting=True,
                    adaptive_rho=True, check_termination=10, verbose=False)  # fmt: skip
            self.solvers[key] = (s, (iu[0][order], iu[1][order]))
        s, (pr, pc) = self.solvers[key]
        return s, rec["H"][pr, pc], C.T.ravel(), rec["f"], lo, up

    def solve(self, data: tuple) -> np.ndarray | None:
        s, Px, Ax, q, lo, up = data
        s.update(Px=Px, Ax=Ax, q=q, l=lo, u=up)
        r = s.solve()
        return r.x if r.info.status in ("solved", "solved inaccurate") else None


class ProxqpWarm:
    """ProxSuite's dense ProxQP, one instance per contact set, warm started."""

    name = "proxqp dense, warm"

    def __init__(self) -> None:
        from proxsuite import proxqp

        self.proxqp = proxqp
        self.qps: dict[int, Any] = {}

    def prepare(self, rec: dict) -> tuple:
        C, lo, up = _stacked(rec)
        lo, up = np.maximum(lo, -1e20), np.minimum(up, 1e20)
        key = rec["nf"]
        if key not in self.qps:
            qp = self.proxqp.dense.QP(C.shape[1], 0, C.shape[0])
            qp.settings.eps_abs = 1e-6
            qp.settings.initial_guess = self.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(rec["H"], rec["f"], None, None, C, lo, up)
            self.qps[key] = qp
        return self.qps[key], rec["H"], rec["f"], C, lo, up

    def solve(self, data: tuple) -> np.ndarray | None:
        qp, H, g, C, lo, up = data
        qp.update(H=H, g=g, C=C, l=lo, u=up)
        qp.solve()
        ok = qp.results.info.status == self.proxqp.QPSolverOutput.PROXQP_SOLVED
        return qp.results.x.copy() if ok else None


class PiqpDense:
    name = "piqp dense, cold"

    def prepare(self, rec: dict) -> tuple:
        C, lo, up = _stacked(rec)
        eq = np.isfinite(lo) & (lo == up)
        return rec["H"], rec["f"], C[eq], lo[eq], C[~eq], lo[~eq], up[~eq]

    def solve(self, data: tuple) -> np.ndarray | None:
        import piqp

        s = piqp.DenseSolver()
        s.settings.verbose = False
        s.setup(*data)
        return s.result.x.copy() if s.solve() == piqp.PIQP_SOLVED else None


class Quadprog:
    name = "quadprog, cold"

    def prepare(self, rec: dict) -> tuple:
        C, lo, up = _stacked(rec)
        eq = np.isfinite(lo) & (lo == up)
        fl, fu = np.isfinite(lo) & ~eq, np.isfinite(up) & ~eq
        G = np.vstack([C[eq], C[fl], -C[fu]]).T.copy()
        b = np.concatenate([lo[eq], lo[fl], -up[fu]])
        return rec["H"], -rec["f"], G, b, int(eq.sum())

    def solve(self, data: tuple) -> np.ndarray | None:
        import quadprog

        try:
            return quadprog.solve_qp(*data)[0]
        except ValueError:
            return None


def qp_cost(rec: dict, x: np.ndarray) -> float:
    """``0.5 x'Hx + f'x`` of the logged QP ``rec``."""
    return float(0.5 * x @ rec["H"] @ x + rec["f"] @ x)


CANDIDATES = (
    DaqpCoreFirst, ActiveSetGuess, DaqpWhole, OsqpWarm, ProxqpWarm, PiqpDense, Quadprog,
)  # fmt: skip


def bench(log: list[dict], every: int) -> list[dict]:
    """Each candidate's timing and accuracy on ``log`` (see the module docstring)."""
    refs = {i: reference(log[i]) for i in range(0, len(log), every)}
    rows = []
    for cls in CANDIDATES:
        cand = cls()
        times, fails = [], 0
        dq, df, dc = 0.0, 0.0, 0.0
        for i, rec in enumerate(log):
            data = cand.prepare(rec)  # each solver's own form of the QP, not timed
            t0 = time.perf_counter()
            x = cand.solve(data)
            times.append(time.perf_counter() - t0)
            if x is None or not np.all(np.isfinite(x)):
                fails += 1
                continue
            xr = refs.get(i)
            if xr is not None:
                nf = rec["nf"]
                dq = max(dq, float(np.abs(x[nf:] - xr[nf:]).max()))
                df = max(df, float(np.abs(x[:nf] - xr[:nf]).max(initial=0.0)))
                c, cr = qp_cost(rec, x), qp_cost(rec, xr)
                dc = max(dc, (c - cr) / max(abs(cr), 1e-12))
        t = 1e6 * np.asarray(times)
        rows.append({
            "solver": cand.name, "median_us": float(np.median(t)),
            "p99_us": float(np.percentile(t, 99)), "failed": fails,
            "max_dqdd": dq, "max_df_N": df, "max_rel_cost_excess": dc,
        })  # fmt: skip
    return rows


def table(rows: list[dict], n: int, n_ref: int) -> str:
    """The Markdown table of :func:`bench`'s rows."""
    base = rows[0]["median_us"]
    lines = [
        f"{n} logged QPs; accuracy against OSQP at 1e-10 on {n_ref} of them",
        "",
        "| solver | median (us) | p99 (us) | median / first row | failed | max dqdd | "
        "max df (N) | max rel. cost excess |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['solver']} | {r['median_us']:.0f} | {r['p99_us']:.0f} | "
            f"{r['median_us'] / base:.1f} | {r['failed']} | {r['max_dqdd']:.1e} | "
            f"{r['max_df_N']:.1e} | {r['max_rel_cost_excess']:.1e} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--profile", default="II", help="course profile (default II)")
    ap.add_argument("--seed", type=int, default=0, help="course seed (default 0)")
    ap.add_argument("--ticks", type=int, default=6000, help="QPs kept (default 6000)")
    ap.add_argument("--every", type=int, default=10, help="reference on every N-th QP (10)")
    a = ap.parse_args()
    if a.ticks < 1 or a.every < 1:
        ap.error("--ticks and --every must be positive")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    log, summary = log_qps(a.profile, a.seed, a.ticks)
    print(f"logged {len(log)} QPs ({a.profile} seed {a.seed}: completed {summary['completed']})")
    rows = bench(log, a.every)
    n_ref = len(range(0, len(log), a.every))
    text = table(rows, len(log), n_ref)
    print(text)
    doc = {"profile": a.profile, "seed": a.seed, "qps": len(log), "every": a.every,
           "rows": rows, "provenance": summary.get("provenance")}  # fmt: skip
    (out / "wbc_qp_bench.json").write_text(json.dumps(doc, indent=2))
    print(f"-> {out / 'wbc_qp_bench.json'}")


if __name__ == "__main__":
    main()
