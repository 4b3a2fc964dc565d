"""The timing-restricted region-choice backends on ordinary instances: miqp-fixed is the
fixed-timing QP, miqp-t1 lies between it and the free-timing optimum."""

from __future__ import annotations

import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.solvers import make_backend
from footstep_opt.solvers.field_bnb import timing_instance


def _feasible_at_nominal(count: int) -> list:
    """The first ``count`` random instances whose fixed-timing QP is feasible (hard bounds)."""
    qp = make_backend("fixed-timing-daqp", 4, "hard", "paper")
    out, seed = [], 0
    while len(out) < count:
        inst = random_instance(np.random.default_rng(seed), 4)
        if qp.solve(inst).ok:
            out.append(inst)
        seed += 1
    return out


@pytest.mark.parametrize("inst", _feasible_at_nominal(3))
def test_miqp_fixed_is_the_fixed_timing_qp_and_t1_lies_between(inst) -> None:
    fixed = make_backend("miqp-fixed", 4, "hard", "paper", time_limit=5.0).solve(inst)
    qp = make_backend("fixed-timing-daqp", 4, "hard", "paper").solve(inst)
    t1 = make_backend("miqp-t1", 4, "hard", "paper", time_limit=5.0).solve(inst)
    free = make_backend("bnb", 4, "hard", "paper", time_limit=5.0).solve(inst)
    assert fixed.status == t1.status == free.status == "optimal"
    sd = np.clip(inst.sigma_des, inst.sigma_min_k, inst.sigma_max_k)
    assert np.allclose(fixed.sigma, sd)
    assert fixed.cost == pytest.approx(qp.cost, rel=1e-6, abs=1e-6)
    assert np.allclose(t1.sigma[1:], sd[1:])
    tol = 1e-4 * fixed.cost + 1e-6
    assert free.cost <= t1.cost + tol and t1.cost <= fixed.cost + tol


def test_timing_instance_refuses_an_unknown_timing() -> None:
    inst = random_instance(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="timing"):
        timing_instance(inst, "late")
