"""ALIP model, DCM and the step-to-step map of the initial DCM (paper Section II, Appendix).

Conventions used throughout the package
---------------------------------------
* Frames: every contact frame is world-aligned (no yaw) with its origin at the centre of
  the stance foot. x forward, y left, z up. Units are metres, seconds, kilograms.
* Step k (k = 1, 2, ...) is the k-th step from now: its swing foot touches down at
  ``u^k`` (relative to the stance foot of step k) after a duration ``T^k``.
* Swing side: ``+1`` when the *left* foot swings (the right foot is the stance foot) and
  ``-1`` when the right foot swings. The lateral step is ``u_y = side * w + W``.
* ``sigma = exp(lambda * T)``.
* ``z^k`` is the initial DCM of step k+1 (in the contact frame of step k+1), so
  ``z^k = sigma^k z^(k-1) - u^k`` (10) with ``z^0`` the initial DCM of the current step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81
"""Gravitational acceleration, m/s^2."""


@dataclass(frozen=True)
class ALIPParams:
    """Physical and gait parameters of the ALIP model.

    Parameters
    ----------
    mass : float
        Robot mass, kg (Digit v3: about 48 kg).
    height : float
        Constant CoM height above the contact point ``z_0``, m.
    g : float
        Gravity, m/s^2.
    step_width : float
        In-place step width ``w`` (distance between foot centres), m (paper: 0.28).
    T_des, T_min, T_max : float
        Desired step duration and its bounds (21), s.
    L_min, L_max : float
        Mechanical limits of the forward step (22), m.
    W_l_min, W_l_max : float
        Mechanical limits of the lateral deviation of a *left* swing step (23), m;
        the right swing limits are mirrored: ``[-W_l_max, -W_l_min]``.
    """

    mass: float = 48.0
    height: float = 0.9
    g: float = GRAVITY
    step_width: float = 0.28
    T_des: float = 0.5
    T_min: float = 0.35
    T_max: float = 0.65
    L_min: float = -0.5
    L_max: float = 0.5
    W_l_min: float = -0.18
    W_l_max: float = 0.22

    def __post_init__(self) -> None:
        if not (self.mass > 0 and self.height > 0 and self.g > 0):
            raise ValueError("mass, height and g must be positive")
        if not (0 < self.T_min <= self.T_des <= self.T_max):
            raise ValueError("need 0 < T_min <= T_des <= T_max")
        if not (self.L_min < self.L_max and self.W_l_min < self.W_l_max):
            raise ValueError("step limits must satisfy min < max")

    @property
    def lam(self) -> float:
        """lambda = sqrt(g / z_0), 1/s."""
        return float(np.sqrt(self.g / self.height))

    def sigma(self, T: float | np.ndarray) -> float | np.ndarray:
        """sigma = exp(lambda T) for a step duration T (s)."""
        return (
            np.exp(self.lam * np.asarray(T, dtype=float))
            if np.ndim(T)
            else float(np.exp(self.lam * T))
        )

    def duration(self, sigma: float | np.ndarray) -> float | np.ndarray:
        """Step duration T = ln(sigma) / lambda (s)."""
        return np.log(sigma) / self.lam

    @property
    def sigma_min(self) -> float:
        return float(np.exp(self.lam * self.T_min))

    @property
    def sigma_max(self) -> float:
        return float(np.exp(self.lam * self.T_max))

    @property
    def sigma_des(self) -> float:
        return float(np.exp(self.lam * self.T_des))

    def W_limits(self, side: int) -> tuple[float, float]:
        """Lateral deviation limits ``[W_min, W_max]`` (m) for a swing ``side`` (+1 left)."""
        _check_side(side)
        return (self.W_l_min, self.W_l_max) if side > 0 else (-self.W_l_max, -self.W_l_min)


def _check_side(side: int) -> None:
    if side not in (1, -1):
        raise ValueError(f"swing side must be +1 (left) or -1 (right), got {side!r}")


# ---------------------------------------------------------------------------------------
# Continuous ALIP (1) and DCM (2), (4)
# ---------------------------------------------------------------------------------------


def alip_matrix(params: ALIPParams) -> np.ndarray:
    """State matrix A of (1) for the state ``[x_c, y_c, L_x, L_y]`` (m, m, kg m^2/s, ...)."""
    m, H, g = params.mass, params.height, params.g
    A = np.zeros((4, 4))
    A[0, 3] = 1.0 / (m * H)
    A[1, 2] = -1.0 / (m * H)
    A[2, 1] = -m * g
    A[3, 0] = m * g
    return A


def alip_flow(params: ALIPParams, state: np.ndarray, t: float) -> np.ndarray:
    """Closed-form solution of (1) after time ``t`` (s) from ``state`` (contact frame).

    Uses cosh/sinh of ``lambda t``; exact, no integration error.
    """
    lam = params.lam
    m, H = params.mass, params.height
    c, s = np.cosh(lam * t), np.sinh(lam * t)
    x, y, Lx, Ly = np.asarray(state, dtype=float)
    mHl = m * H * lam
    return np.array(
        [
            c * x + s * Ly / mHl,
            c * y - s * Lx / mHl,
            c * Lx - s * mHl * y,
            c * Ly + s * mHl * x,
        ]
    )


def dcm_from_state(params: ALIPParams, state: np.ndarray) -> np.ndarray:
    """DCM (2) in the contact frame, m, from ``[x_c, y_c, L_x, L_y]``."""
    x, y, Lx, Ly = np.asarray(state, dtype=float)[..., 0:4].T
    k = 1.0 / (params.lam * params.mass * params.height)
    return np.stack([x + k * Ly, y - k * Lx], axis=-1)


def dcm_at(params: ALIPParams, xi0: np.ndarray, t: float) -> np.ndarray:
    """DCM after time ``t`` (s) from its initial value ``xi0`` (4)."""
    return np.asarray(xi0, dtype=float) * np.exp(params.lam * t)


def initial_dcm_estimate(params: ALIPParams, xi_measured: np.ndarray, t: float) -> np.ndarray:
    """Backward estimate (12) of the current step's initial DCM ``z^0`` (m).

    Parameters
    ----------
    xi_measured : array (2,)
        DCM measured at relative time ``t`` in the current contact frame, m.
    t : float
        Time since the start of the current step, s (``t >= 0``).
    """
    if t < 0:
        raise ValueError("relative time t must be >= 0")
    return np.asarray(xi_measured, dtype=float) * np.exp(-params.lam * t)


def step_map(z_prev: np.ndarray, sigma: float, u: np.ndarray) -> np.ndarray:
    """Step-to-step map (10): ``z^k = sigma^k z^(k-1) - u^k``."""
    return sigma * np.asarray(z_prev, dtype=float) - np.asarray(u, dtype=float)


def rollout(z0: np.ndarray, sigma: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Apply (10) for every step: returns ``z`` with shape (N, 2)."""
    z = np.empty((len(sigma), 2))
    prev = np.asarray(z0, dtype=float)
    for k, (s, uk) in enumerate(zip(sigma, u, strict=True)):
        prev = s * prev - uk
        z[k] = prev
    return z


