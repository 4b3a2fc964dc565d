"""Size limits of every size-like input (docs/cli.md, "Limits").

Each limit is generous for real use and keeps a run bounded in time and memory: an input
beyond it is refused with one error line naming the limit, before any work. The horizon
limit keeps a margin below where the planner stops working: on Profile II (ROM, tuning
seed 1000, ``python -m footstep_studies.horizon_limit``) every IPOPT call of N = 16, 24
and 28 solves, and at N = 32 every call fails.
"""

from __future__ import annotations

MAX_HORIZON = 24
"""Largest MPC horizon N (``--horizon``, an instance's ``horizon``; checked by the command
line and :func:`footstep_opt.experiments.spec.prepare`, not by the planner itself)."""

MAX_STONES = 1000
"""Largest number of stones of a course (a profile file's ``L``/``W``; ``--steps``)."""

MAX_APPROACH_STEPS = 100
"""Largest ``approach_steps`` of a profile file (default 6)."""

MAX_PUSHES = 1000
"""Largest number of pushes of a course (a profile file's ``[[push]]`` tables, the K of
``--pushes random:K:FMIN:FMAX``)."""

MAX_SEED = 2**32 - 1
"""Largest seed (seeds are 0 .. MAX_SEED)."""

MAX_SEEDS = 100_000
"""Largest number of seeds of one ``sweep``, ``viability`` or ``certify --episodes``."""

MAX_EPISODES = 100_000
"""Largest number of episodes of one ``sweep`` (the product of its lists and seeds)."""

MAX_INSTANCES = 100_000
"""Largest ``--instances``, ``--scaling-instances``, ``--scip-instances`` and
``--gurobi-instances``."""

MAX_PARTITIONS = 32
"""Largest partition count K of a ``mccormick-pw<K>-<qp>`` backend name."""

MAX_WORKERS = 256
"""Largest ``--workers``."""

MAX_TIME_LIMIT_S = 86_400.0
"""Largest ``--time-limit`` / ``--scip-time-limit`` / ``--gurobi-time-limit``, s (one day)."""

MAX_FILE_BYTES = 16 * 1024 * 1024
"""Largest instance or profile file read, bytes (16 MiB)."""

MAX_CALIBRATE_STEPS = 1000
"""Largest ``calibrate --steps`` (commanded steps per walk)."""

MAX_CALIBRATE_WALKS = 100
"""Largest ``calibrate --walks`` and ``--rounds``."""

MAX_CONFIRM = 100
"""Largest ``tune --confirm`` (ROM-best candidates run on MuJoCo)."""


def check_int(value: object, lo: int, hi: int, where: str) -> int:
    """``value`` as an integer in ``lo .. hi`` (inclusive); a ValueError naming ``where``
    and the limits otherwise."""
    if isinstance(value, bool):
        raise ValueError(f"{where}: expected an integer in {lo}..{hi}, got {value!r}")
    try:
        k = int(value)  # type: ignore[call-overload]
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{where}: expected an integer in {lo}..{hi}, got {value!r}") from None
    if k != value and not isinstance(value, str):
        raise ValueError(f"{where}: expected an integer in {lo}..{hi}, got {value!r}")
    if not lo <= k <= hi:
        raise ValueError(f"{where}: expected an integer in {lo}..{hi}, got {k}")
    return k
