"""Random problem instances around walking states, for benchmarks and tests."""

from __future__ import annotations

import numpy as np

from footstep_opt import alip
from footstep_opt.instance import PAPER_ALPHA, ProblemInstance, paper_beta

STONE_HALF = np.array([0.1, 0.05])
"""Half sizes of the paper's 0.2 m x 0.1 m step-position box, m."""


def walking_instance(
    L: np.ndarray,
    W: np.ndarray,
    first_side: int,
    z0: np.ndarray,
    params: alip.ALIPParams | None = None,
    half_box: np.ndarray = STONE_HALF,
) -> ProblemInstance:
    """Instance for steps with forward lengths ``L`` and lateral deviations ``W``.

    ``L`` and ``W`` have N + 1 entries: the (N+1)-th sets the target of ``z^N`` (the
    initial DCM of step N+1, "next-step" reading of (6), (7)). Step k swings
    ``first_side * (-1)^(k-1)``. Boxes are centred on ``u_des`` (paper stone mode).
    """
    params = params or alip.ALIPParams()
    L, W = np.asarray(L, float), np.asarray(W, float)
    N = len(L) - 1
    sides = first_side * (-1.0) ** np.arange(N + 1)
    sd = params.sigma_des
    u_des = np.stack([L[:N], sides[:N] * params.step_width + W[:N]], axis=1)
    nxt = sides[1:]
    z_des = alip.nominal_dcm(L[1:], W[1:], nxt, sd, params.step_width)
    z_min, z_max = alip.z_bounds_steps(params, nxt)
    return ProblemInstance(
        horizon=N,
        lam=params.lam,
        z0=np.asarray(z0, float),
        u_des=u_des,
        z_des=z_des,
        sigma_des=np.full(N, sd),
        u_min=u_des - half_box,
        u_max=u_des + half_box,
        z_min=z_min,
        z_max=z_max,
        sigma_min=params.sigma_min,
        sigma_max=params.sigma_max,
        alpha=np.tile(PAPER_ALPHA, (N, 1)),
        beta=paper_beta(N),
    )


def random_instance(
    rng: np.random.Generator,
    horizon: int = 4,
    params: alip.ALIPParams | None = None,
    z0_noise: tuple[float, float] = (0.01, 0.005),
) -> ProblemInstance:
    """A Profile II-like instance: random stones, ``z^0`` nominal plus Gaussian noise (m)."""
    params = params or alip.ALIPParams()
    L = rng.uniform(0.2, 0.5, horizon + 1)
    W = rng.uniform(-0.15, 0.15, horizon + 1)
    side = int(rng.choice([-1, 1]))
    sd = params.sigma_des
    # The current step's initial DCM: nominal for reaching stone 1 from the previous one.
    W_prev = rng.uniform(-0.15, 0.15)
    z0 = np.array(
        [
            alip.nominal_dcm_x(L[0], sd),
            alip.nominal_dcm_y(side, 0.5 * (W[0] + W_prev), sd, params.step_width),
        ]
    ) + rng.normal(0.0, z0_noise)
    return walking_instance(L, W, side, z0, params)


GENERATORS = ("paper", "wide")
"""Names of the random instance generators of ``certify --generator``."""

WIDE_HORIZONS = (2, 8)
"""Range (inclusive) of the wide generator's horizon N when it is not fixed."""


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, size=None):
    """``10^U(log10 lo, log10 hi)``: log-uniform between ``lo`` and ``hi``."""
    return 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), size)