# ---------------------------------------------------------------------------------------
# Nominal initial DCM (6), (7) and viability bounds (24)-(26)
# ---------------------------------------------------------------------------------------


def nominal_dcm_x(L: float | np.ndarray, sigma: float | np.ndarray) -> float | np.ndarray:
    """Nominal initial DCM (6) of a periodic gait with step length ``L`` (m)."""
    return L / (sigma - 1.0)


def nominal_dcm_y(
    side: int | np.ndarray, W: float | np.ndarray, sigma: float | np.ndarray, width: float
) -> float | np.ndarray:
    """Nominal initial lateral DCM (7) of a step whose swing foot is ``side``.

    ``side`` is the swing side of the step that *starts* with this DCM (+1: left swings,
    so the step lands at ``+width + W``). For the periodic gait with alternating sides and
    constant ``W`` this is the fixed point of two applications of (10).
    """
    return side * width / (sigma + 1.0) + W / (sigma - 1.0)


def z_bounds_x(params: ALIPParams) -> tuple[float, float]:
    """Forward viability bounds (24) on the initial DCM, m."""
    zmax = params.L_max / (params.sigma_min - 1.0)
    return -zmax, zmax


def z_bounds_y(params: ALIPParams, side: int) -> tuple[float, float]:
    """Lateral viability bounds (25), (26) of the initial DCM of a ``side``-swing step, m.

    ``side`` is the swing side of the step that starts with this DCM.
    """
    _check_side(side)
    s = params.sigma_min
    w = params.step_width
    lo = w / (s + 1.0) + (-params.W_l_max + params.W_l_min * s) / (s * s - 1.0)
    hi = w / (s + 1.0) + (-params.W_l_min + params.W_l_max * s) / (s * s - 1.0)
    return (lo, hi) if side > 0 else (-hi, -lo)


