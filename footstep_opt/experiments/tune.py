"""The ALIP-QP tuning protocol (``footstep-opt tune``): weights and target rule of the baseline.

The one-step ALIP-QP (``--planner qp``) is the paper's baseline, so its weights must be the
best a declared search finds, on courses that no result uses. The protocol:

Tuning set (:func:`tuning_set`; shares no course with any evaluation: Profile I is
L in {0.2, 0.4, 0.55} x W = +-0.15, the scored random profiles are seeds 0-199)
    * ``flat``: continuous ground, 20 steps of L = 0.3, W = 0;
    * constant stones, 32 each: L in {0.25, 0.35, 0.45} x W in {0, +-0.05, +-0.18};
    * Profile II seeds 1000-1049.
Grid (:data:`GRID`; weights of (z_x, z_y, sigma, u_x, u_y), the offset weight fixed at
    1000 as in Khadiv et al.'s ratio, since only ratios matter)
    * ``sigma``: weight on ``(sigma - sigma_des)^2``;
    * ``position``: weight on the step-position error (x and y alike);
    * ``lateral``: factor on the lateral offset and position weights (z_y, u_y);
    * ``target``: the DCM-offset target rule, ``stone`` or ``gait``.
Objective (:func:`score`), lexicographic
    1. episodes completed (more is better);
    2. mean fraction of stones reached (further is better; separates candidates that fail
       the same random courses);
    3. mean step-position RMSE over the completed episodes (lower is better).
Stages
    1. ROM screening: every grid point on the screening subset (flat, the 15 constant
       courses and Profile II seeds 1000-1009);
    2. ROM: the best ``keep`` (20) of the screening and the Khadiv-ratio weights on the
       whole tuning set (ranked on it);
    3. MuJoCo: the best ``confirm`` (3) ROM candidates and the Khadiv-ratio weights on
       ``flat``, a slanted course (L = 0.35, W = +0.05) and four sideways ones (L = 0.35,
       0.45 x W = +-0.18) (:data:`CONFIRM_COURSES`); the selection is the MuJoCo best of
       those (same objective), ties broken by the ROM rank.

Output ``DIR/alip_qp_tuned.json``: the selection (``selected.alpha``, ``selected.qp_target``),
the tuning set, the grid, the command and every candidate's scores. The packaged default
``footstep_opt/data/alip_qp_tuned.json`` is that file, unchanged. Episodes go through the
resumable sweep machinery (``DIR/rom/episodes.csv``, ``DIR/mujoco/episodes.csv``); every
candidate can be re-run by hand: ``footstep-opt run --planner qp --qp-weights A:B:C:D:E
--qp-target RULE``.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

from footstep_opt.experiments.spec import EpisodeSpec, prepare_all
from footstep_opt.planner import QP_ALPHA

OFFSET_WEIGHT = 1000.0
"""Weight of the DCM-offset error (z_x), fixed: the grid scales the others against it."""

GRID: dict[str, list] = {
    "sigma": [0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 5.0],
    "position": [1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0],
    "lateral": [1.0, 2.0],
    "target": ["stone", "gait"],
}
"""The search grid (7 x 7 x 2 x 2 = 196 candidates)."""

CONSTANT_L = (0.25, 0.35, 0.45)
CONSTANT_W = (0.0, 0.05, -0.05, 0.18, -0.18)
"""Lateral offsets per step (m) of the constant courses: straight and slightly slanted
gaits, and sideways gaits beyond the scored Profile I's +-0.15 (with W in {0, +-0.05}
alone no tuning course walks sideways)."""
RANDOM_SEEDS = range(1000, 1050)
SCREEN_SEEDS = 10
"""Profile II seeds (the first of :data:`RANDOM_SEEDS`) of the ROM screening stage."""
KEEP = 20
"""Screening survivors evaluated on the whole tuning set."""
CONFIRM_COURSES = (
    ("flat", None, None),
    ("I", 0.35, 0.05),
    ("I", 0.35, 0.18),
    ("I", 0.35, -0.18),
    ("I", 0.45, 0.18),
    ("I", 0.45, -0.18),
)
"""MuJoCo confirmation courses (profile, L, W): flat, a slanted course and the sideways
courses of the tuning set that Digit can walk (at L = 0.25 a 0.18 m sideways step crosses
the legs, for the ALIP-MPC too). With the first two alone every ROM finalist completed
both, and the selection then failed every sideways course on the robot
(docs/baseline.md)."""


def weights_label(alpha: tuple[float, ...]) -> str:
    """The ``--qp-weights`` spelling of explicit weights: ``A:B:C:D:E``."""
    return ":".join(f"{a:g}" for a in alpha)


def candidates(grid: dict[str, list] | None = None) -> list[dict[str, Any]]:
    """Grid points as ``{"alpha": (5 weights), "qp_target": rule, "label": str}``."""
    g = {**GRID, **(grid or {})}
    out = []
    for s, u, lat, tgt in itertools.product(g["sigma"], g["position"], g["lateral"], g["target"]):
        alpha = (OFFSET_WEIGHT, OFFSET_WEIGHT * lat, float(s), float(u), float(u) * lat)
        out.append({"alpha": alpha, "qp_target": tgt, "label": f"{weights_label(alpha)}/{tgt}"})
    return out


def khadiv_candidate(target: str = "stone") -> dict[str, Any]:
    return {
        "alpha": QP_ALPHA,
        "qp_target": target,
        "label": f"khadiv/{target}",
        "qp_weights": "khadiv",
    }


def tuning_set(
    sim: str = "rom", steps: int | None = None, n_random: int | None = None
) -> list[EpisodeSpec]:
    """The tuning episodes (without planner options): flat, 9 constant courses, II 1000-1049
    (only the first ``n_random`` of those seeds if given)."""
    base = EpisodeSpec(sim=sim, planner="qp", steps=steps)
    out = [EpisodeSpec(**{**base.__dict__, "profile": "flat", "steps": None})]
    for L, W in itertools.product(CONSTANT_L, CONSTANT_W):
        out.append(EpisodeSpec(**{**base.__dict__, "profile": "I", "L": L, "W": W}))
    for seed in list(RANDOM_SEEDS)[:n_random]:
        out.append(EpisodeSpec(**{**base.__dict__, "profile": "II", "seed": seed}))
    return out


def confirm_set(steps: int | None = None) -> list[EpisodeSpec]:
    """The MuJoCo confirmation episodes (flat and one constant course)."""
    return [
        EpisodeSpec(sim="mujoco", planner="qp", profile=p, L=L, W=W, steps=steps)
        for p, L, W in CONFIRM_COURSES
    ]


def _with(spec: EpisodeSpec, cand: dict[str, Any]) -> EpisodeSpec:
    w = cand.get("qp_weights") or weights_label(cand["alpha"])
    d = {**spec.__dict__, "qp_weights": w, "qp_target": cand["qp_target"]}
    return EpisodeSpec(**d).normalized()


def score(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Objective terms of one candidate's episodes (sweep CSV rows)."""
    n = len(rows)
    from footstep_opt.experiments.sweep import completed

    done = [r for r in rows if completed(r)]
    prog = []
    for r in rows:
        try:
            prog.append(float(r["steps_completed"]) / float(r["steps_total"]))
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            prog.append(0.0)
    rmse = []
    for r in done:
        try:
            v = float(r["rmse_m"])
        except (KeyError, TypeError, ValueError):
            continue
        if math.isfinite(v):
            rmse.append(v)
    return {
        "episodes": n,
        "completed": len(done),
        "progress_mean": sum(prog) / n if n else 0.0,
        "rmse_completed_mean_m": sum(rmse) / len(rmse) if rmse else None,
        "solver_failures": int(sum(int(float(r.get("solver_failures") or 0)) for r in rows)),
        "errors": sum(1 for r in rows if r.get("error")),
    }


