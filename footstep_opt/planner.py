"""Receding-horizon foot placement planners (paper Section III): robot state -> step plan.

Both closed loops (ROM and MuJoCo) call :meth:`MPCPlanner.plan` every planner period with
a :class:`~footstep_opt.types.PlannerInput`. Each call builds one
:class:`~footstep_opt.instance.ProblemInstance` from the course and the measured DCM and
hands it to a backend compiled once (kept alive across calls and episodes, warm-started
from the previous solution, shifted by one step after a touchdown).

Options the paper leaves open (docs/decisions.md), compared by the sweeps:

``z_target``
    ``"next"``: the target of ``z^k`` (the initial DCM of step k+1) is the nominal DCM
    (6), (7) of step k+1 (its desired position and swing side); ``"paper"``: of step k's
    desired position (the paper's wording), with step k+1's swing side so that the sign of
    the lateral target is right.
``z_bounds``
    ``"soft"`` (exact L1 penalty) or ``"hard"`` (17).
``stones``
    ``"exact"``: every touchdown's world position is constrained to its stone (the
    increments between stones are the desired steps); ``"paper"``: (11) with the previous
    plan's touchdowns standing in for the future ones, boxes around each ``u_des^k``.

``beta_base``
    The step weights ``beta^k = base^(4-k)``: the paper's base 10 weighs the first step a
    thousand times the last; the default 0.5 (:data:`BEST_BETA_BASE`) was chosen on ROM
    tuning courses.

``preset="paper"`` selects the paper's reading (paper, hard, paper, base 10).

The one-step ALIP-QP baseline (:class:`ALIPQPPlanner`) follows Khadiv et al.: a QP over
(next step position, its timing, the DCM offset at its end), with weights of its own
(``qp_weights``) and a choice of DCM-offset target (``qp_target``):

``qp_weights``
    ``"tuned"`` (default): the weights the declared tuning protocol selected
    (``footstep-opt tune``, shipped as ``footstep_opt/data/alip_qp_tuned.json``);
    ``"khadiv"``: :data:`QP_ALPHA`, Khadiv et al.'s ratio 1 : 5 : 1000 for position, timing
    and offset, scaled to the paper's units.
``qp_target``
    ``"stone"``: the nominal offset (6), (7) of the periodic gait whose every step equals
    the step onto the next stone (its ``L``, ``W``; the paper's reading); ``"gait"``: the
    nominal offset of the desired average gait, as Khadiv et al.'s code computes it from the
    desired average velocity: the periodic gait of the course's mean ``L`` and ``W`` at
    ``T_des`` (one constant target per course and side, not the stone's).

On continuous ground the ALIP-QP bounds its step by the kinematic limits (21)-(23) around
the stance foot, as Khadiv et al. do: on a flat course (``course.flat``) in place of the
stone boxes, on the exit steps (and approach steps it plans itself) together with their
wide boxes. The MPC keeps the boxes alone as constraints (on flat ground too; only the
loops stop checking them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from footstep_opt import alip, field_planning
from footstep_opt.field_instance import FieldInstance
from footstep_opt.instance import PAPER_ALPHA, PAPER_BETA_BASE, ProblemInstance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.base import Backend, Solution
from footstep_opt.stone_field import FieldCourse
from footstep_opt.terrain import APPROACH_HALF_SIZE, Course, Target
from footstep_opt.types import PlannerInput, StepPlan

ZTarget = Literal["next", "paper"]
QPTarget = Literal["stone", "gait"]
QP_TARGETS = ("stone", "gait")
QP_WEIGHT_PRESETS = ("tuned", "khadiv")

REFERENCE_BACKEND = "sqp-osqp"
"""Backend of the reference approach planner: converged SQP, which matches IPOPT to 1e-9
(the bench) at a fraction of its time."""

BEST_BETA_BASE = 0.5
"""The default step weight base, ``beta^k = 0.5^(4-k)``: chosen on ROM tuning courses
(Profile II seeds 1000-1039 pushed and unpushed, a straight pushed course) by
``footstep_studies.planner_beta`` with a rule fixed before running (docs/decisions.md,
"The step weight base"). The paper's 10 loses pushed courses in the ROM."""

MIN_REMAINING = 0.002
"""Shortest time left before a touchdown the planner may keep, s (two control ticks)."""

QP_ALPHA = (1e3, 1e3, 5.0, 1.0, 1.0)
"""ALIP-QP weights for (z_x, z_y, sigma, u_x, u_y): Khadiv et al.'s offset : timing :
position ratio 1000 : 5 : 1 (``--qp-weights khadiv``)."""

