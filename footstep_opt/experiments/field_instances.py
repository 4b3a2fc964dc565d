"""Seeded random region-choice instances: one planner call on a random stone field.

:func:`random_field_instance` (``seed``) draws, with ``numpy.random.default_rng([seed,
0xF1E1D5])``:

* the field: :func:`~footstep_opt.stone_field.random_field` with the same ``seed``;
* the course step ``i``: uniform over the field's steps (after the approach, before the
  exit steps), so that the horizon's four steps hold field and, near the goal, exit steps;
* the stance foot: the gait's foothold of step ``i - 1`` (the course's target centre)
  moved by U(-0.05, 0.05) m forward and U(-0.04, 0.04) m sideways;
* the phase: the time since the last touchdown, U(0, 0.3) s (of the nominal 0.5 s step);
* the DCM: the nominal initial DCM (6), (7) of the gait's step (``L`` the gait length,
  ``W = 0``, the step's swing side) plus N(0, (0.02, 0.01)) m, propagated to the phase
  (``xi = z^0 exp(lambda t)``, so the planner's estimate (12) gives it back).

The instance is then built exactly as the planner of ``make_planner("mpc", "bnb")``
builds it in the ROM loop (N = 4, soft z bounds, the field stone mode, the default weights and
no step model): an :class:`~footstep_opt.planner.MPCPlanner` is ``reset`` on the field, a
:class:`~footstep_opt.types.PlannerInput` is filled in as the ROM simulator fills it
(``step``, ``t``, ``stance_world``, ``xi``, ``swing_side``), and
:meth:`~footstep_opt.planner.MPCPlanner.build_instance` and
:meth:`~footstep_opt.planner.MPCPlanner.field_instance` give the region-choice instance
(candidates: every region within 0.35 m of the gait foothold, at most 4,
:func:`footstep_opt.field_planning.candidates`).

The candidate counts of 1000 instances (seeds 0..999, ``python -m
footstep_opt.experiments.field_instances``) are in docs/outputs.md.
"""

from __future__ import annotations

import math
from collections import Counter
from functools import lru_cache

import numpy as np

from footstep_opt import alip
from footstep_opt.field_instance import FieldInstance
from footstep_opt.stone_field import random_field
from footstep_opt.types import PlannerInput

HORIZON = 4
STANCE_NOISE = (0.05, 0.04)
"""Half widths (m, x and y) of the uniform offset of the stance foot from the gait."""
DCM_NOISE = (0.02, 0.01)
"""Standard deviations (m, x and y) of the DCM about the nominal one."""
MAX_PHASE_S = 0.3
"""Largest time since the last touchdown, s."""


@lru_cache(maxsize=1)
def _planner():
    """The planner of ``make_planner("mpc", "bnb")`` without its reference approach (the
    approach is not planned here): its options, N = 4; one per process."""
    from footstep_opt.planner import MPCPlanner, planner_options

    return MPCPlanner("bnb", planner_options("mpc", HORIZON))


def random_field_instance(seed: int) -> FieldInstance:
    """The region-choice instance of seed ``seed`` (module docstring); same seed, same
    instance. ``info`` of the returned instance's ``meta`` attribute records the draw
    (``step``, ``t``, ``stance``, ``xi``)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")
    course = random_field(int(seed))
    rng = np.random.default_rng([int(seed), 0xF1E1D5])
    planner = _planner()
    planner.reset(course)
    P = planner.params
    a = course.approach_steps
    n_field = len(course.L)
    step = int(rng.integers(a, a + n_field))
    prev = course.targets[step - 1]
    tgt = course.targets[step]
    stance = prev.center + rng.uniform(-1.0, 1.0, 2) * np.array(STANCE_NOISE)
    t = float(rng.uniform(0.0, MAX_PHASE_S))
    sd = P.sigma_des
    z0 = np.array(
        [
            alip.nominal_dcm_x(course.gait_length, sd),
            alip.nominal_dcm_y(tgt.side, 0.0, sd, P.step_width),
        ]
    ) + rng.normal(0.0, DCM_NOISE)
    xi = z0 * math.exp(P.lam * t)
    inp = PlannerInput(step, t, stance, xi, int(tgt.side))
    inst = planner.build_instance(inp)
    finst = planner.field_instance(inp, inst)
    finst.meta = {"seed": int(seed), "step": step, "t": t, "stance": stance.tolist(),
                  "xi": xi.tolist()}  # fmt: skip
    return finst


def candidate_counts(seeds) -> dict[int, int]:
    """How many steps have 1, 2, 3, 4 candidates over the instances of ``seeds``."""
    c: Counter = Counter()
    for s in seeds:
        c.update(random_field_instance(int(s)).counts)
    return dict(sorted(c.items()))


if __name__ == "__main__":  # pragma: no cover - the docs' distribution
    counts = candidate_counts(range(1000))
    total = sum(counts.values())
    for n, c in counts.items():
        print(f"{n} candidates: {c} steps ({c / total:.3f})")
