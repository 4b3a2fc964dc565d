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