TUNED_FILE = "alip_qp_tuned.json"
"""Packaged output of ``footstep-opt tune`` (``footstep_opt/data/``): the default ALIP-QP
weights and target rule."""


def load_tuned(path: str | None = None) -> dict:
    """The tuning protocol's selection: ``{"alpha": [5 weights], "qp_target", ...}``.

    ``path``: a file written by ``footstep-opt tune`` (default: the packaged one).
    """
    import json
    from importlib import resources

    if path is None:
        text = (resources.files("footstep_opt") / "data" / TUNED_FILE).read_text()
    else:
        with open(path) as fh:
            text = fh.read()
    doc = json.loads(text)
    sel = doc.get("selected", doc)
    alpha = tuple(float(a) for a in sel["alpha"])
    if len(alpha) != 5 or not all(a >= 0 and math.isfinite(a) for a in alpha):
        raise ValueError(f"{path or TUNED_FILE}: 'alpha' must be 5 finite weights >= 0")
    if sel.get("qp_target") not in QP_TARGETS:
        raise ValueError(f"{path or TUNED_FILE}: 'qp_target' must be one of {QP_TARGETS}")
    return {**sel, "alpha": alpha}


def qp_alpha(weights: str | tuple) -> tuple[float, float, float, float, float]:
    """ALIP-QP weights of a preset name (``"tuned"``, ``"khadiv"``), of explicit weights
    ``"A:B:C:D:E"`` (for (z_x, z_y, sigma, u_x, u_y), as the tuning protocol names its
    candidates) or of a 5-tuple."""
    if isinstance(weights, str):
        if weights == "khadiv":
            return QP_ALPHA
        if weights == "tuned":
            return load_tuned()["alpha"]
        if weights.count(":") == 4:
            try:
                alpha = tuple(float(a) for a in weights.split(":"))
            except ValueError:
                alpha = ()
            if alpha and all(math.isfinite(a) and a >= 0 for a in alpha):
                return alpha  # type: ignore[return-value]
        raise ValueError(
            f"qp_weights must be 'tuned', 'khadiv' or five weights A:B:C:D:E, got {weights!r}"
        )
    alpha = tuple(float(a) for a in weights)
    if len(alpha) != 5:
        raise ValueError(f"qp_weights: expected 5 weights, got {len(alpha)}")
    return alpha  # type: ignore[return-value]


def default_qp_target() -> str:
    """The target rule the tuning protocol selected (``"stone"`` or ``"gait"``)."""
    return str(load_tuned()["qp_target"])


