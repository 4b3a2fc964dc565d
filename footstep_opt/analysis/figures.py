"""Figures of the paper's kind (Figs. 4-8) from episode results, written as PNG and PDF.

Every function takes :class:`~footstep_opt.episode.EpisodeResult` objects, or run
directories holding ``summary.json`` and ``steps.csv`` (loaded with :func:`load_episode`),
and writes ``<path>.png`` and ``<path>.pdf`` (the suffix of ``path``, if any, is replaced).
The Agg backend is used; nothing is shown on screen.

Conventions: world frame, x forward, y left, metres; times in seconds. The top views are
drawn as the robot sees the course: x (forward) points up the page, y (left) points to the
left. Step numbers are stone numbers (1-based); approach steps have non-positive numbers
(``stone = course_step - approach_steps + 1``).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from footstep_opt.alip import ALIPParams, z_bounds_x, z_bounds_y  # noqa: E402
from footstep_opt.episode import EpisodeResult, StepRecord  # noqa: E402
from footstep_opt.terrain import (  # noqa: E402
    APPROACH_HALF_SIZE,
    STONE_HALF_SIZE,
    Course,
)

FOOT_SIZE = (0.235, 0.08)
"""Foot sole outline drawn at each touchdown (length x, width y), m (Digit-like)."""

STONE_MARGIN = (FOOT_SIZE[0] / 2, FOOT_SIZE[1] / 2)
"""The gray stone top is the 0.2 x 0.1 m bound box grown by half the foot, m: any foot
centre inside the box keeps the whole sole on the stone."""

PUSH_COLORS = ("tab:red", "gold", "tab:green", "tab:purple")
"""Colours of the 1st..4th push marks (as in the paper's Fig. 8)."""

PLANNER_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")

ResultLike = EpisodeResult | str | Path


# ---------------------------------------------------------------------------------------
# Loading and helpers
# ---------------------------------------------------------------------------------------


def load_episode(run_dir: str | Path) -> EpisodeResult:
    """Load an episode written by :meth:`EpisodeResult.write`.

    ``steps.csv`` holds the stones only: the stance foot of stone ``k > 1`` is the touchdown
    of stone ``k - 1`` (NaN for the first), the swing side alternates from the sign of the
    lateral step, the trace is None unless the directory also holds ``trace.npz``.

    Parameters
    ----------
    run_dir : str or Path
        Directory with ``summary.json`` and ``steps.csv``.
    """
    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    records: list[StepRecord] = []
    with (d / "steps.csv").open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))

    def num(v: str) -> float:
        return float(v) if v not in ("", None) else math.nan

    prev: StepRecord | None = None
    for row in rows:
        k = int(row["step"])
        sx, sy = (prev.touchdown_x, prev.touchdown_y) if prev is not None else (math.nan,) * 2
        ty, sty = num(row["touchdown_y"]), num(row["stone_y"])
        ref = sy if math.isfinite(sy) else (prev.stone_y if prev is not None else math.nan)
        if math.isfinite(ref):
            side = 1 if sty - ref > 0 else -1
        else:
            side = -prev.side if prev is not None else 1
        rec = StepRecord(
            course_step=k - 1,
            stone=k,
            side=side,
            stone_x=num(row["stone_x"]),
            stone_y=sty,
            touchdown_x=num(row["touchdown_x"]),
            touchdown_y=ty,
            planned_x=num(row["planned_x"]),
            planned_y=num(row["planned_y"]),
            planned_T=num(row["planned_T"]),
            actual_T=num(row["actual_T"]),
            z0_x=num(row["z0_x"]),
            z0_y=num(row["z0_y"]),
            err_m=num(row["err_m"]),
            failed=row["failed"].strip() in ("1", "True", "true"),
            stance_x=sx,
            stance_y=sy,
        )
        records.append(rec)
        prev = rec
    trace = None
    tp = d / "trace.npz"
    if tp.exists():
        with np.load(tp) as z:
            trace = {k: z[k] for k in z.files}
        t_start = trace.pop("stone_t_start", None)
        if t_start is not None and len(t_start) == len(records):
            for rec, t0 in zip(records, t_start, strict=True):
                rec.t_start = float(t0)
    return EpisodeResult(summary=summary, steps=records, trace=trace)