def _wide_weights(rng: np.random.Generator, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The wide generator's ``(alpha (N, 5), beta (N,))`` (see :func:`wide_instance`)."""
    rows = N if rng.uniform() < 0.3 else 1
    a_z = _log_uniform(rng, 1e2, 1e5, (rows, 2))
    a_s = _log_uniform(rng, 1e-2, 1e2, (rows, 1))
    a_u = _log_uniform(rng, 1e2, 1e5, (rows, 2))
    if rng.uniform() < 0.1:
        a_s[:] = 0.0
    if rng.uniform() < 0.1:
        a_u[:] = 0.0
    alpha = np.broadcast_to(np.hstack([a_z, a_s, a_u]), (N, 5)).copy()
    base = _log_uniform(rng, 10**-0.5, 10**1.5)
    return alpha, base ** -np.arange(N, dtype=float)


def wide_instance(
    rng: np.random.Generator,
    horizon: int | None = None,
    z_bounds: str | None = None,
    stones: str | None = None,
) -> ProblemInstance:
    """A harder random instance: wide gait parameters, weights, boxes and states.

    Every number is drawn from ``rng`` in a fixed order (so an instance is a function of
    the generator's state); ``horizon``, ``z_bounds`` and ``stones`` fix what is otherwise
    drawn. The distributions (U: uniform, LU: log-uniform; docs/outputs.md lists them too):

    * N: uniform integer in 2..8 (:data:`WIDE_HORIZONS`);
    * z-bound mode ``hard``/``soft`` and stone mode ``paper``/``exact``: 1/2 each (stored in
      ``meta["z_bounds"]``, ``meta["stones"]``; the instance itself holds no mode);
    * CoM height U(0.6, 1.2) m (lambda = sqrt(9.81 / height), 2.9-4.0 1/s); step width
      U(0.1, 0.4) m; T_min U(0.25, 0.45) s, T_max U(0.55, 0.8) s, T_des U(T_min, T_max);
      sigma bounds exp(lambda T_min), exp(lambda T_max) (2.1 to 25); with probability 0.3
      the first step's lower bound is raised to U(sigma_min, sigma_des) (as the planner
      does); each step's sigma_des is exp(lambda T_des) times LU(0.85, 1.15), so it may lie
      outside the bounds;
    * step limits L_min U(-0.6, -0.2), L_max U(0.3, 0.8), W_l_min U(-0.3, -0.05), W_l_max
      U(0.1, 0.35) m: they set the viability bounds (24)-(26) of every z^k; each (step,
      axis) pair of bounds is dropped (+-inf) with probability 0.1;
    * stones: L U(-0.3, 0.6), W U(-0.2, 0.2) m (N + 1 of each), first swing side +-1;
      ``u_des`` and ``z_des`` as :func:`walking_instance` (z_des plus N(0, 0.02) m noise);
    * step boxes, per step and axis, asymmetric and offset: ``u_min = u_des + c - h1``,
      ``u_max = u_des + c + h2`` with h1, h2 U(0.025, 0.25) m (x) or U(0.015, 0.15) m (y) and
      the offset c U(-0.1, 0.1) m (x) or U(-0.05, 0.05) m (y) (u_des may be outside);
      then, with probability 1/2, every box is replaced by the step limits (22), (23):
      ``[L_min, L_max]`` forward, ``side w + [W_min, W_max]`` lateral (the boxes for which
      the viability bounds hold);
    * z^0: per axis uniform in the current step's viability range (24)-(26) (its own
      swing side; nominal +-0.3 m where the first step's bound is dropped), exactly 0
      with probability 0.15;
    * alpha: z_x, z_y, u_x, u_y weights LU(1e2, 1e5), the sigma weight LU(1e-2, 1e2); with
      probability 0.3 drawn per step, else one row for every step; the sigma weight is 0
      with probability 0.1, the u weights with probability 0.1;
    * beta^k = b^-(k-1) with b LU(10^-0.5, 10^1.5) (0.32 to 32: growing or falling);
    * z_offset U(-0.05, 0.05) m per axis with probability 0.3, else 0; z_u_gain
      U(-0.2, 0.3) per axis with probability 0.3, else 0.
    """
    N = int(rng.integers(WIDE_HORIZONS[0], WIDE_HORIZONS[1] + 1))
    N = N if horizon is None else int(horizon)
    zb = ("hard", "soft")[int(rng.integers(2))]
    st = ("paper", "exact")[int(rng.integers(2))]
    zb, st = z_bounds or zb, stones or st
    t_min, t_max = rng.uniform(0.25, 0.45), rng.uniform(0.55, 0.8)
    params = alip.ALIPParams(
        height=rng.uniform(0.6, 1.2),
        step_width=rng.uniform(0.1, 0.4),
        T_min=t_min,
        T_max=t_max,
        T_des=rng.uniform(t_min, t_max),
        L_min=rng.uniform(-0.6, -0.2),
        L_max=rng.uniform(0.3, 0.8),
        W_l_min=rng.uniform(-0.3, -0.05),
        W_l_max=rng.uniform(0.1, 0.35),
    )
    lam, sd = params.lam, params.sigma_des
    sigma_des = sd * _log_uniform(rng, 0.85, 1.15, N)
    smin = np.full(N, params.sigma_min)
    raise_first, s1 = rng.uniform() < 0.3, rng.uniform(params.sigma_min, sd)
    if raise_first:
        smin[0] = s1
    L = rng.uniform(-0.3, 0.6, N + 1)
    W = rng.uniform(-0.2, 0.2, N + 1)
    side = (-1, 1)[int(rng.integers(2))]
    sides = side * (-1.0) ** np.arange(N + 1)
    w = params.step_width
    u_des = np.stack([L[:N], sides[:N] * w + W[:N]], axis=1)
    z_des = alip.nominal_dcm(L[1:], W[1:], sides[1:], sd, w) + rng.normal(0.0, 0.02, (N, 2))
    half = np.array([0.25, 0.15])
    h1 = rng.uniform(0.1, 1.0, (N, 2)) * half
    h2 = rng.uniform(0.1, 1.0, (N, 2)) * half
    c = rng.uniform(-1.0, 1.0, (N, 2)) * np.array([0.1, 0.05])
    u_min, u_max = u_des + c - h1, u_des + c + h2
    # Half of the instances step in the mechanical limit boxes (22), (23), those for which
    # the viability bounds hold: only those can catch a z^0 at the edge of its range.
    if rng.uniform() < 0.5:
        wl = np.array([params.W_limits(int(sd_)) for sd_ in sides[:N]])
        u_min = np.stack([np.full(N, params.L_min), sides[:N] * w + wl[:, 0]], axis=1)
        u_max = np.stack([np.full(N, params.L_max), sides[:N] * w + wl[:, 1]], axis=1)
    z_min, z_max = alip.z_bounds_steps(params, sides[1:])
    drop = rng.uniform(size=(N, 2)) < 0.1
    z_min, z_max = np.where(drop, -np.inf, z_min), np.where(drop, np.inf, z_max)
    nominal0 = np.array(
        [alip.nominal_dcm_x(L[0], sd), alip.nominal_dcm_y(side, W[0], sd, w)], dtype=float
    )
    # The current step's viability range (its own swing side), nominal +-0.3 m where the
    # first step's bound is dropped.
    v_lo, v_hi = (b[0] for b in alip.z_bounds_steps(params, sides[:1]))
    lo0 = np.where(np.isfinite(z_min[0]), v_lo, nominal0 - 0.3)
    hi0 = np.where(np.isfinite(z_max[0]), v_hi, nominal0 + 0.3)
    z0 = rng.uniform(lo0, hi0)
    z0[rng.uniform(size=2) < 0.15] = 0.0
    alpha, beta = _wide_weights(rng, N)
    z_offset = rng.uniform(-0.05, 0.05, 2) if rng.uniform() < 0.3 else np.zeros(2)
    z_u_gain = rng.uniform(-0.2, 0.3, 2) if rng.uniform() < 0.3 else np.zeros(2)
    return ProblemInstance(
        horizon=N,
        lam=lam,
        z0=z0,
        u_des=u_des,
        z_des=z_des,
        sigma_des=sigma_des,
        u_min=u_min,
        u_max=u_max,
        z_min=z_min,
        z_max=z_max,
        sigma_min=smin,
        sigma_max=params.sigma_max,
        alpha=alpha,
        beta=beta,
        meta={"generator": "wide", "z_bounds": zb, "stones": st},
        z_offset=z_offset,
        z_u_gain=z_u_gain,
    )


def generate(
    generator: str,
    count: int,
    seed: int,
    horizon: int | None = None,
    z_bounds: str | None = None,
    stones: str | None = None,
) -> list[ProblemInstance]:
    """``count`` instances of ``generator`` (:data:`GENERATORS`) from ``seed``.

    ``paper``: :func:`random_instance` at N = ``horizon`` (default 4), one stream
    ``default_rng(seed)`` for all instances (as ``certify`` always drew them). ``wide``:
    :func:`wide_instance`, instance ``i`` from its own stream ``default_rng([seed, i])`` (so
    the first K instances of a run are those of any longer run); ``horizon``, ``z_bounds``
    and ``stones`` fix what it otherwise draws. Each instance's ``meta`` names its modes.
    """
    if generator == "paper":
        rng = np.random.default_rng(seed)
        N = 4 if horizon is None else horizon
        out = [random_instance(rng, N) for _ in range(count)]
        for inst in out:
            inst.meta.update(generator="paper", z_bounds=z_bounds or "hard",
                             stones=stones or "paper")  # fmt: skip
        return out
    if generator == "wide":
        return [
            wide_instance(np.random.default_rng([seed, i]), horizon, z_bounds, stones)
            for i in range(count)
        ]
    raise ValueError(f"unknown generator {generator!r}; valid: {', '.join(GENERATORS)}")