@dataclass(frozen=True)
class PlannerOptions:
    """Options of the receding-horizon planner.

    Attributes
    ----------
    horizon : int
        N, steps ahead (paper: 4).
    z_target, z_bounds, stones : str
        See the module docstring. Defaults are the best measured set.
    period : float
        Planner period, s (paper: 0.04). Step 1 may not end before ``t + period``.
    alpha : tuple
        Weights for (z_x, z_y, sigma, u_x, u_y).
    beta_base : float
        beta^k = beta_base^(4-k); default :data:`BEST_BETA_BASE` (0.5), the paper's
        :data:`PAPER_BETA_BASE` (10) in ``preset("paper")``.
    approach_position_weight : float
        Factor on the position weights of approach (non-stone) targets: the approach is
        unconstrained, its job is to enter the stones with the right DCM, not to hit
        its nominal footholds.
    approach_half_size : (float, float)
        Half sizes (m) of the box around each approach target: wide enough that the
        approach is unconstrained in practice ("6 unconstrained approach steps").
    qp_target : str
        ALIP-QP only: ``"stone"`` or ``"gait"`` (module docstring).
    swing_reach_acc : float
        Horizontal acceleration (m/s^2, per axis) the swing foot is credited with when the
        loop reports its state (``PlannerInput.swing_world``, ``swing_vel``: the MuJoCo
        loop; the ROM's swing is ideal): step 1's target is bounded to the points the foot
        can reach and stop at by the step's last planned touchdown time (:func:`swing_reach`;
        a reach set beside the box gives the box edge nearest to it). ``inf``: no bound
        (the paper).
    z_tube : float
        Tightening of the z bounds (17), as a multiple of the step model's step-to-step
        residual RMS per axis (``step_model.residual_rms``, m: what ``footstep-opt
        calibrate`` measured the robot to miss the model's prediction by): both bounds of
        every step move inward by ``z_tube * residual_rms``, at most by a quarter of the
        bounds' width (a cap set a priori, so the bounds never cross), so that a plan keeps
        room for the robot's departure from the model. The same at every step of the
        horizon: each step is re-planned from a measurement.
        0 (default, the paper), or no step model (the ROM, exact): the bounds as they are.
    """

    horizon: int = 4
    z_target: ZTarget = "next"
    z_bounds: str = "soft"
    stones: str = "exact"
    period: float = 0.04
    alpha: tuple[float, float, float, float, float] = PAPER_ALPHA
    beta_base: float = BEST_BETA_BASE
    approach_position_weight: float = 0.01
    approach_half_size: tuple[float, float] = (0.5, 0.2)
    qp_target: QPTarget = "stone"
    swing_reach_acc: float = math.inf
    z_tube: float = 0.0

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon: must be >= 1, got {self.horizon}")
        if self.z_target not in ("next", "paper"):
            raise ValueError(f"z-target: must be 'next' or 'paper', got {self.z_target!r}")
        if self.z_bounds not in ("soft", "hard"):
            raise ValueError(f"z-bounds: must be 'soft' or 'hard', got {self.z_bounds!r}")
        if self.stones not in ("exact", "paper"):
            raise ValueError(f"stones: must be 'exact' or 'paper', got {self.stones!r}")
        if self.qp_target not in QP_TARGETS:
            raise ValueError(f"qp-target: must be 'stone' or 'gait', got {self.qp_target!r}")
        if not self.period > 0:
            raise ValueError("period: must be positive")
        if not (math.isfinite(self.beta_base) and self.beta_base > 0):
            raise ValueError(f"beta-base: must be a positive number, got {self.beta_base}")
        if not self.swing_reach_acc > 0:  # inf allowed (off); nan and <= 0 refused
            raise ValueError(
                f"swing-reach-acc: must be a positive number or inf, got {self.swing_reach_acc}"
            )
        if not (math.isfinite(self.z_tube) and self.z_tube >= 0):
            raise ValueError(f"z-tube: must be a finite number >= 0, got {self.z_tube}")

    @classmethod
    def preset(cls, name: str, **overrides) -> PlannerOptions:
        """``"paper"``: the paper's own reading (its z target, hard bounds, its stones and
        its step weights); ``"best"``: the defaults."""
        if name == "paper":
            base = cls(z_target="paper", z_bounds="hard", stones="paper", beta_base=PAPER_BETA_BASE)
        elif name == "best":
            base = cls()
        else:
            raise ValueError(f"unknown preset {name!r} (expected 'paper' or 'best')")
        return replace(base, **overrides)


_BACKEND_CACHE: dict[tuple, Backend] = {}

BNB_BUDGET_S = 0.04
"""Time limit of the anytime ``bnb`` backend per planner call, s (one planner period)."""


def cached_backend(name: str, horizon: int, z_bounds: str, stones: str) -> Backend:
    """One compiled backend per (name, N, modes) per process, reused across episodes."""
    key = (name, horizon, z_bounds, stones)
    if key not in _BACKEND_CACHE:
        # bnb is anytime: in the loop it returns its best plan within one planner period.
        anytime = name.split("-")[0] in ("bnb", "miqp")
        extra = {"time_limit": BNB_BUDGET_S} if anytime else {}
        _BACKEND_CACHE[key] = make_backend(name, horizon, z_bounds, stones, **extra)
    b = _BACKEND_CACHE[key]
    b.reset(full=True)
    return b