def _as_results(results: ResultLike | Sequence[ResultLike]) -> list[EpisodeResult]:
    if isinstance(results, EpisodeResult | str | Path):
        results = [results]
    out = []
    for r in results:
        out.append(r if isinstance(r, EpisodeResult) else load_episode(r))
    if not out:
        raise ValueError("no episode given")
    return out


def episode_label(res: EpisodeResult) -> str:
    """``planner/backend (N=h)`` from the summary."""
    s = res.summary
    lab = str(s.get("planner", "?"))
    if s.get("backend"):
        lab += f"/{s['backend']}"
    if s.get("horizon") is not None:
        lab += f" (N={s['horizon']})"
    return lab


def _outcome(res: EpisodeResult) -> str:
    s = res.summary
    if s.get("completed"):
        rm = s.get("rmse_m")
        return "completed" + (f", RMSE {1e3 * rm:.1f} mm" if rm is not None else "")
    f = s.get("failure") or {}
    return f"failed at stone {f.get('step', '?')}: {f.get('reason', '?')}"


def _stone_numbers(res: EpisodeResult) -> tuple[np.ndarray, int]:
    """Stone number of every record (approach steps <= 0) and the approach count."""
    recs = res.steps
    approach = sum(1 for r in recs if r.stone is None)
    stones = [r for r in recs if r.stone is not None]
    if stones:
        approach = stones[0].course_step - stones[0].stone + 1
    return np.array([r.course_step - approach + 1 for r in recs], dtype=int), approach


def _save(fig: plt.Figure, path: str | Path) -> list[Path]:
    p = Path(path)
    base = p.with_suffix("") if p.suffix.lower() in (".png", ".pdf") else p
    base.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for ext in (".png", ".pdf"):
        q = base.with_name(base.name + ext)
        fig.savefig(q, dpi=150, bbox_inches="tight")
        out.append(q)
    plt.close(fig)
    return out


def wilson_interval(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% for ``z = 1.96``)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


# ---------------------------------------------------------------------------------------
# Footprints (Figs. 5, 7)
# ---------------------------------------------------------------------------------------


def _rect(ax: plt.Axes, cx: float, cy: float, hx: float, hy: float, **kw: Any) -> None:
    # plot axes: horizontal = y (inverted: left is left), vertical = x
    ax.add_patch(Rectangle((cy - hy, cx - hx), 2 * hy, 2 * hx, **kw))


