"""The MuJoCo loop's model constants: the calibrated step-to-step model and its file.

The MuJoCo Digit does not walk the ALIP of its CoM height: the legs' centroidal angular
momentum makes the CoM velocity differ from ``L / (m H)`` (docs/loops.md). What the
planner needs is a map of the measured state from one step to the next of the ALIP's form
(10). The loop identifies it (``footstep-opt calibrate``) as

* the state ``z_a = c_a + k_a L_a`` of each axis ``a`` (CoM ``c`` relative to the stance
  sole centre, angular momentum ``L`` about it: ``L_a = L_y`` for x, ``-L_x`` for y) with
  ``k_a = 1 / (m sqrt(g H_a))``: the DCM (2) of an ALIP of height ``H_a``
  (``dcm_height``), computed by :class:`~footstep_opt.sim.estimation.StateEstimator`;
* the planner's ALIP ``z^k = exp(lambda T) z^(k-1) - u`` with ``lambda = sqrt(g /
  alip_height)``, the same on both axes, so that the one symbolic formulation with its
  single ``sigma = exp(lambda T)`` (every backend, the ALIP-QP, the ROM and the viability
  oracle) is the robot's model with ``ALIPParams(height=alip_height)``.

For a fixed ``lambda`` the residual of an axis is affine in ``k_a`` (least squares in
closed form), so the fit is a one-dimensional search over ``alip_height``
(:func:`fit_step_model`). The model file is TOML (:func:`write_model`,
:func:`load_model`); the shipped default ``footstep_opt/sim/model.toml`` is the output of
``footstep-opt calibrate --seed 0``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from footstep_opt.alip import GRAVITY, nominal_dcm_x, nominal_dcm_y

MODEL_TOML = Path(__file__).with_name("model.toml")
"""The shipped model file (output of ``footstep-opt calibrate --seed 0``)."""


class ModelFileError(ValueError):
    """A model file that cannot be read (message names the file and the field)."""


@dataclass(frozen=True)
class LoopModel:
    """Model constants of the MuJoCo loop and its planner.

    Attributes
    ----------
    alip_height : float
        Height ``H`` of the planner's ALIP, ``lambda = sqrt(g / H)``, m.
    dcm_height : (float, float)
        Per-axis heights of the estimator's DCM (see the module docstring), m.
    placement_margin : (float, float)
        Touchdown tracking error the planner leaves room for (x, y), m: the stone boxes
        of the planner are shrunk by it (:class:`~footstep_opt.planner.MPCPlanner`).
        Fitted by ``footstep-opt calibrate`` from pushed flat-ground walks
        (:func:`placement_margin_fit`); 0: the boxes as they are.
    fit : dict
        How the constants were fitted (seed, steps, residual RMS and max per axis, m,
        tolerance of a re-run, m); informational.
    source : str
        Where the model came from (file path).
    """

    alip_height: float
    dcm_height: tuple[float, float]
    offset_phase: tuple[float, ...] = (0.0,)
    offset_x: tuple[float, ...] = (0.0,)
    offset_y: tuple[float, ...] = (0.0,)
    gain_x: tuple[float, ...] = (0.0,)
    gain_y: tuple[float, ...] = (0.0,)
    placement_margin: tuple[float, float] = (0.0, 0.0)
    fit: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)
    source: str = field(default="", compare=False, hash=False)

    def __post_init__(self) -> None:
        # a one-value profile (the default 0) holds on the whole time grid
        n = len(self.offset_phase)
        for name in ("offset_x", "offset_y", "gain_x", "gain_y"):
            v = tuple(getattr(self, name))
            if len(v) == 1 and n > 1:
                object.__setattr__(self, name, v * n)
            elif len(v) != n:
                raise ValueError(f"LoopModel.{name}: {len(v)} values for {n} times")

    @property
    def lam(self) -> float:
        """Planner lambda, 1/s."""
        return math.sqrt(GRAVITY / self.alip_height)

    @property
    def residual_rms(self) -> tuple[float, float]:
        """Step-to-step residual RMS of the fit (x, y), m: the measured initial DCM minus
        the model's prediction on the calibration walks (``[fit] residual_rms_m``; 0 for a
        model file without it). :attr:`PlannerOptions.z_tube
        <footstep_opt.planner.PlannerOptions.z_tube>` tightens the z bounds by it."""
        r = self.fit.get("residual_rms_m", (0.0, 0.0))
        try:
            x, y = (float(v) for v in r)
        except (TypeError, ValueError):
            return (0.0, 0.0)
        return (x, y) if all(math.isfinite(v) and v >= 0 for v in (x, y)) else (0.0, 0.0)

    def offset(self, phase: float, side: int) -> np.ndarray:
        """In-step offset ``d`` of the first step's map (x, y), m, at a planner call.

        ``z^1 = exp(lambda (T - t)) xi(t) - (1 - g) u + d`` for a call at the step's phase
        ``t / T`` (the step time over the planned duration): linear interpolation of the
        fitted profile (held beyond its ends); the lateral part changes sign with the swing
        ``side`` (+1: left foot swings).
        """
        tt = self.offset_phase
        return np.array(
            [np.interp(phase, tt, self.offset_x), side * np.interp(phase, tt, self.offset_y)]
        )

    def u_gain(self, phase: float) -> np.ndarray:
        """Gain ``g`` (x, y) of the first step's map on its own step ``u`` at the call's
        phase ``t / T`` (see :meth:`offset`; dimensionless, the profile on
        ``offset_phase``, held beyond its ends)."""
        tt = self.offset_phase
        return np.array([np.interp(phase, tt, self.gain_x), np.interp(phase, tt, self.gain_y)])

    def describe(self) -> dict[str, Any]:
        """Fields for ``summary.json`` (``planner_model``)."""
        return {
            "dcm_height_m": list(self.dcm_height),
            "in_step_offset": {
                "phase": list(self.offset_phase),
                "x_m": list(self.offset_x),
                "y_side_m": list(self.offset_y),
                "u_gain_x": list(self.gain_x),
                "u_gain_y": list(self.gain_y),
            },
            "placement_margin_m": list(self.placement_margin),
            "model_file": self.source,
        }


def write_model(path: str | Path, model: LoopModel, header: str = "") -> Path:
    """Write ``model`` as TOML (``[model]`` constants, ``[fit]`` how they were fitted)."""
    p = Path(path)
    if p.parent and not p.parent.exists():
        p.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {ln}" for ln in header.splitlines()] if header else []
    lines += [
        "[model]",
        "# planner ALIP: lambda = sqrt(g / alip_height_m) (both axes)",
        f"alip_height_m = {model.alip_height:.6f}",
        "# estimator DCM: z_a = c_a + L_a / (m sqrt(g H_a)), H = dcm_height_m (x, y)",
        f"dcm_height_m = [{model.dcm_height[0]:.6f}, {model.dcm_height[1]:.6f}]",
        "# first-step map from a planner call at step time t, phase p = t / T (T planned):",
        "#   z1 = exp(lambda (T - t)) xi(t) - (1 - g(p)) u + (d_x(p), side d_y(p)),",
        "#   d(0) = g(0) = 0 (the step-to-step map is the ALIP's)",
        f"offset_phase = {_toml_value([round(v, 6) for v in model.offset_phase])}",
        f"offset_x_m = {_toml_value([round(v, 6) for v in model.offset_x])}",
        f"offset_y_side_m = {_toml_value([round(v, 6) for v in model.offset_y])}",
        f"u_gain_x = {_toml_value([round(v, 6) for v in model.gain_x])}",
        f"u_gain_y = {_toml_value([round(v, 6) for v in model.gain_y])}",
        "# touchdown tracking error the planner's stone boxes are shrunk by (x, y)",
        f"placement_margin_m = [{model.placement_margin[0]:.6f}, {model.placement_margin[1]:.6f}]",
        "",
        "[fit]",
    ]
    for k, v in model.fit.items():
        lines.append(f"{k} = {_toml_value(v)}")
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def load_model(path: str | Path | None = None) -> LoopModel:
    """Read a model file (None: the shipped :data:`MODEL_TOML`).

    Raises
    ------
    ModelFileError
        Missing file, bad TOML or a missing/invalid field (the message names it).
    """
    p = Path(path) if path is not None else MODEL_TOML
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelFileError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ModelFileError(f"{p}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(f"{p}: invalid TOML: {e}") from None
    m = data.get("model")
    if not isinstance(m, dict):
        raise ModelFileError(f"{p}: missing table [model]")
    H = m.get("alip_height_m")
    if not isinstance(H, int | float) or not 0.3 <= H <= 3.0:
        raise ModelFileError(f"{p}: model.alip_height_m must be a number in [0.3, 3] m")
    dh = m.get("dcm_height_m")
    if (
        not isinstance(dh, list)
        or len(dh) != 2
        or not all(isinstance(h, int | float) and 0.3 <= h <= 3.0 for h in dh)
    ):
        raise ModelFileError(f"{p}: model.dcm_height_m must be two numbers in [0.3, 3] m")
    prof = []
    n_t = len(m.get("offset_phase", [0.0])) if isinstance(m.get("offset_phase"), list) else 1
    for key in ("offset_phase", "offset_x_m", "offset_y_side_m", "u_gain_x", "u_gain_y"):
        v = m.get(key, [0.0] * n_t)
        if not isinstance(v, list) or not v or not all(isinstance(x, int | float) for x in v):
            raise ModelFileError(f"{p}: model.{key} must be a non-empty list of numbers")
        prof.append(tuple(float(x) for x in v))
    if len({len(v) for v in prof}) != 1:
        raise ModelFileError(
            f"{p}: model.offset_*, u_gain_*: the profile lists must have equal lengths"
        )
    if any(b <= a for a, b in zip(prof[0], prof[0][1:], strict=False)):
        raise ModelFileError(f"{p}: model.offset_phase must be increasing")
    pm = m.get("placement_margin_m", [0.0, 0.0])
    if (
        not isinstance(pm, list)
        or len(pm) != 2
        or not all(isinstance(v, int | float) and 0.0 <= v <= 0.05 for v in pm)
    ):
        raise ModelFileError(f"{p}: model.placement_margin_m must be two numbers in [0, 0.05] m")
    fit = data.get("fit", {})
    return LoopModel(
        alip_height=float(H),
        dcm_height=(float(dh[0]), float(dh[1])),
        offset_phase=prof[0],
        offset_x=prof[1],
        offset_y=prof[2],
        gain_x=prof[3],
        gain_y=prof[4],
        placement_margin=(float(pm[0]), float(pm[1])),
        fit=dict(fit) if isinstance(fit, dict) else {},
        source=str(p),
    )


# ---------------------------------------------------------------------------------------
# Data: randomised flat-ground walking
# ---------------------------------------------------------------------------------------

CAL_L = (0.1, 0.5)
"""Range of the commanded forward steps of the calibration walk, m."""
CAL_W = (-0.12, 0.12)
"""Range of the commanded lateral deviations, m."""
CAL_T = (0.38, 0.62)
"""Range of the commanded step durations, s."""
CAL_BOX = (0.5, 0.2)
"""Half sizes of the boxes around the commanded steps, m (flat ground: wide enough never to
bind, so that the DCM targets of the commanded gait, not the course positions, decide)."""


@dataclass
class StepSample:
    """One step of calibration data (stance frame of the step, m, kg m^2/s, s).

    ``c[j]``, ``L[j]``: CoM and angular momentum about the stance sole centre (the
    per-axis pairs ``(c_x, L_y)``, ``(c_y, -L_x)``) at the planner-call ticks ``t[j]``;
    ``c_next``, ``L_next``: the same at the first tick of the next step (its own frame);
    ``T``: actual duration; ``u``: actual step; ``side``: swing side (+1 left).
    """

    t: np.ndarray
    c: np.ndarray
    L: np.ndarray
    c_next: np.ndarray
    L_next: np.ndarray
    T: float
    u: np.ndarray
    side: int


def calibration_course(seed: int, n_steps: int):
    """Flat course with uniformly random commanded steps and durations.

    Returns ``(course, T_cmd)``: ``course`` (``flat``; the usual approach, then ``n_steps``
    steps with L in :data:`CAL_L`, W in :data:`CAL_W`) and the commanded duration of every
    course step (approach steps: 0.5 s), s.
    """
    from footstep_opt.terrain import build_course

    rng = np.random.default_rng(seed)
    L = rng.uniform(*CAL_L, n_steps)
    W = rng.uniform(*CAL_W, n_steps)
    course = build_course("calibration", L, W, flat=True)
    T = np.concatenate([np.full(course.approach_steps, 0.5), rng.uniform(*CAL_T, n_steps)])
    return course, T


CAL_TIMING_WEIGHT = 20.0
"""Weight of the commanded duration in the calibration walk (the MPC's is 1 per sigma^2)."""
CAL_POSITION_FACTOR = 0.01
"""Factor on the MPC's position weights in the calibration walk: the commanded gait is
followed through its nominal DCM targets; where the feet land matters little on flat
ground (the data are the actual steps)."""


class CommandedTimingPlanner:
    """The MPC steered towards each step's commanded duration, with wide boxes.

    Wraps an :class:`~footstep_opt.planner.MPCPlanner` (``approach="self"``): every call's
    instance has ``sigma_des = exp(lambda T_cmd)`` per step with the timing weight
    :data:`CAL_TIMING_WEIGHT` (the bounds stay the MPC's, so the planner can still save a
    step), and boxes grown to :data:`CAL_BOX`.
    """

    name = "calibration"

    def __init__(self, mpc: Any, T_cmd: np.ndarray) -> None:
        self.mpc, self.T_cmd = mpc, np.asarray(T_cmd, dtype=float)
        self.params = mpc.params
        self.backend_name = mpc.backend_name
        self.horizon = mpc.horizon
        base = mpc.build_instance

        def build(inp):
            inst = base(inp)
            P = mpc.params
            N = inst.horizon
            last = len(self.T_cmd) - 1
            idx = np.minimum(inp.step + np.arange(N + 1), last)
            sig_all = np.exp(P.lam * self.T_cmd[idx])
            sig = sig_all[:N]
            # z targets: the nominal DCM (6), (7) of the next step's commanded L, W and T
            nxt = [mpc._target(inp.step + k + 1) for k in range(N)]
            z_des = np.array(
                [
                    [nominal_dcm_x(t.L, sg), nominal_dcm_y(t.side, t.W, sg, P.step_width)]
                    for t, sg in zip(nxt, sig_all[1:], strict=True)
                ]
            )
            # commanded steps relative to the stance foot (not the course's world positions:
            # the robot drifts from them on flat ground), boxes CAL_BOX around them
            cur = [mpc._target(inp.step + k) for k in range(N)]
            u_des = np.array([[t.L, t.side * P.step_width + t.W] for t in cur])
            if inp.step < 2:  # from standing: the course's own first steps
                u_des = inst.u_des
            box = np.asarray(CAL_BOX)
            alpha = np.asarray(inst.alpha, dtype=float).copy()
            alpha[:, 2] = np.maximum(alpha[:, 2], CAL_TIMING_WEIGHT)
            alpha[:, 3:] *= CAL_POSITION_FACTOR
            return replace_instance(
                inst, sigma_des=sig, alpha=alpha, z_des=z_des,
                u_des=u_des, u_min=u_des - box, u_max=u_des + box,
            )  # fmt: skip

        mpc.build_instance = build

    def reset(self, course) -> None:
        self.mpc.reset(course)

    def plan(self, inp):
        return self.mpc.plan(inp)


def replace_instance(inst, **kw):
    """A copy of a :class:`~footstep_opt.instance.ProblemInstance` with fields replaced."""
    from dataclasses import fields

    vals = {f.name: getattr(inst, f.name) for f in fields(inst) if f.init}
    vals.update(kw)
    return type(inst)(**vals)


def samples_from_ticks(records, ticks, period: float, lock: float) -> list[StepSample]:
    """Step samples from episode records and per-tick ``(step, t, c, L)`` states."""
    by_step: dict[int, list] = {}
    for k, t, c, L in ticks:
        by_step.setdefault(k, []).append((t, c, L))
    out = []
    for r in records:
        k = r.course_step
        cur, nxt = by_step.get(k), by_step.get(k + 1)
        if not cur or not nxt or nxt[0][0] != 0.0:
            continue
        T = float(r.actual_T)
        sel = [
            s for s in cur
            if abs(s[0] / period - round(s[0] / period)) < 1e-6 and s[0] <= T - lock + 1e-9
        ]  # fmt: skip
        if not sel or sel[0][0] != 0.0:
            continue
        out.append(
            StepSample(
                t=np.array([s[0] for s in sel]),
                c=np.array([s[1] for s in sel]),
                L=np.array([s[2] for s in sel]),
                c_next=nxt[0][1],
                L_next=nxt[0][2],
                T=T,
                u=np.array([r.touchdown_x - r.stance_x, r.touchdown_y - r.stance_y]),
                side=int(r.side),
            )
        )
    return out


# ---------------------------------------------------------------------------------------
# Fit
# ---------------------------------------------------------------------------------------


PHASE_GRID = tuple(round(0.1 * j, 1) for j in range(11))
"""Phases ``t / T`` of the in-step profiles (0 to 1, every 0.1; linear in between: about
two to three planner calls per interval at T = 0.4-0.6 s, so every node is well determined)."""


def _hat(phase: np.ndarray) -> np.ndarray:
    """Linear-interpolation weights of ``phase`` on :data:`PHASE_GRID`: (n, J)."""
    grid = np.asarray(PHASE_GRID)
    p = np.clip(np.asarray(phase, dtype=float), grid[0], grid[-1])
    W = np.zeros((p.size, grid.size))
    i = np.minimum(np.searchsorted(grid, p, side="right") - 1, grid.size - 2)
    f = (p - grid[i]) / (grid[i + 1] - grid[i])
    W[np.arange(p.size), i] = 1.0 - f
    W[np.arange(p.size), i + 1] = f
    return W


def _terms(samples: list[StepSample], lam: float, starts_only: bool):
    """Prediction terms of every (step, planner call): per axis the error of the next
    initial DCM is ``a + k b - sgn d(t)`` (``sgn`` = 1 for x, the swing side for y).

    Returns ``a (n, 2), b (n, 2), phase (n,) = t / T, side (n,), u (n, 2)``
    (the model's error is ``a + k b - sgn d(t) - g(t) u``).
    """
    a_l, b_l, j_l, s_l, u_l = [], [], [], [], []
    for s in samples:
        n = 1 if starts_only else len(s.t)
        e = np.exp(lam * (s.T - s.t[:n]))[:, None]
        a_l.append(s.c_next[None, :] - e * s.c[:n] + s.u[None, :])
        b_l.append(s.L_next[None, :] - e * s.L[:n])
        j_l.append(s.t[:n] / s.T)
        s_l.append(np.full(n, s.side, dtype=float))
        u_l.append(np.repeat(s.u[None, :], n, axis=0))
    return (
        np.vstack(a_l), np.vstack(b_l), np.concatenate(j_l), np.concatenate(s_l),
        np.vstack(u_l),
    )  # fmt: skip


def residuals(samples: list[StepSample], model: LoopModel, starts_only: bool = True) -> np.ndarray:
    """Prediction errors of the next initial DCM under ``model`` ((n, 2), m): from each
    step's start (the model residual of docs/outputs.md) or from every planner-call tick."""
    a, b, ph, side, u = _terms(samples, model.lam, starts_only)
    k = 1.0 / (MASS * np.sqrt(GRAVITY * np.asarray(model.dcm_height)))
    d = np.array([model.offset(pp, int(sd)) for pp, sd in zip(ph, side, strict=True)])
    g = np.array([model.u_gain(pp) for pp in ph])
    return a + k[None, :] * b - d.reshape(-1, 2) - g.reshape(-1, 2) * u


MASS = 47.96
"""Mass of the MuJoCo Digit (``DigitModel.mass``), kg."""


def _fit_fixed_lambda(samples: list[StepSample], lam: float):
    """Least squares in ``k_a`` and the profiles ``d_a``, ``g_a`` on :data:`PHASE_GRID`
    (linear between the nodes, ``d(0) = g(0) = 0``; nodes beyond the last phase seen hold
    the last fitted value)."""
    a, b, ph, side, u = _terms(samples, lam, starts_only=False)
    J = len(PHASE_GRID)
    H = _hat(ph)
    last = min(int(np.searchsorted(PHASE_GRID, ph.max(), side="left")), J - 1)
    nodes = list(range(1, last + 1))
    k, prof, gain, res = np.zeros(2), np.zeros((J, 2)), np.zeros((J, 2)), np.zeros_like(a)
    nu = len(nodes)
    for ax in range(2):
        sgn = np.ones_like(side) if ax == 0 else side
        Hn = H[:, nodes]
        A = np.column_stack([b[:, ax], -(sgn[:, None] * Hn), -(u[:, ax][:, None] * Hn)])
        sol, *_ = np.linalg.lstsq(A, -a[:, ax], rcond=None)
        k[ax] = sol[0]
        prof[nodes, ax] = sol[1 : 1 + nu]
        gain[nodes, ax] = sol[1 + nu :]
        res[:, ax] = a[:, ax] + A @ sol
    prof[last + 1 :] = prof[last]
    gain[last + 1 :] = gain[last]
    return k, prof, gain, res


def fit_step_model(
    samples: list[StepSample], H_range: tuple[float, float] = (0.6, 1.3)
) -> tuple[LoopModel, dict[str, Any]]:
    """Least-squares fit of ``alip_height``, ``dcm_height`` and the in-step profiles.

    The objective is the sum of squared prediction errors of the next initial DCM from
    every planner-call tick of every step (what the planner uses), both axes. For a fixed
    ``lambda`` the problem is linear in ``k_a`` and the profiles (``d(0) = g(0) = 0``: the
    step-to-step map is the ALIP's); ``alip_height`` is found by a grid (2 cm) and a
    bounded scalar search.
    """
    from scipy.optimize import minimize_scalar

    def cost(H: float) -> float:
        return float(np.sum(_fit_fixed_lambda(samples, math.sqrt(GRAVITY / H))[3] ** 2))

    grid = np.arange(H_range[0], H_range[1] + 1e-9, 0.02)
    j = int(np.argmin([cost(h) for h in grid]))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
    opt = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
    H = float(opt.x)
    k, prof, gain, _ = _fit_fixed_lambda(samples, math.sqrt(GRAVITY / H))
    if np.any(k <= 0):
        raise ValueError(f"calibration fit: non-positive DCM gain {k} (data too poor)")
    dcm_h = tuple(float(1.0 / (GRAVITY * (ka * MASS) ** 2)) for ka in k)
    model = LoopModel(
        alip_height=H,
        dcm_height=dcm_h,  # type: ignore[arg-type]
        offset_phase=PHASE_GRID,
        offset_x=tuple(float(v) for v in prof[:, 0]),
        offset_y=tuple(float(v) for v in prof[:, 1]),
        gain_x=tuple(float(v) for v in gain[:, 0]),
        gain_y=tuple(float(v) for v in gain[:, 1]),
    )
    r0 = residuals(samples, model, starts_only=True)
    r1 = residuals(samples, model, starts_only=False)
    stats = {
        "steps": len(samples),
        "planner_calls": int(r1.shape[0]),
        "residual_rms_m": [float(v) for v in np.sqrt(np.mean(r0**2, axis=0))],
        "residual_max_m": [float(v) for v in np.max(np.abs(r0), axis=0)],
        "residual_mean_m": [float(v) for v in np.mean(r0, axis=0)],
        "planner_call_rms_m": [float(v) for v in np.sqrt(np.mean(r1**2, axis=0))],
    }
    return model, stats