def swing_reach(p: np.ndarray, v: np.ndarray, r: float, a: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a foot at ``p`` (m) moving at ``v`` (m/s) can come to rest in ``r`` s with at
    most ``a`` m/s^2 per axis: the interval ``c +/- h`` per axis with ``c = p + v r / 2``
    and ``h = a r^2 / 4 - v^2 / (4 a)`` (bang-bang extremes; ``h = 0`` when the foot
    cannot stop in time, ``|v| > a r``).

    Returns
    -------
    (c, h) : (2,) arrays, m (the frame of ``p``).
    """
    c = p + 0.5 * r * v
    h = np.maximum(0.25 * a * r * r - v * v / (4.0 * a), 0.0)
    return c, h


def clip_box_to_reach(
    lo: np.ndarray, hi: np.ndarray, c: np.ndarray, h: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The box ``[lo, hi]`` intersected with the reach ``c +/- h``, per axis; where they do
    not meet, the box edge nearest to the reach (a degenerate interval: the step goes as far
    as the foot can, never outside the box)."""
    lo2 = np.maximum(lo, c - h)
    hi2 = np.minimum(hi, c + h)
    below, above = c + h < lo, c - h > hi
    lo2[below] = hi2[below] = lo[below]
    lo2[above] = hi2[above] = hi[above]
    return lo2, hi2


def _options_from_fields(who: str, options: PlannerOptions | None, kw: dict) -> PlannerOptions:
    """The :class:`PlannerOptions` of a planner's keyword fields (``MPCPlanner(horizon=4)``);
    ValueError for a field that is not an option or for both ``options`` and fields."""
    from dataclasses import fields

    names = [f.name for f in fields(PlannerOptions)]
    unknown = sorted(set(kw) - set(names))
    if unknown:
        raise ValueError(
            f"{who}: unknown option(s) {', '.join(unknown)}; the PlannerOptions fields are "
            f"{', '.join(names)} (for the planner kind, preset or approach use "
            "footstep_opt.api.make_planner)"
        )
    if options is not None:
        raise ValueError(f"{who}: give options= or its fields as keywords, not both")
    return PlannerOptions(**kw)


class MPCPlanner:
    """The N-step ALIP/DCM MPC planner with adaptive step duration (ALIP-MPC).

    ``MPCPlanner("ipopt", horizon=4, z_bounds="hard")`` builds the options from the
    :class:`PlannerOptions` fields given as keywords. This planner plans every step itself,
    the approach included; :func:`make_planner` (or :func:`footstep_opt.api.make_planner`)
    adds the reference approach of the command line's episodes.

    Parameters
    ----------
    backend : str
        Backend name (:func:`footstep_opt.solvers.backend_patterns`, e.g. ``ipopt``,
        ``sqp-osqp``, ``sqp-osqp-rti``, or a registered one).
    options : PlannerOptions, optional
        The options; or give their fields as keywords (``horizon=4``, ...), not both.
    params : alip.ALIPParams
    step_model : object, optional
        An identified robot model with ``offset(phase, side) -> (2,)`` and
        ``u_gain(phase) -> (2,)``: the affine first step's map
        ``z^1 = sigma^1 z^0 - (1 - g) u^1 + d`` for a call at phase ``t / T`` of the step
        (``T``: the step's last planned duration) (:class:`footstep_opt.sim.calibration.LoopModel`;
        ``ProblemInstance.z_offset``, ``z_u_gain``). None: the ALIP map (10). Its
        ``placement_margin`` (x, y, m; optional) shrinks the stone boxes (15) of the
        instance: the touchdown tracking error the robot's controller leaves.
    """

    name = "mpc"

    def __init__(
        self,
        backend: str = "ipopt",
        options: PlannerOptions | None = None,
        params: alip.ALIPParams | None = None,
        step_model=None,
        **option_fields,
    ):
        if option_fields:
            self.options = _options_from_fields(type(self).__name__, options, option_fields)
        else:
            self.options = options or PlannerOptions()
        self.params = params or alip.ALIPParams()
        self.step_model = step_model
        self.backend_name = backend
        self.horizon = self.options.horizon
        self.backend = cached_backend(
            backend, self.horizon, self.options.z_bounds, self.options.stones
        )
        N = self.horizon
        self._beta = self.options.beta_base ** (4.0 - np.arange(1, N + 1))
        self._alpha = np.tile(np.asarray(self.options.alpha, float), (N, 1))
        # z-bound tightening (x, y), m: once, it depends on the model alone
        residual = getattr(step_model, "residual_rms", (0.0, 0.0))  # None: the ALIP, exact
        self._z_tube = self.options.z_tube * np.asarray(residual, float)
        self.course: Course | None = None

    # -- episode state -----------------------------------------------------------------
    def reset(self, course: Course) -> None:
        """Start an episode on ``course`` (clears plans and warm starts)."""
        self.course = course
        self._field = course if isinstance(course, FieldCourse) else None
        # A stone field plans in the `field` stone mode (exact boxes and the legs' reach on
        # every step); a course of stones in the options' mode.
        mode = "field" if self._field is not None else self.options.stones
        if self.backend.form.stones != mode:
            self.backend = cached_backend(
                self.backend_name, self.horizon, self.options.z_bounds, mode
            )
        self._choice: tuple[int, list[int]] | None = None  # (step, stone ids) of the last plan
        self.backend.reset(full=True)
        self._targets = list(course.targets)
        self._last: Solution | None = None
        self._last_step = -1
        self._last_stance = np.zeros(2)
        self._last_plan: StepPlan | None = None
        self.failures = 0
        self.calls = 0

    def _target(self, i: int) -> Target:
        """Course target ``i``; past the end, virtual steps repeating the last one."""
        if i < len(self._targets):
            return self._targets[i]
        last = self._targets[-1]
        extra = i - len(self._targets) + 1
        side = last.side * (-1) ** extra
        prev = self._target(i - 1)
        center = prev.center + np.array([last.L, side * self.params.step_width + last.W])
        return Target(i, center, np.array(APPROACH_HALF_SIZE), side, False, last.L, last.W)

    def _horizon_targets(self, inp: PlannerInput) -> list[Target]:
        """The targets of steps ``inp.step .. + N`` (on a stone field, its gait)."""
        return [self._target(inp.step + k) for k in range(self.horizon + 1)]

    # -- instance ----------------------------------------------------------------------
    def build_instance(self, inp: PlannerInput) -> ProblemInstance:
        """The problem instance of this planner call (contact frame of the stance foot)."""
        P, opt, N = self.params, self.options, self.horizon
        lam, sd = P.lam, P.sigma_des
        tg = self._horizon_targets(inp)
        centers = np.array([t.center for t in tg[:N]])
        free_half = np.asarray(opt.approach_half_size, float)
        # An identified robot model may state the touchdown tracking error of its
        # controller (``placement_margin``, m per axis): the stone boxes are shrunk by it,
        # so that a plan on a box edge still lands inside the box.
        margin = np.asarray(getattr(self.step_model, "placement_margin", (0.0, 0.0)), float)
        half = np.array(
            [np.maximum(t.half_size - margin, 0.0) if t.is_stone else free_half for t in tg[:N]]
        )
        # Desired steps (11).
        u_des = np.empty((N, 2))
        u_des[0] = centers[0] - inp.stance_world
        if opt.stones == "exact" or self._field is not None or self._last is None:
            u_des[1:] = centers[1:] - centers[:-1]
        else:
            prev_td = self._previous_touchdowns(inp)
            u_des[1:] = centers[1:] - prev_td[: N - 1]
        # z targets (6), (7): side of step k+1 in both readings.
        src = tg[1:] if opt.z_target == "next" else tg[:N]
        L = np.array([t.L for t in src])
        W = np.array([t.W for t in src])
        side_next = np.array([t.side for t in tg[1:]], dtype=float)
        z_des = alip.nominal_dcm(L, W, side_next, sd, P.step_width)
        z_min, z_max = alip.z_bounds_steps(P, side_next)
        if self._z_tube.any():
            shrink = np.minimum(self._z_tube, 0.25 * (z_max - z_min))
            z_min, z_max = z_min + shrink, z_max - shrink
        # Step 1 may not end before the next planner call, unless the previous plan of
        # this step already ends before it: then it may still end there (a lower bound of
        # t + period would push every touchdown onto the planner's 40 ms grid).
        sig_min = np.full(N, P.sigma_min)
        sig_max = np.full(N, P.sigma_max)
        lead = opt.period
        prev = self._last_plan
        if prev is not None and self._last_step == inp.step and prev.T < inp.t + opt.period:
            lead = MIN_REMAINING
        T1_min = min(max(P.T_min, inp.t + lead), P.T_max)
        sig_min[0] = math.exp(lam * T1_min)
        z0 = alip.initial_dcm_estimate(P, inp.xi, inp.t)
        # phase of this call in the step (an identified step model is phase-based): the
        # step's last plan's duration, T_des before the first plan of the step
        T_ref = prev.T if (prev is not None and self._last_step == inp.step) else P.T_des
        phase = inp.t / max(T_ref, 1e-3)
        u_min, u_max = u_des - half, u_des + half
        if math.isfinite(opt.swing_reach_acc) and inp.swing_world is not None:
            vel = np.zeros(2) if inp.swing_vel is None else np.asarray(inp.swing_vel, float)
            c, h = swing_reach(
                np.asarray(inp.swing_world, float) - inp.stance_world,
                vel,
                max(T_ref - inp.t, 0.0),
                opt.swing_reach_acc,
            )
            u_min[0], u_max[0] = clip_box_to_reach(u_min[0], u_max[0], c, h)
        alpha = self._alpha
        free = [k for k in range(N) if not tg[k].is_stone]
        if free and opt.approach_position_weight != 1.0:
            alpha = alpha.copy()
            alpha[free, 3:] *= opt.approach_position_weight
        return ProblemInstance(
            horizon=N,
            lam=lam,
            z0=z0,
            u_des=u_des,
            z_des=z_des,
            sigma_des=np.full(N, sd),
            u_min=u_min,
            u_max=u_max,
            z_min=z_min,
            z_max=z_max,
            sigma_min=sig_min,
            sigma_max=sig_max,
            alpha=alpha,
            beta=self._beta,
            z_offset=(
                np.zeros(2)
                if self.step_model is None
                else self.step_model.offset(phase, inp.swing_side)
            ),
            z_u_gain=(np.zeros(2) if self.step_model is None else self.step_model.u_gain(phase)),
        )

    def _previous_touchdowns(self, inp: PlannerInput) -> np.ndarray:
        """World touchdowns of the previous plan for steps ``inp.step .. + N-1``."""
        last = self._last
        td = self._last_stance + np.cumsum(last.u, axis=0)
        shift = inp.step - self._last_step
        td = td[shift:]
        if len(td) < self.horizon:
            pad = [self._target(inp.step + len(td) + j).center for j in range(self.horizon)]
            td = np.vstack([td, pad[: self.horizon - len(td)]]) if len(td) else np.array(pad)
        return td

    def _warm_start(self, inp: PlannerInput) -> np.ndarray | None:
        """Previous solution, shifted by one step after a touchdown."""
        if self._last is None or self._last.x is None:
            return None
        shift = inp.step - self._last_step
        if shift == 0:
            return self._last.x
        F = self.backend.form
        V = F.vars
        z, sig, u = self._last.z, self._last.sigma, self._last.u
        k = min(shift, self.horizon - 1)
        z = np.vstack([z[k:], np.repeat(z[-1:], k, axis=0)])
        sig = np.concatenate([sig[k:], np.repeat(sig[-1:], k)])
        u = np.vstack([u[k:], np.repeat(u[-1:], k, axis=0)])
        return V.pack(z, sig, u)

    # -- stone fields ------------------------------------------------------------------
    def field_instance(self, inp: PlannerInput, inst: ProblemInstance) -> FieldInstance:
        """The region-choice instance of this call on a stone field (or, on a course of
        stones, the one box per step of ``inst``): the candidates of each field and exit
        step (:func:`footstep_opt.field_planning.candidates`), the approach's own box."""
        return field_planning.field_instance(self, inp, inst)

    def _plan_field(self, inp: PlannerInput) -> tuple[ProblemInstance, Solution]:
        """Choose the stones and plan: jointly with timing (a region-choice backend), or
        the greedy stones then the backend."""
        inst = self.build_instance(inp)
        finst = self.field_instance(inp, inst)
        warm = self._warm_start(inp)
        search = field_planning.field_search(self.backend)
        if search is not None:
            sol = search.solve(finst, warm_start=warm, warm_choice=self._warm_choice(inp, finst))
            choice = sol.info.get("choice")
            if not sol.ok and sol.status == "infeasible":
                # No choice of stones is a step the legs can take (a gap wider than the
                # reach): the greedy stones, as the other backends would plan.
                choice = field_planning.greedy_choice(finst)
                sol = self.backend.solve(finst.assign(choice), warm_start=warm, certify=False)
        else:
            choice = field_planning.greedy_choice(finst)
            sol = self.backend.solve(finst.assign(choice), warm_start=warm, certify=False)
        if choice is None:
            return finst.assign([0] * finst.horizon), sol
        sol.info["stones"] = [int(finst.ids[k][j]) for k, j in enumerate(choice)]
        return finst.assign(choice), sol

    def _warm_choice(self, inp: PlannerInput, finst: FieldInstance) -> list[int] | None:
        """The last plan's stones, shifted to this call's steps, as candidate indices
        (the warm start of the choice; None where a stone is no longer a candidate)."""
        if self._choice is None:
            return None
        step0, ids = self._choice
        ids = ids[inp.step - step0 :]
        out = []
        for k in range(finst.horizon):
            if k < len(ids) and ids[k] in finst.ids[k]:
                out.append(finst.ids[k].index(ids[k]))
            else:
                out.append(0)
        return out

    # -- the call ----------------------------------------------------------------------
    def plan(self, inp: PlannerInput) -> StepPlan:
        """Solve the MPC for the current state; never raises for a finite state."""
        self.calls += 1
        if self._field is not None:
            inst, sol = self._plan_field(inp)
        else:
            inst = self.build_instance(inp)
            sol = self.backend.solve(inst, warm_start=self._warm_start(inp), certify=False)
        if sol.ok and "stones" in sol.info:
            self._choice = (inp.step, list(sol.info["stones"]))
        if sol.ok:
            self._last, self._last_step = sol, inp.step
            self._last_stance = np.asarray(inp.stance_world, float).copy()
            plan = StepPlan(
                touchdown_world=inp.stance_world + sol.u[0],
                T=float(sol.T[0]),
                u=sol.u,
                durations=sol.T,
                z=sol.z,
                ok=True,
                solve_ms=sol.solve_ms,
                status=sol.status,
            )
            self._last_plan = plan
        else:
            self.failures += 1
            plan = self._fallback(inp, sol)
        # What the ankle strategy of the loops needs (ALIP model of this call, contact frame
        # of the stance foot): the initial DCM of the next step that this plan gives with a
        # zero CoP offset, and its nominal target (6), (7).
        td_rel = np.asarray(plan.touchdown_world, float) - np.asarray(inp.stance_world, float)
        plan.extra["z_pred"] = (
            math.exp(self.params.lam * plan.T) * inst.z0
            - (1.0 - inst.z_u_gain) * td_rel
            + inst.z_offset
        )
        plan.extra["z_des"] = inst.z_des[0].copy()
        if "stones" in sol.info:
            plan.extra["stones"] = list(sol.info["stones"])
        return plan

    def _fallback(self, inp: PlannerInput, sol: Solution) -> StepPlan:
        """Keep the last valid plan (shifted after a touchdown), or aim at the target."""
        last = self._last
        if last is not None:
            shift = inp.step - self._last_step
            if shift < len(last.u):
                td = self._last_stance + np.cumsum(last.u, axis=0)[shift]
                T = float(last.T[shift])
                return StepPlan(
                    td,
                    T,
                    last.u[shift:],
                    last.T[shift:],
                    last.z[shift:],
                    ok=False,
                    solve_ms=sol.solve_ms,
                    status=sol.status,
                )
        tgt = self._target(inp.step)
        T = max(self.params.T_des, inp.t + self.options.period)
        return StepPlan(
            tgt.center.copy(),
            T,
            np.zeros((0, 2)),
            np.zeros(0),
            np.zeros((0, 2)),
            ok=False,
            solve_ms=sol.solve_ms,
            status=sol.status,
        )


class ALIPQPPlanner(MPCPlanner):
    """One-step ALIP-QP baseline (Khadiv et al., the paper's [16]) on Clarabel.

    Same instance building as the MPC with N = 1 (so the same bound modes), with its own
    weights and DCM-offset target (module docstring): the weights are ``options.alpha``
    (:func:`qp_alpha` resolves the presets), the target rule ``options.qp_target``. On
    continuous ground the step is bounded by the kinematic limits (module docstring).
    """

    name = "qp"

    def __init__(
        self,
        options: PlannerOptions | None = None,
        params: alip.ALIPParams | None = None,
        step_model=None,
        weights: str | tuple = "tuned",
    ):
        base = options or PlannerOptions()
        # N = 1: beta^1 only scales the cost; the paper's keeps the tuned weights' scale
        opts = replace(
            base,
            horizon=1,
            z_target="paper",
            alpha=qp_alpha(weights),
            beta_base=PAPER_BETA_BASE,
        )
        super().__init__("alip-qp", opts, params, step_model)

    def reset(self, course: Course) -> None:
        super().reset(course)
        # The desired average gait of the course (Khadiv et al.'s v_des * T_des): its mean
        # stone step.
        self._gait = (float(np.mean(course.L)), float(np.mean(course.W)))

    def build_instance(self, inp: PlannerInput) -> ProblemInstance:
        inst = super().build_instance(inp)
        P = self.params
        tg = self._target(inp.step)
        changes = {}
        if self.options.qp_target == "gait" and tg.is_stone:
            side_next = np.array([self._target(inp.step + 1).side], dtype=float)
            L, W = self._gait
            changes["z_des"] = alip.nominal_dcm(
                np.array([L]), np.array([W]), side_next, P.sigma_des, P.step_width
            )
        # Kinematic bounds (21)-(23) of the step from the stance foot (Khadiv et al.'s
        # l_min..l_max, w_min..w_max) on continuous ground: on a flat course in place of
        # the stone box; on the exit (and approach) targets intersected with their wide
        # box, which alone allows a 0.7 m step or a foot 0.08 m beside the stance foot
        # (the legs' limit is w + W_l_min = 0.10 m): the one-step QP uses that freedom to
        # stop a fast or sideways gait on the first exit step. An axis on which the box
        # lies wholly outside the limits keeps the box (never infeasible).
        flat_stone = self.course is not None and self.course.flat and tg.is_stone
        if flat_stone or not tg.is_stone:
            wlo, whi = P.W_limits(tg.side)
            y0 = tg.side * P.step_width
            k_min = np.array([[P.L_min, y0 + wlo]])
            k_max = np.array([[P.L_max, y0 + whi]])
            if flat_stone:
                lo, hi = k_min, k_max
            else:
                lo = np.maximum(inst.u_min, k_min)
                hi = np.minimum(inst.u_max, k_max)
                empty = lo > hi
                lo[empty], hi[empty] = inst.u_min[empty], inst.u_max[empty]
            changes["u_min"], changes["u_max"] = lo, hi
        return replace(inst, **changes) if changes else inst


class ReferenceApproach:
    """Approach steps by a reference planner, the stones by the planner under test.

        The paper drives the approach separately ("we only control the robot to reach an
        appropriate x-velocity") and makes sure every planner meets the stones from the same
        state. Here the reference is the ALIP-MPC of :data:`REFERENCE_OPTIONS` (N = 4,
    :data:`REFERENCE_BACKEND`),
        which has the first stones in its preview; the planner under test takes over at the
        first stone. Approach
        plans carry ``extra["approach"] = True`` and the loops leave them out of the planner's
        solve times and failure counts.
    """

    def __init__(self, planner: MPCPlanner, reference: MPCPlanner):
        self.planner, self.reference = planner, reference
        self.name = planner.name
        self.backend_name = planner.backend_name
        self.horizon = planner.horizon

    def reset(self, course: Course) -> None:
        self.course = course
        self.planner.reset(course)
        self.reference.reset(course)

    def plan(self, inp: PlannerInput) -> StepPlan:
        if inp.step < self.course.approach_steps:
            plan = self.reference.plan(inp)
            plan.extra["approach"] = True
            return plan
        return self.planner.plan(inp)

    @property
    def failures(self) -> int:
        return self.planner.failures


REFERENCE_OPTIONS = PlannerOptions(beta_base=PAPER_BETA_BASE)
"""Options of the reference approach planner: the defaults with the paper's step weights,
fixed, so that a change of the planner's defaults does not move the state in which every
planner meets the first stone (the approach belongs to the course, not to the planner
under test)."""


def make_planner(
    kind: str = "mpc",
    backend: str = "ipopt",
    horizon: int = 4,
    preset: str | None = None,
    params: alip.ALIPParams | None = None,
    approach: str = "reference",
    step_model=None,
    qp_weights: str | tuple | None = None,
    **options,
) -> MPCPlanner | ReferenceApproach:
    """Planner by name: ``"mpc"`` (any backend) or ``"qp"`` (the one-step ALIP-QP).

    ``options`` override :class:`PlannerOptions` fields (``z_target``, ``z_bounds``,
    ``stones``, ``qp_target``, ...); ``preset="paper"`` starts from the paper's reading.
    ``qp_weights`` (QP only): ``"tuned"`` (default), ``"khadiv"`` or 5 weights; the QP's
    ``qp_target`` defaults to the tuned selection's (:func:`default_qp_target`). ``approach``:
    ``"reference"`` (default) plans the approach steps with the default ALIP-MPC for every
    planner, so that all meet the first stone from the same state; ``"self"`` lets the
    planner plan its own approach. ``step_model``: see :class:`MPCPlanner` (both planners).
    """
    opts = planner_options(kind, horizon, preset, **options)
    return build_planner(kind, backend, opts, params, approach, step_model, qp_weights)


def planner_options(
    kind: str, horizon: int, preset: str | None = None, **options
) -> PlannerOptions:
    """The validated :class:`PlannerOptions` of a planner ``kind`` (``"mpc"``, ``"qp"``):
    ``preset`` (None: ``"best"``) with the ``options`` that are not None; the QP's
    ``qp_target`` defaults to the tuned selection's. Raises ValueError for a bad value."""
    options = {k: v for k, v in options.items() if v is not None}
    if kind == "qp":
        options.setdefault("qp_target", default_qp_target())
    return PlannerOptions.preset(preset or "best", horizon=horizon, **options)


def build_planner(
    kind: str,
    backend: str,
    opts: PlannerOptions,
    params: alip.ALIPParams | None = None,
    approach: str = "reference",
    step_model=None,
    qp_weights: str | tuple | None = None,
) -> MPCPlanner | ReferenceApproach:
    """A fresh planner from validated options (:func:`planner_options`); the arguments
    are :func:`make_planner`'s."""
    if kind == "mpc":
        planner: MPCPlanner = MPCPlanner(backend, opts, params, step_model)
    elif kind == "qp":
        planner = ALIPQPPlanner(opts, params, step_model, weights=qp_weights or "tuned")
    else:
        raise ValueError(f"unknown planner {kind!r} (expected 'mpc' or 'qp')")
    if approach == "self":
        return planner
    if approach != "reference":
        raise ValueError(f"approach must be 'reference' or 'self', got {approach!r}")
    return ReferenceApproach(
        planner, MPCPlanner(REFERENCE_BACKEND, REFERENCE_OPTIONS, params, step_model)
    )
