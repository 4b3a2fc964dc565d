"""Swing-foot trajectory in the phase variable, re-targeted continuously.

Horizontal motion (x, y, world frame, m): a quintic in the phase ``tau`` from the lift-off
position to the touchdown target with zero velocity and acceleration at both ends, over
``[0, xy_end]`` (``xy_end <= 1``: the foot arrives above its target before the planned
touchdown and descends vertically for the rest, so that a lag of the foot behind its
reference has time to decay and a late touchdown adds no horizontal motion). When the target
changes at phase ``tau_i`` the remaining motion is replaced by a new quintic on
``[tau_i, xy_end]`` (on ``[tau_i, 1]`` once ``tau_i > xy_end - MIN_XY_SPAN``) that starts
from the current desired position, ``d/dtau`` and ``d2/dtau2``, so the desired trajectory
stays C2 in ``tau``.

Vertical motion: ``z(tau) = z0 + (zT - z0) s(tau) + h 64 tau^3 (1 - tau)^3
+ v_td tau^2 (tau - 1)`` with the quintic blend ``s`` (zero velocity and acceleration at both
ends), apex height ``h`` above the straight line (``h`` at ``tau = 0.5`` when ``v_td = 0``) and
the touchdown slope ``v_td = dz/dtau`` at ``tau = 1`` (m per unit phase; negative: the foot
is still moving down when it reaches the ground, so that contact happens at ``tau = 1``
rather than by grazing). Lift-off has zero vertical velocity.

Time derivatives use ``d/dt = tau_dot d/dtau`` and ``tau_ddot = 0`` (``tau`` is piecewise
linear, (19), (20)).
"""

from __future__ import annotations

import numpy as np
from numba import njit

MIN_XY_SPAN = 0.05
"""Shortest phase span (dimensionless) of a re-targeted horizontal quintic that still ends at
``xy_end``; a later re-target ends at ``tau = 1``. Set a priori (a re-target closer to
``xy_end`` would ask for an abrupt stop), not tuned; it acts only with ``xy_end < 1``."""


