"""The stand-in planner of the loop tests: a one-step capture-point rule that works in both
loops (the reduced-order :func:`footstep_opt.rom.run_episode`, the MuJoCo
:func:`footstep_opt.sim.loop.run_mujoco_episode` and a bare
:class:`footstep_opt.sim.walker.Walker`)."""

from __future__ import annotations

import numpy as np

from footstep_opt.alip import ALIPParams, nominal_dcm_x, nominal_dcm_y
from footstep_opt.terrain import Course
from footstep_opt.types import PlannerInput, StepPlan

COURSE_T_RANGE = (0.35, 0.65)
"""Step-duration range (s) of the course-following rule used by the MuJoCo course tests."""


class CapturePointPlanner:
    """One-step ALIP capture-point planner.

    With the measured DCM ``xi`` at step time ``t`` (stance frame), the DCM at touchdown
    after a step of duration ``T`` is ``xi_T = xi e^(lambda (T - t))`` (4); the step
    ``u = xi_T - z_nom`` makes the next initial DCM the nominal one (6), (7) of the next step
    (swing side ``-side``; its desired L, W: the course's next target, or ``L``, ``W``
    without a course). Two rules:

    * ``T_range=None``: fixed duration ``T``, ``u`` as above (clipped to ``u_x_max`` and
      ``u_y_range``), then shifted by ``offset`` on stones;
    * ``T_range=(T_min, T_max)`` (course needed): the duration on a grid over the range and
      the touchdown inside the current target's box minimize::

          |W_z (xi_T - u - z_nom)|^2 + |W_u (u - u_des)|^2 + w_T (T - T_nom)^2

      with ``T_nom`` the parameter ``T`` and ``u_des`` the target centre (relative to the
      stance foot); for a fixed ``T`` the optimal ``u`` is the per-axis weighted mean
      clipped to the box. On approach targets
      (and every target of a ``flat`` course) no box is imposed, ``W_u^2`` is scaled by
      ``approach_u_scale`` and ``u_des`` is the mean of the nominal relative step and the
      way to the target centre: from rest the first steps must be short to build up the
      forward DCM, which a one-step lookahead cannot plan inside a box.
      ``T >= t + min_remaining`` (one planner period), as the MPC keeps it.

    Parameters
    ----------
    params : ALIPParams, optional
        ALIP parameters (lambda, step width); default :class:`ALIPParams`.
    T : float, optional
        Step duration of the fixed rule, the nominal one of the grid rule, s (default
        ``params.T_des``).
    L, W : float
        Desired forward step and lateral deviation without a course, m (0, 0: in place).
    offset : (float, float)
        Added to the fixed rule's touchdown on stones (world, m): a planner that misses.
    u_x_max : float
        Bound on ``|u_x|`` of the fixed rule, m.
    u_y_range : (float, float)
        Bounds of ``side * u_y`` of the fixed rule (distance between the feet, towards the
        swing side), m.
    T_range : (float, float), optional
        The grid rule's duration range, s (None: the fixed rule).
    w_z, w_u : (2,) array_like
        Grid rule: weights of the next initial DCM error and of the step deviation (x, y),
        1/m.
    w_T : float
        Grid rule: weight of the duration deviation, 1/s^2.
    min_remaining : float
        Grid rule: smallest ``T - t``, s.
    box_shrink : float
        Grid rule: the step is kept this far inside the target box, m.
    approach_u_scale : float
        Grid rule: the scale of ``W_u^2`` on unboxed targets.
    solve_ms : float
        The solve time the plans report, ms (a constant: the outputs stay deterministic).
    """

    name = "capture-point"
    backend_name = None
    horizon = 1

    def __init__(
        self,
        params: ALIPParams | None = None,
        T: float | None = None,
        L: float = 0.0,
        W: float = 0.0,
        offset: tuple[float, float] = (0.0, 0.0),
        u_x_max: float = 0.5,
        u_y_range: tuple[float, float] = (0.12, 0.5),
        T_range: tuple[float, float] | None = None,
        w_z: tuple[float, float] = (1.0, 2.0),
        w_u: tuple[float, float] = (1.0, 2.0),
        w_T: float = 0.5,
        min_remaining: float = 0.04,
        box_shrink: float = 0.01,
        approach_u_scale: float = 0.02,
        solve_ms: float = 0.01,
    ) -> None:
        self.params = params if params is not None else ALIPParams()
        self.T = float(T if T is not None else self.params.T_des)
        self.L, self.W = float(L), float(W)
        self.offset = np.asarray(offset, dtype=float)
        self.u_x_max = float(u_x_max)
        self.u_y_range = u_y_range
        self.T_range = T_range
        self.w_z = np.asarray(w_z, dtype=float) ** 2
        self.w_u = np.asarray(w_u, dtype=float) ** 2
        self.w_T = float(w_T)
        self.min_remaining = float(min_remaining)
        self.box_shrink = float(box_shrink)
        self.approach_u_scale = float(approach_u_scale)
        self.solve_ms = float(solve_ms)
        self.course: Course | None = None
        self.calls = 0

    def reset(self, course: Course | None = None) -> None:
        """Remember the course (None: walk by ``L``, ``W``) and forget the call count."""
        self.course = course
        self.calls = 0

    def plan(self, inp: PlannerInput) -> StepPlan:
        """Touchdown (world, m) and duration (s) of the current step."""
        self.calls += 1
        if self.T_range is None:
            return self._fixed(inp)
        return self._grid(inp)

    def _next_L_W(self, step: int) -> tuple[float, float]:
        c = self.course
        if c is None:
            return self.L, self.W
        if step + 1 < c.n_steps:
            return c.targets[step + 1].L, c.targets[step + 1].W
        return 0.0, 0.0

    def _fixed(self, inp: PlannerInput) -> StepPlan:
        p = self.params
        sigma = float(np.exp(p.lam * self.T))
        remaining = max(self.T - inp.t, 0.0)
        xi_T = np.asarray(inp.xi, dtype=float) * np.exp(p.lam * remaining)
        nxt = -inp.swing_side
        nL, nW = self._next_L_W(inp.step)
        z_next = np.array([nominal_dcm_x(nL, sigma), nominal_dcm_y(nxt, nW, sigma, p.step_width)])
        u = xi_T - z_next
        u[0] = np.clip(u[0], -self.u_x_max, self.u_x_max)
        lo, hi = self.u_y_range
        u[1] = inp.swing_side * np.clip(inp.swing_side * u[1], lo, hi)
        td = np.asarray(inp.stance_world, dtype=float)[:2] + u
        if self.course is not None and self.course.stone_index(inp.step) is not None:
            td = td + self.offset
        return StepPlan(
            touchdown_world=td,
            T=self.T,
            u=u[None, :],
            durations=np.array([self.T]),
            z=z_next[None, :],
            solve_ms=self.solve_ms,
        )

    def _grid(self, inp: PlannerInput) -> StepPlan:
        if self.course is None:
            raise RuntimeError("the grid rule needs a course: reset(course) first")
        c, p = self.course, self.params
        step = min(inp.step, c.n_steps - 1)
        tgt = c.targets[step]
        stance = np.asarray(inp.stance_world, dtype=float)[:2]
        u_des = tgt.center - stance
        boxed = tgt.is_stone and not c.flat
        if boxed:
            lo = tgt.center - tgt.half_size + self.box_shrink - stance
            hi = tgt.center + tgt.half_size - self.box_shrink - stance
        else:
            u_nom = np.array([tgt.L, tgt.side * c.step_width + tgt.W])
            u_des = 0.5 * (u_des + u_nom)
            lo, hi = np.full(2, -np.inf), np.full(2, np.inf)
        nL, nW = self._next_L_W(step)
        nxt = -inp.swing_side
        T_min, T_max = self.T_range
        t_lo = max(T_min, inp.t + self.min_remaining)
        Ts = np.linspace(t_lo, max(T_max, t_lo), 31)
        sig = np.exp(p.lam * Ts)
        z_nom = np.stack(
            [nominal_dcm_x(nL, sig), nominal_dcm_y(nxt, nW, sig, p.step_width)], axis=1
        )
        xi_T = np.asarray(inp.xi, dtype=float)[None, :] * np.exp(p.lam * (Ts - inp.t))[:, None]
        wz = self.w_z
        wu = self.w_u if boxed else self.approach_u_scale * self.w_u
        u = (wz * (xi_T - z_nom) + wu * u_des) / (wz + wu)
        u = np.clip(u, lo, hi)
        cost = (
            np.sum(wz * (xi_T - u - z_nom) ** 2 + wu * (u - u_des) ** 2, axis=1)
            + self.w_T * (Ts - self.T) ** 2
        )
        k = int(np.argmin(cost))
        uk = u[k]
        return StepPlan(
            touchdown_world=stance + uk,
            T=float(Ts[k]),
            u=uk[None, :],
            durations=np.array([Ts[k]]),
            z=(xi_T[k] - uk)[None, :],
            solve_ms=self.solve_ms,
        )