def _footprint_panel(ax: plt.Axes, res: EpisodeResult, course: Course | None) -> None:
    hx, hy = STONE_HALF_SIZE
    mx, my = STONE_MARGIN
    fx, fy = FOOT_SIZE[0] / 2, FOOT_SIZE[1] / 2
    # stones and bound boxes: from the course when given (all of them), else the records
    if course is not None:
        boxes = [(t.center, t.half_size, t.is_stone) for t in course.targets]
    else:
        boxes = [
            (
                np.array([r.stone_x, r.stone_y]),
                np.array(STONE_HALF_SIZE if r.is_stone else APPROACH_HALF_SIZE),
                r.is_stone,
            )
            for r in res.steps
        ]
    for c, h, is_stone in boxes:
        if is_stone:
            _rect(ax, c[0], c[1], h[0] + mx, h[1] + my, fc="0.75", ec="0.55", lw=0.5, zorder=1)
            _rect(ax, c[0], c[1], h[0], h[1], fc="none", ec="tab:green", lw=1.0, zorder=2)
        else:
            _rect(ax, c[0], c[1], h[0], h[1], fc="none", ec="tab:green", lw=0.6, ls=":", zorder=2)
    # trace
    tr = res.trace
    if tr is not None and "com" in tr and len(tr["com"]):
        ax.plot(tr["com"][:, 1], tr["com"][:, 0], color="tab:blue", lw=0.9, label="CoM", zorder=3)
        if "dcm" in tr:
            ax.plot(
                tr["dcm"][:, 1],
                tr["dcm"][:, 0],
                color="tab:orange",
                lw=0.7,
                ls="--",
                label="DCM",
                zorder=3,
            )
    # initial feet (approach style)
    labelled = set()

    def lab(key: str, text: str) -> str | None:
        if key in labelled:
            return None
        labelled.add(key)
        return text

    for r in res.steps:
        tx, ty = r.touchdown_x, r.touchdown_y
        if r.failed:
            _rect(ax, tx, ty, fx, fy, fc="none", ec="red", lw=1.4, zorder=5)
            ax.plot(ty, tx, "o", color="red", ms=3, zorder=6, label=lab("v", "violation"))
        elif r.is_stone:
            _rect(ax, tx, ty, fx, fy, fc="none", ec="black", lw=0.8, zorder=5)
            ax.plot(ty, tx, "o", color="black", ms=2.5, zorder=6, label=lab("s", "touchdown"))
        else:
            _rect(ax, tx, ty, fx, fy, fc="none", ec="0.5", lw=0.6, ls="--", zorder=4)
            ax.plot(ty, tx, "o", color="0.5", ms=2, zorder=4, label=lab("a", "approach step"))
    ax.plot([], [], "s", mfc="0.75", mec="0.55", label="stone")
    ax.plot([], [], "s", mfc="none", mec="tab:green", label="0.2 x 0.1 m bound")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.invert_xaxis()  # y (left) to the left
    ax.set_xlabel("y, left (m)")
    ax.set_ylabel("x, forward (m)")
    ax.grid(alpha=0.3, lw=0.5)


def plot_footprints(
    results: ResultLike | Sequence[ResultLike],
    path: str | Path,
    title: str | None = None,
    course: Course | Sequence[Course | None] | None = None,
    labels: Sequence[str] | None = None,
) -> list[Path]:
    """Top view of the footprints; one panel per episode, side by side (Figs. 5, 7).

    Gray: stone tops; green: the 0.2 x 0.1 m touchdown bound boxes (dotted: the wide
    approach boxes); black dot and frame: touchdown foot centre and the 0.235 x 0.08 m sole;
    red: touchdowns that violate their box; gray dashed: approach steps; lines: CoM and DCM
    (world) when the episode has a trace.

    Parameters
    ----------
    results : EpisodeResult, run directory, or a sequence of them
        Episodes to compare (e.g. ALIP-MPC and ALIP-QP on the same course).
    path : str or Path
        Output path without suffix (``.png`` and ``.pdf`` are written).
    title : str, optional
        Figure title (default: profile and outcome).
    course : Course or list of Course, optional
        Draw every stone of the course, also those after a failure.
    labels : list of str, optional
        Panel labels (default :func:`episode_label`).

    Returns
    -------
    list[Path]
        The written files.
    """
    res = _as_results(results)
    if isinstance(course, Course):
        course = [course] * len(res)
    courses = list(course) if course is not None else [None] * len(res)
    n = len(res)
    xmax = max((max((r.touchdown_x for r in e.steps), default=1.0) for e in res), default=1.0)
    height = float(np.clip(1.2 * xmax, 4.0, 14.0))
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n + 0.8, height), sharey=True, squeeze=False)
    for j, (ax, e) in enumerate(zip(axes[0], res, strict=True)):
        _footprint_panel(ax, e, courses[j] if j < len(courses) else None)
        name = labels[j] if labels is not None else episode_label(e)
        ax.set_title(f"{name}\n{_outcome(e)}", fontsize=8)
        ax.legend(loc="lower left", fontsize=6, framealpha=0.8)
    prof = res[0].summary.get("profile", "")
    seed = courses[0].seed if courses and courses[0] is not None else None
    fig.suptitle(
        title or f"Footprints, profile {prof}" + (f" seed {seed}" if seed is not None else ""),
        fontsize=10,
    )
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# Timing and initial DCM (Fig. 6), push test (Fig. 8)
# ---------------------------------------------------------------------------------------


