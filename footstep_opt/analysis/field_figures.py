"""Footprints on a stone field: the candidate stones, the chosen ones and the plan switches.

:class:`PlanRecorder` wraps a planner and records, at every call, the stones its plan
chose (``StepPlan.extra["stones"]``); :func:`plot_field_plans` draws one panel per episode:

* every stone of the field (light gray) and the strips (hatched), the goal line;
* the stones the feet landed on (dark), the touchdowns (black dots, feet as frames; red: a
  failed step), the pushes (arrows at the stance foot of the pushed step);
* **plan switches**: each time a planner call plans another stone for a step than the
  previous plan did, an arrow from the stone planned before to the stone planned after
  (orange); switches right after a push are how the planner answers it.

Top view as the other footprint figures: x (forward) up the page, y (left) to the left;
world frame, metres. Written as ``<path>.png`` and ``<path>.pdf``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from footstep_opt.analysis.figures import (  # noqa: E402
    FOOT_SIZE,
    PUSH_COLORS,
    _rect,
    _save,
    episode_label,
)
from footstep_opt.episode import EpisodeResult  # noqa: E402
from footstep_opt.stone_field import FieldCourse  # noqa: E402


class PlanRecorder:
    """A planner wrapper that records ``(step, t, stones)`` of every call (``stones``:
    the plan's stone ids, None when the plan has none); ``reset``/``plan`` pass through."""

    def __init__(self, planner: Any):
        self.planner = planner
        self.choices: list[tuple[int, float, list[int] | None]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.planner, name)

    def reset(self, course: Any) -> None:
        self.choices = []
        self.planner.reset(course)

    def plan(self, inp: Any) -> Any:
        plan = self.planner.plan(inp)
        stones = getattr(plan, "extra", {}).get("stones")
        self.choices.append((int(inp.step), float(inp.t), None if stones is None else list(stones)))
        return plan


def plan_switches(
    choices: Sequence[tuple[int, float, list[int] | None]],
) -> list[tuple[int, float, int, int, int]]:
    """``(call step, t, planned step, stone before, stone after)`` of every change of a
    planned stone: the stone a call plans for course step ``step + k`` differs from the one
    the previous plan had for that step (a plan without stones changes nothing)."""
    out = []
    planned: dict[int, int] = {}
    for step, t, stones in choices:
        if not stones:
            continue
        for k, sid in enumerate(stones):
            target = step + k
            sid = int(sid)
            if target in planned and planned[target] != sid and sid >= 0:
                out.append((step, t, target, planned[target], sid))
            if sid >= 0:
                planned[target] = sid
    return out


def _field_panel(
    ax: plt.Axes, course: FieldCourse, res: EpisodeResult, choices: Sequence | None
) -> int:
    """Draw one episode; returns the number of plan switches drawn."""
    regions = {r.id: r for r in course.regions}
    for s in course.stones_field:
        _rect(ax, *s.center, *s.half, fc="0.88", ec="0.6", lw=0.5, zorder=1)
    for strip in (course.start_strip, course.exit_strip):
        _rect(ax, *strip.center, *strip.half, fc="none", ec="0.7", lw=0.5, hatch="//", zorder=0)
    ax.axhline(course.goal_x, color="tab:green", lw=0.8, ls="--", zorder=1)
    landed = set()
    for r in res.steps:
        td = np.array([r.touchdown_x, r.touchdown_y])
        for s in course.stones_field:
            if s.contains(td, 1e-3):
                landed.add(s.id)
    for i in landed:
        s = regions[i]
        _rect(ax, *s.center, *s.half, fc="0.55", ec="0.3", lw=0.6, zorder=2)
    fx, fy = FOOT_SIZE[0] / 2, FOOT_SIZE[1] / 2
    for r in res.steps:
        color = "red" if r.failed else ("black" if r.is_stone else "0.45")
        _rect(ax, r.touchdown_x, r.touchdown_y, fx, fy, fc="none", ec=color, lw=0.7, zorder=5)
        ax.plot(r.touchdown_y, r.touchdown_x, "o", color=color, ms=2.2, zorder=6)
    # pushes: an arrow at the stance foot of the pushed step (course step of field step k)
    for j, p in enumerate(course.pushes):
        step = course.approach_steps + p.step - 1
        rec = next((r for r in res.steps if r.course_step == step), None)
        if rec is None:
            continue
        f = np.asarray(p.force, float)
        d = 0.25 * f / max(float(np.hypot(*f)), 1e-9)
        ax.annotate(
            "",
            xy=(rec.stance_y + d[1], rec.stance_x + d[0]),
            xytext=(rec.stance_y, rec.stance_x),
            arrowprops=dict(arrowstyle="-|>", color=PUSH_COLORS[j % len(PUSH_COLORS)], lw=1.6),
            zorder=7,
        )
    switches = plan_switches(choices or [])
    for _step, _t, _target, a, b in switches:
        if a not in regions or b not in regions or a == b:
            continue
        ca, cb = regions[a].center, regions[b].center
        ax.annotate(
            "",
            xy=(cb[1], cb[0]),
            xytext=(ca[1], ca[0]),
            arrowprops=dict(arrowstyle="->", color="tab:orange", lw=1.0),
            zorder=8,
        )
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.invert_xaxis()
    ax.set_xlabel("y, left (m)")
    ax.grid(alpha=0.3, lw=0.5)
    return len(switches)


def plot_field_plans(
    course: FieldCourse,
    results: Sequence[EpisodeResult],
    path: str | Path,
    choices: Sequence[Sequence | None] | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
) -> list[Path]:
    """One panel per episode on the same field (module docstring).

    Parameters
    ----------
    course : FieldCourse
        The field the episodes ran on (with its pushes).
    results : list of EpisodeResult
        The episodes (e.g. the joint planner and the greedy one).
    path : str or Path
        Output path without suffix.
    choices : list of call records, optional
        :attr:`PlanRecorder.choices` of each episode (None: no plan switches drawn).
    labels : list of str, optional
        Panel titles (default: the episodes' labels), each followed by its switch count.
    """
    if not isinstance(course, FieldCourse):
        raise TypeError("plot_field_plans draws stone fields (a FieldCourse)")
    n = len(results)
    if n == 0:
        raise ValueError("plot_field_plans: no episode to draw")
    choices = list(choices) if choices is not None else [None] * n
    height = float(np.clip(1.1 * (course.exit_strip.center[0] + 0.5), 4.0, 14.0))
    fig, axes = plt.subplots(1, n, figsize=(3.0 * n + 0.8, height), sharey=True, squeeze=False)
    for j, (ax, res) in enumerate(zip(axes[0], results, strict=True)):
        k = _field_panel(ax, course, res, choices[j])
        head = labels[j] if labels is not None else episode_label(res)
        ok = "crossed" if res.summary.get("completed") else "failed"
        ax.set_title(f"{head}\n{ok}, {k} plan switches", fontsize=8)
    axes[0][0].set_ylabel("x, forward (m)")
    fig.suptitle(title or f"{course.label}: candidates (light), chosen (dark)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