def old_layout_row(row: dict) -> dict:
    """An ``episodes.csv`` row of the current layout written as the layout before it wrote
    it: the summary fields (nested ones as JSON text, booleans ``True``/``False``), the
    spec as ``spec_<field>``, ``options``, ``error`` and the provenance as JSON text."""
    import json

    from footstep_opt.episode import read_bool
    from footstep_opt.experiments import episode_table as T

    def value(col: str):
        text = row.get(col, "")
        if text == "":
            return None
        if col in T.BOOL_COLUMNS:
            return read_bool(text)
        if col in T.INT_COLUMNS:
            return int(float(text))
        if col in T.FLOAT_COLUMNS:
            return float(text)
        return text

    out: dict = {}
    for k in ("sim", "planner", "backend", "horizon", "seed", "trial"):
        out[k] = row[k] if not row.get("error") or k == "trial" else ""
    out["profile"] = row["course"]
    out["completed"] = str(bool(read_bool(row["completed"])))
    for k in T._SCALARS:
        if k != "completed":
            out[k] = row[k]
    for field, cols in T._NESTED.items():
        if all(value(c) is None for c, _ in cols):
            out[field] = "" if row.get("error") else "null"
            continue
        if field == "model_residual_rms_m":
            out[field] = json.dumps([value(c) for c, _ in cols])
            continue
        doc: dict = {}
        for col, path in cols:
            v = value(col)
            if v is None:
                continue
            if len(path) == 2:
                doc.setdefault(path[0], [None, None])[path[1]] = v
            else:
                doc[path[0]] = v
        out[field] = json.dumps(doc)
    for name, col in T.SPEC_COLUMNS.items():
        if name != "trial":
            v = row[col]
            out[f"spec_{name}"] = str(bool(read_bool(v))) if col in T.BOOL_COLUMNS else v
    out["options"] = row["options"]
    out["error"] = row["error"]
    prov = T.row_provenance(row)
    out["provenance"] = json.dumps(prov, separators=(",", ":")) if prov else ""
    return out