def rank_key(sc: dict[str, Any]) -> tuple:
    """Sort key of :func:`score` (smaller is better)."""
    rmse = sc["rmse_completed_mean_m"]
    return (-sc["completed"], -round(sc["progress_mean"], 9), rmse if rmse is not None else 1e9)


def _evaluate(
    cands: list[dict[str, Any]],
    episodes: list[EpisodeSpec],
    out_dir: Path,
    workers: int,
    progress: bool,
) -> list[dict[str, Any]]:
    """Run every (candidate, episode) through the resumable sweep; scores per candidate."""
    from footstep_opt.experiments.sweep import _row_key, read_rows, run_sweep

    per = {c["label"]: [_with(e, c) for e in episodes] for c in cands}
    specs = [s for ss in per.values() for s in ss]
    run_sweep(prepare_all(specs), out_dir, workers=workers, progress=progress)
    rows = {_row_key(r): r for r in read_rows(out_dir / "episodes.csv")}
    out = []
    for c in cands:
        rs = [rows[s.key()] for s in per[c["label"]] if s.key() in rows]
        out.append({**c, "alpha": list(c["alpha"]), **score(rs)})
    out.sort(key=rank_key)
    return out


def run_tune(
    out_dir: str | Path,
    grid: dict[str, list] | None = None,
    confirm: int = 3,
    mujoco: bool = True,
    workers: int = 1,
    progress: bool = True,
    command: str = "",
) -> dict[str, Any]:
    """Run the protocol; writes and returns the ``alip_qp_tuned.json`` document."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cands = candidates(grid)
    khadiv = [khadiv_candidate("stone"), khadiv_candidate("gait")]
    if progress:
        n = len(tuning_set(n_random=SCREEN_SEEDS))
        print(f"ROM screening: {len(cands)} candidates x {n} episodes", file=sys.stderr)
    screen = _evaluate(
        cands + khadiv, tuning_set("rom", n_random=SCREEN_SEEDS), out / "rom", workers, progress
    )
    keep = [c for c in screen if "qp_weights" not in c][:KEEP]
    keep_c = [{k: c[k] for k in ("alpha", "qp_target", "label") if k in c} for c in keep]
    if progress:
        print(f"ROM: best {len(keep)} of the screening on the whole set", file=sys.stderr)
    rom = _evaluate(keep_c + khadiv, tuning_set("rom"), out / "rom", workers, progress)
    rom_grid = [c for c in rom if "qp_weights" not in c]
    best = rom_grid[: max(confirm, 1)]
    mj: list[dict[str, Any]] = []
    if mujoco:
        pool = best + [k for k in khadiv if k["qp_target"] == "stone"]
        pool_cands = [
            {k: c[k] for k in ("alpha", "qp_target", "label", "qp_weights") if k in c} for c in pool
        ]
        mj = _evaluate(pool_cands, confirm_set(), out / "mujoco", workers, progress)
        rom_rank = {c["label"]: i for i, c in enumerate(rom)}
        mj.sort(key=lambda c: (*rank_key(c), rom_rank[c["label"]]))
        chosen_label = next(c["label"] for c in mj if "qp_weights" not in c)
    else:
        chosen_label = best[0]["label"]
    chosen = next(c for c in rom if c["label"] == chosen_label)
    doc = {
        "selected": {
            "alpha": chosen["alpha"],
            "qp_target": chosen["qp_target"],
            "label": chosen["label"],
        },
        "protocol": {
            "command": command,
            "tuning_set": {
                "flat": "profile flat (20 steps, L = 0.3, W = 0)",
                "constant": {"profile": "I", "L": list(CONSTANT_L), "W": list(CONSTANT_W)},
                "random": {"profile": "II", "seeds": [RANDOM_SEEDS[0], RANDOM_SEEDS[-1]]},
            },
            "grid": {**GRID, **(grid or {}), "offset_weight": OFFSET_WEIGHT},
            "objective": [
                "episodes completed (max)",
                "mean fraction of stones reached (max)",
                "mean RMSE of completed episodes (min)",
            ],
            "stages": {
                "rom_screen": (
                    f"every grid point and the khadiv weights on flat, the constant courses "
                    f"and Profile II seeds {RANDOM_SEEDS[0]}-{RANDOM_SEEDS[0] + SCREEN_SEEDS - 1}"
                ),
                "rom": f"the best {KEEP} of the screening and khadiv on the whole tuning set",
                "mujoco": (
                    f"the best {confirm} ROM candidates and khadiv/stone on "
                    + ", ".join(f"{p} L={L} W={W}" for p, L, W in CONFIRM_COURSES)
                    if mujoco
                    else "skipped"
                ),
            },
            "weights_order": ["z_x", "z_y", "sigma", "u_x", "u_y"],
        },
        "rom_scores": rom,
        "screen_scores": screen,
        "mujoco_scores": mj,
    }
    (out / "alip_qp_tuned.json").write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def format_scores(doc: dict[str, Any], top: int = 10) -> str:
    """Markdown table of the best ROM candidates, the khadiv rows and the MuJoCo stage."""
    lines = [
        "| stage | candidate | completed | progress | RMSE completed (m) | solver failures |",
        "|---|---|---|---|---|---|",
    ]

    def row(stage: str, c: dict[str, Any]) -> str:
        r = c["rmse_completed_mean_m"]
        return (
            f"| {stage} | {c['label']} | {c['completed']}/{c['episodes']} | "
            f"{c['progress_mean']:.3f} | {'-' if r is None else f'{r:.4f}'} | "
            f"{c['solver_failures']} |"
        )

    rom = doc["rom_scores"]
    shown = rom[:top] + [c for c in rom[top:] if "qp_weights" in c]
    lines += [row("rom", c) for c in shown]
    lines += [row("mujoco", c) for c in doc["mujoco_scores"]]
    return "\n".join(lines)