def nominal_dcm(
    L: np.ndarray, W: np.ndarray, sides: np.ndarray, sigma: float, width: float
) -> np.ndarray:
    """Nominal initial DCMs (6), (7) of steps with lengths ``L``, offsets ``W`` and swing
    ``sides`` (the side of the step that starts with each DCM): an (n, 2) array, m."""
    return np.stack(
        [
            nominal_dcm_x(np.asarray(L, float), sigma),
            nominal_dcm_y(np.asarray(sides, float), np.asarray(W, float), sigma, width),
        ],
        axis=1,
    )


def z_bounds_steps(params: ALIPParams, sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Viability bounds (24)-(26) for initial DCMs of steps swinging ``sides``: (n, 2) each."""
    zx = z_bounds_x(params)
    zy = np.array([z_bounds_y(params, int(s)) for s in sides])
    lo = np.column_stack([np.full(len(zy), zx[0]), zy[:, 0]])
    hi = np.column_stack([np.full(len(zy), zx[1]), zy[:, 1]])
    return lo, hi


ANKLE_BAND = (0.03, 0.03)
"""Default dead band (x, y) of the ankle strategy on the touchdown DCM error, m."""

COP_LIMIT = (0.06, 0.02)
"""Default largest CoP offset (x, y) of the ankle strategy from the sole centre, m (the
Digit sole's half sizes are 0.1175 x 0.04 m)."""


def ankle_cop_offset(
    z_pred: np.ndarray,
    z_target: np.ndarray,
    t_remaining: float,
    lam: float,
    band: np.ndarray,
    limit: np.ndarray,
) -> np.ndarray:
    """CoP offset of the ankle strategy (world x, y from the stance sole centre), m.

    With the centre of pressure held at offset ``d`` for the rest of the step, the ALIP's
    DCM (2) ends at ``p + d + e (xi - p - d)`` with ``e = exp(lambda t_remaining)``, so the
    touchdown DCM moves by ``-(e - 1) d``. The offset removes the part of the predicted
    error ``z_pred - z_target`` that lies outside ``+/- band`` (dead-beat), within
    ``+/- limit``: zero while the stepping plan keeps the DCM within the band, so the ankle
    only adds what foot placement and timing could not.

    Parameters
    ----------
    z_pred : (2,) array
        Initial DCM of the next step predicted from the current state with the current
        plan's duration and touchdown, zero CoP offset, relative to the planned touchdown
        (``StepPlan.extra["z_pred"]`` of the project planners), m.
    z_target : (2,) array
        The planner's nominal target for it ((6), (7)), m.
    t_remaining : float
        Planned time to touchdown, s (no action for less than 1 ms).
    lam : float
        ALIP lambda, 1/s.
    band, limit : (2,) arrays
        Dead band and offset limit, m.
    """
    err = np.asarray(z_pred, dtype=float) - np.asarray(z_target, dtype=float)
    excess = err - np.clip(err, -band, band)
    if t_remaining < 1e-3:
        return np.zeros(2)
    gain = math.expm1(lam * t_remaining)
    return np.clip(excess / gain, -limit, limit)


def plan_cop_offset(
    plan_extra: dict,
    t_remaining: float,
    lam: float,
    band: np.ndarray,
    limit: np.ndarray,
) -> np.ndarray:
    """:func:`ankle_cop_offset` for a plan's ``extra`` (``"z_pred"``, ``"z_des"``), m.

    Zero when the plan does not carry them (a planner other than the project's, or a loop
    fallback plan).
    """
    z_pred, z_des = plan_extra.get("z_pred"), plan_extra.get("z_des")
    if z_pred is None or z_des is None:
        return np.zeros(2)
    return ankle_cop_offset(z_pred, z_des, t_remaining, lam, band, limit)