def _quintic_coeffs(p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Coefficients ``c[0..5]`` (rows) of ``p(s) = sum c_k s^k`` on ``s in [0, 1]``.

    Boundary values: ``p(0) = p0, p'(0) = v0, p''(0) = a0, p(1) = p1, p'(1) = p''(1) = 0``.
    """
    c0, c1, c2 = p0, v0, 0.5 * a0
    # remaining: c3 + c4 + c5 = p1 - c0 - c1 - c2 = r0
    #            3 c3 + 4 c4 + 5 c5 = -c1 - 2 c2 = r1
    #            6 c3 + 12 c4 + 20 c5 = -2 c2 = r2
    r0 = p1 - c0 - c1 - c2
    r1 = -c1 - 2.0 * c2
    r2 = -2.0 * c2
    c3 = 10.0 * r0 - 4.0 * r1 + 0.5 * r2
    c4 = -15.0 * r0 + 7.0 * r1 - r2
    c5 = 6.0 * r0 - 3.0 * r1 + 0.5 * r2
    return np.array([c0, c1, c2, c3, c4, c5])


_M5 = np.linalg.inv(
    np.array(
        [
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, 1, 1, 1, 1, 1],
            [0, 1, 2, 3, 4, 5],
            [0, 0, 2, 6, 12, 20],
        ],
        dtype=float,
    )
)


def _quintic_general(
    p0: float, v0: float, a0: float, p1: float, v1: float, a1: float
) -> np.ndarray:
    """Coefficients of the quintic on ``s in [0, 1]`` with the given end values and
    first/second derivatives in ``s``."""
    return _M5 @ np.array([p0, v0, a0, p1, v1, a1])


def _poly_eval_f(c: tuple[float, ...], s: float) -> tuple[float, float, float]:
    """Value, first and second derivative in ``s`` of the quintic with coefficients ``c``
    (floats: on the per-tick path NumPy's per-call cost would dominate)."""
    c0, c1, c2, c3, c4, c5 = c
    s2, s3, s4 = s * s, s * s * s, s * s * s * s
    p = c0 + c1 * s + c2 * s2 + c3 * s3 + c4 * s4 + c5 * s4 * s
    dp = c1 + 2 * c2 * s + 3 * c3 * s2 + 4 * c4 * s3 + 5 * c5 * s4
    ddp = 2 * c2 + 6 * c3 * s + 12 * c4 * s2 + 20 * c5 * s3
    return p, dp, ddp


class SwingTrajectory:
    """Desired swing-foot position (world, m) as a function of the phase ``tau``.

    Parameters
    ----------
    p0 : (3,) array
        Lift-off position of the swing-foot sole centre, world frame, m.
    target : (2,) or (3,) array
        Touchdown position (x, y) and optionally ground height z, m.
    apex : float
        Lift height above the straight line between lift-off and touchdown, m.
    z_td_offset : float
        Added to the touchdown height, m (a small negative value makes the foot reach the
        ground slightly before ``tau = 1``).
    min_retarget_margin : float
        Kept for compatibility (unused): every re-target re-plans the remaining horizontal
        motion C2-continuously; shifting the old curve made the desired position jump.
    td_slope : float
        ``dz/dtau`` at touchdown (m per unit phase, <= 0); the touchdown speed is
        ``-td_slope * tau_dot`` (m/s).
    v0_tau : (2,) array, optional
        Horizontal ``d/dtau`` at lift-off (m per unit phase; velocity times the planned
        duration). Default zero.
    xy_end : float
        Phase at which the horizontal motion reaches the target, in ``(0, 1]`` (default 1:
        at the planned touchdown).
    """

    def __init__(
        self,
        p0: np.ndarray,
        target: np.ndarray,
        apex: float = 0.1,
        z_td_offset: float = 0.0,
        min_retarget_margin: float = 0.05,
        td_slope: float = 0.0,
        v0_tau: np.ndarray | None = None,
        xy_end: float = 1.0,
    ) -> None:
        if not 0.0 < xy_end <= 1.0:
            raise ValueError(f"xy_end must be in (0, 1], got {xy_end}")
        self.xy_end = float(xy_end)
        self._xy_stop = self.xy_end
        p0 = np.asarray(p0, dtype=float)
        self.p0 = p0.copy()
        self.apex = float(apex)
        self.z_td_offset = float(z_td_offset)
        self.margin = float(min_retarget_margin)
        self.td_slope = float(td_slope)
        self.lift_per_m = 0.3
        """Clearance asked for per metre of remaining horizontal motion on a late re-target."""
        self.lift_min_dist = 0.01
        """Remaining horizontal motion (m) below which a late re-target adds no lift."""
        tgt = np.asarray(target, dtype=float)
        self.z_td = (float(tgt[2]) if tgt.size > 2 else 0.0) + self.z_td_offset
        self.target = tgt[:2].copy()
        self.tau_i = 0.0
        dp0 = np.zeros(2) if v0_tau is None else np.asarray(v0_tau, dtype=float)[:2]
        # d/dtau at lift-off in the quintic's own variable s = tau / xy_end
        self.coef = _quintic_coeffs(p0[:2], dp0 * self.xy_end, np.zeros(2), self.target)
        # vertical re-plan (late re-targets only): quintic + bump on [tau_z, 1]
        self.tau_z: float | None = None
        self.zcoef = np.zeros(6)
        self.zbump = 0.0
        self.n_lifts = 0
        """Re-targets that re-planned the vertical motion with an extra lift."""

    # ---------------------------------------------------------------------------------
    @property
    def coef(self) -> np.ndarray:
        """Coefficients (6, 2) of the horizontal quintic (rows: powers of ``s``)."""
        return self._coef

    @coef.setter
    def coef(self, c: np.ndarray) -> None:
        self._coef = np.asarray(c, dtype=float)
        self._coef_xy = (tuple(self._coef[:, 0].tolist()), tuple(self._coef[:, 1].tolist()))

    @property
    def zcoef(self) -> np.ndarray:
        """Coefficients (6,) of the vertical re-plan's quintic (late re-targets)."""
        return self._zcoef

    @zcoef.setter
    def zcoef(self, c: np.ndarray) -> None:
        self._zcoef = np.asarray(c, dtype=float)
        self._zcoef_f = tuple(self._zcoef.tolist())

    def _xy_f(self, tau: float) -> tuple[float, float, float, float, float, float]:
        """x, y, their first and their second derivatives in ``tau`` (m), as floats."""
        span = self._xy_stop - self.tau_i
        s = min(max((tau - self.tau_i) / span, 0.0), 1.0)
        px, dpx, ddpx = _poly_eval_f(self._coef_xy[0], s)
        py, dpy, ddpy = _poly_eval_f(self._coef_xy[1], s)
        if tau >= self._xy_stop:
            dpx, dpy, ddpx, ddpy = dpx * 0.0, dpy * 0.0, ddpx * 0.0, ddpy * 0.0
        s2 = span * span
        return px, py, dpx / span, dpy / span, ddpx / s2, ddpy / s2

    def _xy(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y and their first/second derivatives in ``tau`` (m, m, m)."""
        px, py, dpx, dpy, ddpx, ddpy = self._xy_f(tau)
        return np.array([px, py]), np.array([dpx, dpy]), np.array([ddpx, ddpy])

    def _z(self, tau: float) -> tuple[float, float, float]:
        if self.tau_z is not None:
            span = 1.0 - self.tau_z
            u = min(max((tau - self.tau_z) / span, 0.0), 1.0)
            z, dz, ddz = _poly_eval_f(self._zcoef_f, u)
            h = self.zbump
            b = 64 * u**3 * (1 - u) ** 3
            db = 192 * u * u * (1 - u) ** 2 * (1 - 2 * u)
            ddb = 384 * u * (1 - u) * (1 - 5 * u + 5 * u * u)
            return z + h * b, (dz + h * db) / span, (ddz + h * ddb) / (span * span)
        t = min(max(tau, 0.0), 1.0)
        z0, z1, h = self.p0[2], self.z_td, self.apex
        s = t**3 * (10 - 15 * t + 6 * t * t)
        ds = 30 * t * t * (1 - t) ** 2
        dds = 60 * t * (1 - t) * (1 - 2 * t)
        b = 64 * t**3 * (1 - t) ** 3
        db = 192 * t * t * (1 - t) ** 2 * (1 - 2 * t)
        ddb = 384 * t * (1 - t) * (1 - 5 * t + 5 * t * t)
        v = self.td_slope
        z = z0 + (z1 - z0) * s + h * b + v * t * t * (t - 1.0)
        dz = (z1 - z0) * ds + h * db + v * (3.0 * t * t - 2.0 * t)
        ddz = (z1 - z0) * dds + h * ddb + v * (6.0 * t - 2.0)
        return z, dz, ddz

    def retarget(self, tau: float, target: np.ndarray) -> None:
        """Change the touchdown point at phase ``tau`` keeping the trajectory C2.

        Parameters
        ----------
        tau : float
            Current phase (dimensionless).
        target : (2,) or (3,) array
            New touchdown position (world, m); a third entry changes the ground height.
        """
        tgt = np.asarray(target, dtype=float)
        if tgt.size > 2:
            self.z_td = float(tgt[2]) + self.z_td_offset
        new = tgt[:2]
        if tau >= 1.0 - 1e-9:
            # the phase is over (late touchdown): hold the new point
            self.tau_i = 1.0 - 1e-9
            self._xy_stop = 1.0
            self.coef = _quintic_coeffs(new, np.zeros(2), np.zeros(2), new)
            self.target = new.copy()
            return
        p, dp, ddp = self._xy(tau)
        stop = self.xy_end if tau <= self.xy_end - MIN_XY_SPAN else 1.0
        span_xy = stop - tau
        span = 1.0 - tau
        d_rem = float(np.linalg.norm(new - p))
        z, dz, ddz = self._z(tau)
        need = min(self.apex, self.lift_per_m * d_rem)
        if tau > 0.5 and d_rem > self.lift_min_dist and z - self.z_td < need:
            # late re-target with the foot close to the ground: re-plan the vertical motion
            # from the current state with a bump so the foot does not scuff and land early
            self.tau_z = float(tau)
            self.zcoef = _quintic_general(
                z, dz * span, ddz * span * span, self.z_td, self.td_slope * span, 0.0
            )
            self.zbump = need - max(z - self.z_td, 0.0)
            self.n_lifts += 1
        self.tau_i = float(tau)
        self._xy_stop = stop
        self.coef = _quintic_coeffs(p, dp * span_xy, ddp * span_xy * span_xy, new)
        self.target = new.copy()

    def evaluate(self, tau: float, tau_dot: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired position (m), velocity (m/s) and acceleration (m/s^2), world frame.

        Parameters
        ----------
        tau : float
            Phase; values outside ``[0, 1]`` are held at the ends (zero velocity).
        tau_dot : float
            Phase rate (20), 1/s.
        """
        out = np.empty((3, 3))
        tau_z = -1.0 if self.tau_z is None else self.tau_z
        swing_reference(
            self._coef, self.tau_i, self._xy_stop, tau_z, self._zcoef, self.zbump,
            float(self.p0[2]), self.z_td, self.apex, self.td_slope, tau, tau_dot, out,
        )  # fmt: skip
        return out[0], out[1], out[2]


@njit(cache=True)
def _quintic_at(c, k, s):  # pragma: no cover
    """Value, first and second derivative in ``s`` of the quintic ``c[:, k]``."""
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    p = c[0, k] + c[1, k] * s + c[2, k] * s2 + c[3, k] * s3 + c[4, k] * s4 + c[5, k] * s4 * s
    dp = c[1, k] + 2 * c[2, k] * s + 3 * c[3, k] * s2 + 4 * c[4, k] * s3 + 5 * c[5, k] * s4
    ddp = 2 * c[2, k] + 6 * c[3, k] * s + 12 * c[4, k] * s2 + 20 * c[5, k] * s3
    return p, dp, ddp


@njit(cache=True)
def swing_reference(
    coef, tau_i, xy_stop, tau_z, zcoef, zbump, z0, z_td, apex, td_slope, tau, tau_dot, out
):  # fmt: skip  # pragma: no cover
    """:meth:`SwingTrajectory.evaluate` compiled: ``out`` rows are the position (m),
    velocity (m/s) and acceleration (m/s^2), world frame. ``coef`` (6, 2): the
    horizontal quintic on ``[tau_i, xy_stop]``; ``tau_z < 0``: no vertical re-plan, else
    ``zcoef`` (6,) and the bump ``zbump`` (m) on ``[tau_z, 1]``; ``z0``, ``z_td``
    (lift-off and touchdown heights, m), ``apex`` (m), ``td_slope`` (m per unit phase)."""
    span = xy_stop - tau_i
    sx = min(max((tau - tau_i) / span, 0.0), 1.0)
    px, dpx, ddpx = _quintic_at(coef, 0, sx)
    py, dpy, ddpy = _quintic_at(coef, 1, sx)
    if tau >= xy_stop:
        dpx, dpy, ddpx, ddpy = 0.0, 0.0, 0.0, 0.0
    s2 = span * span
    dpx, dpy, ddpx, ddpy = dpx / span, dpy / span, ddpx / s2, ddpy / s2
    if tau_z >= 0.0:
        zspan = 1.0 - tau_z
        u = min(max((tau - tau_z) / zspan, 0.0), 1.0)
        zc = zcoef.reshape(6, 1)
        z, dz, ddz = _quintic_at(zc, 0, u)
        b = 64 * u**3 * (1 - u) ** 3
        db = 192 * u * u * (1 - u) ** 2 * (1 - 2 * u)
        ddb = 384 * u * (1 - u) * (1 - 5 * u + 5 * u * u)
        z, dz, ddz = z + zbump * b, (dz + zbump * db) / zspan, (ddz + zbump * ddb) / (zspan * zspan)
    else:
        t = min(max(tau, 0.0), 1.0)
        sm = t**3 * (10 - 15 * t + 6 * t * t)
        ds = 30 * t * t * (1 - t) ** 2
        dds = 60 * t * (1 - t) * (1 - 2 * t)
        b = 64 * t**3 * (1 - t) ** 3
        db = 192 * t * t * (1 - t) ** 2 * (1 - 2 * t)
        ddb = 384 * t * (1 - t) * (1 - 5 * t + 5 * t * t)
        v = td_slope
        z = z0 + (z_td - z0) * sm + apex * b + v * t * t * (t - 1.0)
        dz = (z_td - z0) * ds + apex * db + v * (3.0 * t * t - 2.0 * t)
        ddz = (z_td - z0) * dds + apex * ddb + v * (6.0 * t - 2.0)
    td2 = tau_dot * tau_dot
    out[0, 0], out[0, 1], out[0, 2] = px, py, z
    out[1, 0], out[1, 1], out[1, 2] = dpx * tau_dot, dpy * tau_dot, dz * tau_dot
    out[2, 0], out[2, 1], out[2, 2] = ddpx * td2, ddpy * td2, ddz * td2
    if tau <= 0.0:
        out[1, :] = 0.0
        out[2, :] = 0.0
    elif tau >= 1.0:
        out[1, 0] = 0.0
        out[1, 1] = 0.0
        out[2, :] = 0.0