def _z_bound_lines(
    ax_x: plt.Axes, ax_y: plt.Axes, k: np.ndarray, sides: np.ndarray, params: ALIPParams
) -> None:
    lo, hi = z_bounds_x(params)
    ax_x.axhline(lo, color="0.4", ls=":", lw=0.8, label="bound (24)")
    ax_x.axhline(hi, color="0.4", ls=":", lw=0.8)
    if len(k):
        b = np.array([z_bounds_y(params, int(s) if s in (1, -1) else 1) for s in sides])
        ax_y.step(k, b[:, 0], where="mid", color="0.4", ls=":", lw=0.8, label="bounds (25), (26)")
        ax_y.step(k, b[:, 1], where="mid", color="0.4", ls=":", lw=0.8)


def _mark_failure(axs: Sequence[plt.Axes], res: EpisodeResult) -> None:
    f = res.summary.get("failure")
    if f:
        for ax in axs:
            ax.axvline(f.get("step", 0), color="red", lw=1.0, alpha=0.6)


def plot_timing(
    results: ResultLike | Sequence[ResultLike],
    path: str | Path,
    title: str | None = None,
    params: ALIPParams | None = None,
    include_approach: bool = True,
) -> list[Path]:
    """Step duration and initial DCM ``z0`` (x and y) per step; one column per episode (Fig. 6).

    Rows: actual (and last planned) step duration T (s) with the bounds [T_min, T_max];
    initial DCM ``z0_x`` and ``z0_y`` of every step in its contact frame (m) with the
    viability bounds (24)-(26) of that step's swing side. A red line marks a failure.
    """
    params = params or ALIPParams()
    res = _as_results(results)
    n = len(res)
    fig, axes = plt.subplots(
        3, n, figsize=(5.0 * n, 7.0), sharex="col", sharey="row", squeeze=False
    )
    for j, e in enumerate(res):
        color = PLANNER_COLORS[j % len(PLANNER_COLORS)]
        k_all, _ = _stone_numbers(e)
        sel = np.array([include_approach or r.is_stone for r in e.steps], dtype=bool)
        recs = [r for r, s in zip(e.steps, sel, strict=True) if s]
        k = k_all[sel] if len(k_all) else k_all
        aT, ax_, ay = axes[0, j], axes[1, j], axes[2, j]
        T = np.array([r.actual_T for r in recs])
        Tp = np.array([r.planned_T for r in recs])
        aT.plot(k, T, "o-", color=color, ms=3, label="actual T")
        aT.plot(k, Tp, "x", color="k", ms=3, label="last planned T")
        aT.axhline(params.T_min, color="0.4", ls=":", lw=0.8, label="T bounds")
        aT.axhline(params.T_max, color="0.4", ls=":", lw=0.8)
        zx = np.array([r.z0_x for r in recs])
        zy = np.array([r.z0_y for r in recs])
        ax_.plot(k, zx, "o-", color=color, ms=3, label="z0_x")
        ay.plot(k, zy, "o-", color=color, ms=3, label="z0_y")
        _z_bound_lines(ax_, ay, k, np.array([r.side for r in recs]), params)
        _mark_failure((aT, ax_, ay), e)
        for ax in (aT, ax_, ay):
            ax.grid(alpha=0.3, lw=0.5)
            ax.legend(fontsize=7, loc="upper right")
        aT.set_title(f"{episode_label(e)}\n{_outcome(e)}", fontsize=8)
        ay.set_xlabel("step (stone number; <= 0: approach)")
    axes[0, 0].set_ylabel("step duration T (s)")
    axes[1, 0].set_ylabel("initial DCM z0_x (m)")
    axes[2, 0].set_ylabel("initial DCM z0_y (m)")
    prof = res[0].summary.get("profile", "")
    fig.suptitle(title or f"Step duration and initial DCM per step, profile {prof}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_push(
    result: ResultLike,
    path: str | Path,
    title: str | None = None,
    push_steps: Sequence[int] | None = None,
    course: Course | None = None,
    params: ALIPParams | None = None,
) -> list[Path]:
    """Push test (Fig. 8): CoM velocity, step durations and initial DCM with pushes marked.

    Panels: CoM velocity (x, y; m/s, finite differences of the world CoM trace; absent when
    the episode has no trace) with the push windows shaded and, for a MuJoCo episode with the
    ankle strategy, its CoP offset (mm, right axis); step duration T (s); ``z0_x`` and
    ``z0_y`` (m) per step with the viability bounds. Pushed steps are marked by coloured
    circles (1st red, 2nd yellow, 3rd green, 4th purple); a step's ``z0`` is its DCM at the
    start, before the push, so the push shows in the next step's ``z0`` and duration.

    Parameters
    ----------
    push_steps : list of int, optional
        Stone numbers of the pushes; default from ``course.pushes`` or, for the ``push``
        profile, the four pushes of Table II (5, 10, 15, 20).
    """
    params = params or ALIPParams()
    (e,) = _as_results(result)
    pushes = list(course.pushes) if course is not None else []
    if push_steps is None:
        if pushes:
            push_steps = [p.step for p in pushes]
        elif e.summary.get("profile") == "push":
            from footstep_opt.terrain import push_scenario

            pushes = push_scenario()
            push_steps = [p.step for p in pushes]
        else:
            push_steps = []
    k_all, approach = _stone_numbers(e)
    recs = e.steps
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    av, aT, ax_, ay = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    tr = e.trace
    if tr is not None and "com" in tr and len(tr["t"]) > 2:
        t = np.asarray(tr["t"])
        com = np.asarray(tr["com"])
        keep = np.concatenate([[True], np.diff(t) > 1e-9])
        t, com = t[keep], com[keep]
        v = np.gradient(com, t, axis=0)
        av.plot(t, v[:, 0], color="tab:blue", lw=1, label="CoM velocity x")
        av.plot(t, v[:, 1], color="tab:orange", lw=1, label="CoM velocity y")
        cop = tr.get("cop")
        if cop is not None and len(cop) == len(keep) and np.any(cop):
            # the MuJoCo walker's ankle strategy: CoP offset from the stance sole centre
            cop = 1e3 * np.asarray(cop)[keep]
            ac = av.twinx()
            ac.plot(t, cop[:, 0], color="tab:green", lw=0.8, label="ankle CoP offset x")
            ac.plot(t, cop[:, 1], color="tab:purple", lw=0.8, label="ankle CoP offset y")
            ac.set_ylabel("ankle CoP offset (mm)", fontsize=8)
            ac.legend(fontsize=7, loc="lower right")
        by_stone = {r.stone: r for r in recs if r.stone is not None}
        for j, ks in enumerate(push_steps):
            r = by_stone.get(ks)
            if r is not None and math.isfinite(r.t_start):
                p = pushes[j] if j < len(pushes) else None
                t0 = r.t_start + (p.t_start if p else 0.1)
                t1 = r.t_start + (p.t_end if p else 0.2)
                av.axvspan(t0, t1, color=PUSH_COLORS[j % 4], alpha=0.35, label=f"push {j + 1}")
    else:
        av.text(0.5, 0.5, "no trace in this episode", ha="center", transform=av.transAxes)
    av.set_xlabel("time (s)")
    av.set_ylabel("CoM velocity (m/s)")
    av.set_title("CoM velocity", fontsize=9)

    T = np.array([r.actual_T for r in recs])
    zx = np.array([r.z0_x for r in recs])
    zy = np.array([r.z0_y for r in recs])
    aT.plot(k_all, T, "o-", ms=3, color="tab:blue", label="step duration T")
    aT.axhline(params.T_min, color="0.4", ls=":", lw=0.8, label="T bounds")
    aT.axhline(params.T_max, color="0.4", ls=":", lw=0.8)
    ax_.plot(k_all, zx, "o-", ms=3, color="tab:blue", label="z0_x")
    ay.plot(k_all, zy, "o-", ms=3, color="tab:blue", label="z0_y")
    _z_bound_lines(ax_, ay, k_all, np.array([r.side for r in recs]), params)
    for j, ks in enumerate(push_steps):
        idx = np.nonzero(k_all == ks)[0]
        for ax, vals in ((aT, T), (ax_, zx), (ay, zy)):
            if len(idx):
                ax.plot(
                    k_all[idx],
                    vals[idx],
                    "o",
                    ms=10,
                    mfc="none",
                    mew=2,
                    mec=PUSH_COLORS[j % 4],
                    label=f"push {j + 1} (stone {ks})",
                )
            else:
                ax.axvline(ks, color=PUSH_COLORS[j % 4], lw=1, label=f"push {j + 1} (stone {ks})")
    _mark_failure((aT, ax_, ay), e)
    aT.set_ylabel("step duration T (s)")
    ax_.set_ylabel("initial DCM z0_x (m)")
    ay.set_ylabel("initial DCM z0_y (m)")
    aT.set_title("Step duration", fontsize=9)
    ax_.set_title("Initial DCM, x", fontsize=9)
    ay.set_title("Initial DCM, y", fontsize=9)
    for ax in (aT, ax_, ay):
        ax.set_xlabel("step (stone number; <= 0: approach)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3, lw=0.5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, loc="best")
    fig.suptitle(title or f"Push test: {episode_label(e)}, {_outcome(e)}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# Summary figures: RMSE bars (Fig. 4), success against horizon
# ---------------------------------------------------------------------------------------


def _row_dict(row: Mapping[str, Any] | EpisodeResult) -> dict[str, Any]:
    if isinstance(row, EpisodeResult):
        s = row.summary
        case = str(s.get("profile", "?"))
        if s.get("seed") is not None and case in ("II", "III", "IV"):
            case += f" s{s['seed']}"
        f = s.get("failure") or {}
        return {
            "case": case,
            "planner": episode_label(row),
            "rmse_m": s.get("rmse_m"),
            "completed": bool(s.get("completed")),
            "failure_step": f.get("step"),
        }
    d = dict(row)
    d.setdefault("completed", True)
    return d


def plot_rmse_bars(
    rows: Sequence[Mapping[str, Any] | EpisodeResult], path: str | Path, title: str | None = None
) -> list[Path]:
    """Step-position RMSE per case and planner; failed cases hatched and labelled (Fig. 4).

    Parameters
    ----------
    rows : sequence of dict or EpisodeResult
        Dicts with ``case`` (e.g. ``"L=0.40 W=+0.15"``), ``planner``, ``rmse_m`` (m, None
        if no stone reached), ``completed`` (bool) and optionally ``failure_step``; or
        episodes (case = profile and seed, planner = :func:`episode_label`).
    """
    data = [_row_dict(r) for r in rows]
    cases = list(dict.fromkeys(d["case"] for d in data))
    planners = list(dict.fromkeys(d["planner"] for d in data))
    nb = len(planners)
    width = 0.8 / max(nb, 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(cases) * max(nb, 1) * 0.6 + 2), 4.2))
    x = np.arange(len(cases))
    top = max((float(d["rmse_m"]) for d in data if d.get("rmse_m") is not None), default=0.01)
    failed_labelled = False
    labelled: set[str] = set()
    for j, pl in enumerate(planners):
        color = PLANNER_COLORS[j % len(PLANNER_COLORS)]
        for i, c in enumerate(cases):
            ds = [d for d in data if d["case"] == c and d["planner"] == pl]
            if not ds:
                continue
            d = ds[0]
            v = d.get("rmse_m")
            v = float(v) if v is not None and math.isfinite(float(v)) else 0.0
            xi = x[i] - 0.4 + width * (j + 0.5)
            ok = bool(d.get("completed"))
            lab = pl if pl not in labelled else None
            labelled.add(pl)
            ax.bar(
                xi,
                1e3 * v,
                width * 0.9,
                color=color if ok else "white",
                ec=color,
                hatch=None if ok else "///",
                label=lab,
            )
            if not ok:
                fs = d.get("failure_step")
                ax.text(
                    xi,
                    1e3 * v + 0.02 * 1e3 * top,
                    "x" + (f"\n@{fs}" if fs else ""),
                    ha="center",
                    va="bottom",
                    color="red",
                    fontsize=7,
                )
                if not failed_labelled:
                    ax.bar(np.nan, 0, color="white", ec="red", hatch="///", label="failed")
                    failed_labelled = True
    handles, labs = ax.get_legend_handles_labels()
    uniq = dict(zip(labs, handles, strict=True))
    ax.legend(uniq.values(), uniq.keys(), fontsize=8)
    ax.set_xticks(
        x,
        cases,
        rotation=30 if len(cases) > 4 else 0,
        ha="right" if len(cases) > 4 else "center",
        fontsize=8,
    )
    ax.set_xlabel("case")
    ax.set_ylabel("step position RMSE (mm)")
    ax.set_ylim(0, 1e3 * top * 1.25 + 1e-6)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title or "Step position RMSE over the reached stones (hatched: failed)")
    fig.tight_layout()
    return _save(fig, path)


