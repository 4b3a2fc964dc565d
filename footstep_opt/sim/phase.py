"""Phase variable of the swing phase with a step duration updated online, paper (19), (20).

At the ``i``-th planner update (relative time ``t^i`` since the start of the step, s) the
phase restarts from its current value ``tau^i`` on a line that reaches 1 at the newly
planned duration ``T_des^i``::

    tau(t)     = tau^i + (1 - tau^i) (t - t^i) / (T_des^i - t^i),   t in [t^i, t^(i+1)]   (19)
    tau_dot(t) = (1 - tau^i) / (T_des^i - t^i)                                          (20)

so ``tau`` is continuous, piecewise linear in ``t`` and equals 1 at the last updated
duration. ``t^0 = 0`` and ``tau^0 = 0``.
"""

from __future__ import annotations


class PhaseVariable:
    """Piecewise-linear phase ``tau(t)`` of (19) and its rate (20).

    Parameters
    ----------
    T_des : float
        Initial desired step duration ``T_des^0``, s.
    min_remaining : float
        Smallest ``T_des^i - t^i`` accepted, s. A duration that would end before
        ``t^i + min_remaining`` is clamped to it (the planner must not ask for a touchdown
        in the past), which keeps (19) finite.

    Notes
    -----
    ``tau(t)`` is not clamped: past the last ``T_des`` it keeps growing with the last rate,
    so a late touchdown is visible as ``tau > 1``. Use :meth:`clamped` for trajectories.
    """

    def __init__(self, T_des: float = 0.5, min_remaining: float = 1e-3) -> None:
        if min_remaining <= 0:
            raise ValueError("min_remaining must be positive")
        self.min_remaining = float(min_remaining)
        self.reset(T_des)

    def reset(self, T_des: float) -> None:
        """Start a new step: ``t^0 = 0``, ``tau^0 = 0`` and ``T_des^0 = T_des`` (s)."""
        if T_des <= 0:
            raise ValueError("T_des must be positive")
        self.t_i = 0.0
        self.tau_i = 0.0
        self.T_i = max(float(T_des), self.min_remaining)
        self.n_updates = 0

    def update(self, t: float, T_des: float) -> None:
        """Planner update at relative time ``t`` (s) with a new duration ``T_des`` (s).

        Sets ``tau^i = tau(t)`` from the current piece, then ``t^i = t`` and
        ``T_des^i = max(T_des, t + min_remaining)``.
        """
        if t < self.t_i:
            raise ValueError(f"update time {t} is before the last update {self.t_i}")
        self.tau_i = self.tau(t)
        self.t_i = float(t)
        self.T_i = max(float(T_des), self.t_i + self.min_remaining)
        self.n_updates += 1

    def rate(self, t: float | None = None) -> float:
        """``tau_dot`` (20), 1/s; constant on the current piece (``t`` is ignored)."""
        return (1.0 - self.tau_i) / (self.T_i - self.t_i)

    def tau(self, t: float) -> float:
        """``tau(t)`` (19), dimensionless, on the current piece (``t >= t^i``)."""
        return self.tau_i + (1.0 - self.tau_i) * (t - self.t_i) / (self.T_i - self.t_i)

    def clamped(self, t: float) -> float:
        """``tau(t)`` clipped to ``[0, 1]``."""
        return min(max(self.tau(t), 0.0), 1.0)

    @property
    def T_des(self) -> float:
        """Last updated desired step duration ``T_des^i``, s."""
        return self.T_i