def plot_success_vs_horizon(
    aggregate_groups: Sequence[Mapping[str, Any]] | Mapping[str, Any] | str | Path,
    path: str | Path,
    oracle: float | Mapping[str, Any] | None = None,
    oracle_n: int | None = None,
    title: str | None = None,
) -> list[Path]:
    """Success rate against horizon N with Wilson 95% intervals; one line per planner/backend.

    Parameters
    ----------
    aggregate_groups : list of dict, ``{"groups": [...]}`` or path of ``aggregate.json``
        The ``groups`` of a sweep's ``aggregate.json`` (``planner``, ``backend``,
        ``profile``, ``horizon``, ``episodes``, ``success_rate``, ``success_ci95``). One
        panel per profile. A missing horizon (one-step QP) is drawn at N = 1.
    oracle : float, or dict profile -> float | (fraction, n) | ``{"viable_fraction", "n"}``
        Viable fraction from the full-preview oracle: drawn as a horizontal line with its
        Wilson 95% band (when the number of seeds is known, ``oracle_n`` or in the dict).
    """
    if isinstance(aggregate_groups, str | Path):
        aggregate_groups = json.loads(Path(aggregate_groups).read_text(encoding="utf-8"))
    if isinstance(aggregate_groups, Mapping):
        groups = list(aggregate_groups["groups"])
    else:
        groups = list(aggregate_groups)
    profiles = list(dict.fromkeys(str(g.get("profile", "")) for g in groups)) or [""]
    fig, axes = plt.subplots(
        1, len(profiles), figsize=(5.0 * len(profiles), 4.0), sharey=True, squeeze=False
    )
    for ax, prof in zip(axes[0], profiles, strict=True):
        gs = [g for g in groups if str(g.get("profile", "")) == prof]
        keys = list(dict.fromkeys((g.get("planner"), g.get("backend")) for g in gs))
        for j, key in enumerate(keys):
            sel = sorted(
                (g for g in gs if (g.get("planner"), g.get("backend")) == key),
                key=lambda g: g.get("horizon") or 1,
            )
            N = np.array([g.get("horizon") or 1 for g in sel], dtype=float)
            rate = np.array([float(g["success_rate"]) for g in sel])
            ci = []
            for g, r in zip(sel, rate, strict=True):
                c = g.get("success_ci95")
                if c is None:
                    c = wilson_interval(r * int(g.get("episodes", 0)), int(g.get("episodes", 0)))
                ci.append(c)
            ci = np.asarray(ci, dtype=float).reshape(-1, 2)
            err = np.vstack([np.maximum(rate - ci[:, 0], 0), np.maximum(ci[:, 1] - rate, 0)])
            lab = str(key[0]) + (f"/{key[1]}" if key[1] else "")
            ax.errorbar(
                N,
                rate,
                yerr=err,
                fmt="o-",
                capsize=3,
                ms=4,
                color=PLANNER_COLORS[j % len(PLANNER_COLORS)],
                label=lab,
            )
        o = _oracle_for(oracle, prof, oracle_n)
        if o is not None:
            frac, n = o
            ax.axhline(frac, color="k", lw=1.2, ls="--", label=f"oracle viable {frac:.0%}")
            if n:
                lo, hi = wilson_interval(frac * n, n)
                ax.axhspan(lo, hi, color="0.6", alpha=0.25, label="oracle 95% CI")
        ax.set_xlabel("horizon N (steps)")
        ax.set_title(f"profile {prof}" if prof else "", fontsize=9)
        ax.set_ylim(-0.03, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
        allN = sorted({int(g.get("horizon") or 1) for g in gs})
        if allN:
            ax.set_xticks(allN)
    axes[0, 0].set_ylabel("success rate (fraction of episodes)")
    fig.suptitle(title or "Episode success against horizon (Wilson 95% intervals)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _oracle_for(
    oracle: float | Mapping[str, Any] | None, profile: str, n_default: int | None
) -> tuple[float, int | None] | None:
    if oracle is None:
        return None
    if isinstance(oracle, int | float):
        return float(oracle), n_default
    v = oracle.get(profile)
    if v is None:
        return None
    if isinstance(v, int | float):
        return float(v), n_default
    if isinstance(v, Mapping):
        return float(v["viable_fraction"]), v.get("n", n_default)
    return float(v[0]), int(v[1])


def oracle_fraction(viability_csv: str | Path) -> tuple[float, int]:
    """Viable fraction and seed count of a ``viability.csv`` (for ``oracle=``)."""
    from footstep_opt.analysis.viability import read_viability_csv

    rows = read_viability_csv(viability_csv)
    n = len(rows)
    return (sum(bool(r["viable"]) for r in rows) / n if n else math.nan), n


# ---------------------------------------------------------------------------------------
# Tracking: commanded against actual touchdowns and durations
# ---------------------------------------------------------------------------------------


def plot_tracking(result: ResultLike, path: str | Path, title: str | None = None) -> list[Path]:
    """Commanded (last plan before touchdown) against actual touchdowns and durations.

    Panels, per step (approach steps included, stone number on the axis): touchdown
    position error ``actual - commanded`` in x and y (mm, world frame) and the step duration
    error ``actual T - planned T`` (ms). For the MuJoCo loop this is how well the
    whole-body controller executes the planner's steps (the ROM executes them exactly).
    """
    res = _as_results(result)[0]
    recs = list(res.steps)
    if not recs:
        raise ValueError("episode has no steps to plot")
    idx, n_app = _stone_numbers(res)
    ex = np.array([r.touchdown_x - r.planned_x for r in recs]) * 1e3
    ey = np.array([r.touchdown_y - r.planned_y for r in recs]) * 1e3
    eT = np.array([r.actual_T - r.planned_T for r in recs]) * 1e3
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 6.4), sharex=True)
    for ax, e, lab in zip(
        axes,
        (ex, ey, eT),
        ("touchdown x error (mm)", "touchdown y error (mm)", "duration error (ms)"),
        strict=True,
    ):
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.plot(idx, e, "o-", ms=3, color=PLANNER_COLORS[0], label="actual - commanded")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    s = res.summary
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("step (stone number; <= 0: approach)")
    trk = s.get("tracking_rmse_m")
    dur = s.get("duration_err_max_s")
    sub = (
        f"tracking RMSE {trk * 1e3:.1f} mm, max duration error {dur * 1e3:.1f} ms (stones)"
        if trk is not None and dur is not None
        else ""
    )
    fig.suptitle(
        (title or f"Commanded vs actual steps, {episode_label(res)}") + "\n" + sub, fontsize=10
    )
    fig.tight_layout()
    return _save(fig, path)
