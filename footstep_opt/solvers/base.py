"""Shared types of the solver backends: :class:`Solution` and the :class:`Backend` base.

Every backend is compiled once from an :class:`~footstep_opt.formulations.mpc.MPCFormulation`
(one horizon, z-bound mode and stone mode), keeps its solver alive between calls and is
warm-started from its previous solution. ``solve`` never raises for a well-formed instance:
a failure is reported in :attr:`Solution.status`.

Statuses (:data:`STATUSES`): ``"optimal"`` (a local method converged; ``bnb`` and ``scip``:
the global optimum, certified to their gap tolerance); ``"time_limit"`` and
``"node_limit"`` (a global method stopped at that limit: the point is its incumbent, a
feasible plan whose distance to the optimum is bounded by ``gap``; :data:`LIMIT_STATUSES`);
``"infeasible"``; ``"failed"``. :attr:`Solution.ok` is true when there is a plan to use:
``"optimal"``, or a limit status with its incumbent.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from footstep_opt.formulations.mpc import MPCFormulation, Stones, ZBounds, build_formulation
from footstep_opt.instance import ProblemInstance

STATUSES = ("optimal", "time_limit", "node_limit", "infeasible", "failed")
"""Every status a :class:`Solution` can have (see the module doc)."""

LIMIT_STATUSES = ("time_limit", "node_limit")
"""Statuses of a global solve stopped at a limit before its certificate; with a point, the
point is the incumbent (a plan, :attr:`Solution.ok`), ``gap`` and ``lower_bound`` say how
far from the optimum it can be."""


@dataclass
class Solution:
    """One solve's result.

    Attributes
    ----------
    backend : str
        Backend name.
    status : str
        One of :data:`STATUSES`: ``"optimal"``, ``"time_limit"``, ``"node_limit"``,
        ``"infeasible"`` or ``"failed"`` (``info["error"]`` says why, when a solver raised).
    cost : float | None
        (13) at the returned point with ``z`` from the true bilinear dynamics (plus the
        exact penalty of violated z bounds in soft mode); None when no point.
    z, u : (N, 2) arrays;  sigma, T : (N,) arrays
        The returned point (``z`` rolled out with (10) from ``sigma`` and ``u``), m and s.
    solve_ms : float
        Wall time of the call, ms.
    lower_bound : float | None
        A certified lower bound on the NLP optimum (relaxations only).
    iterations : int
        Solver iterations (QPs for SQP).
    z_violation : float
        Largest violation of the z bounds (17) at the returned point, m.
    gap, nodes : float | None, int | None
        Global solvers only (``bnb``, ``scip``): the relative gap
        ``(cost - lower_bound) / max(|cost|, 1e-9)`` (dimensionless) and the number of nodes
        solved. ``status`` is ``"optimal"`` only when the gap is certified (``bnb.RTOL``
        relative or ``bnb.ATOL`` absolute).
    """

    backend: str
    status: str
    cost: float | None
    z: np.ndarray | None
    sigma: np.ndarray | None
    u: np.ndarray | None
    T: np.ndarray | None
    solve_ms: float
    lower_bound: float | None = None
    iterations: int = 0
    z_violation: float = 0.0
    gap: float | None = None
    nodes: int | None = None
    x: np.ndarray | None = field(default=None, repr=False)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the solve returned a plan: status ``"optimal"``, or a limit status
        (:data:`LIMIT_STATUSES`) with its incumbent."""
        return self.status == "optimal" or (self.status in LIMIT_STATUSES and self.x is not None)

    def to_dict(self) -> dict[str, Any]:
        def arr(a: np.ndarray | None) -> Any:
            return None if a is None else np.asarray(a).tolist()

        out = {
            "backend": self.backend,
            "status": self.status,
            "cost": self.cost,
            "z": arr(self.z),
            "sigma": arr(self.sigma),
            "u": arr(self.u),
            "T": arr(self.T),
            "solve_ms": self.solve_ms,
            "lower_bound": self.lower_bound,
            "iterations": self.iterations,
            "z_violation": self.z_violation,
        }
        if self.nodes is not None:
            out["gap"], out["nodes"] = self.gap, self.nodes
        if self.info.get("error"):
            out["error"] = str(self.info["error"])
        return out


@dataclass
class RawResult:
    """What a backend's inner solve returns before the common post-processing."""

    status: str
    x: np.ndarray | None = None
    lower_bound: float | None = None
    certify: Any = None  # callable -> certified lower bound, run after the timing
    iterations: int = 0
    info: dict[str, Any] = field(default_factory=dict)


class Backend:
    """Base class: pack parameters, time the call, roll out, evaluate the true cost.

    Subclasses implement :meth:`_solve` and set :attr:`name`. Options common to all:
    ``horizon``, ``z_bounds`` ("hard" or "soft") and ``stones`` ("paper" or "exact").
    """

    name: ClassVar[str] = "base"
    relaxation: ClassVar[bool] = False
    max_horizon: ClassVar[int | None] = None
    needs_start: ClassVar[bool] = True
    """Whether the solver uses the start point (IPOPT, SQP); QPs that do not skip it."""

    def __init__(self, horizon: int, z_bounds: ZBounds = "hard", stones: Stones = "paper"):
        if self.max_horizon is not None and horizon > self.max_horizon:
            raise ValueError(f"backend {self.name!r} supports horizon <= {self.max_horizon}")
        self.form: MPCFormulation = build_formulation(int(horizon), z_bounds, stones)
        self.horizon = self.form.N
        self.z_bounds, self.stones = z_bounds, stones
        self._last_x: np.ndarray | None = None
        self._zero_start = np.zeros(self.form.n_x)

    def reset(self, full: bool = False) -> None:
        """Forget the warm start; with ``full``, also the solver workspace's adapted state,
        so that an episode never depends on what ran before it (bit-for-bit repeatable)."""
        self._last_x = None
        engine = getattr(self, "engine", None)
        if full and engine is not None:
            engine.reset()

    def solve(
        self, inst: ProblemInstance, warm_start: np.ndarray | None = None, certify: bool = True
    ) -> Solution:
        """Solve one instance; warm-started from ``warm_start`` or the previous solution.

        ``solve_ms`` is the time to the plan. A relaxation's certified ``lower_bound`` is
        computed after it (``certify=False`` skips it: the planner's hot path needs no bound).
        """
        t0 = time.perf_counter()
        if inst.horizon != self.horizon:
            raise ValueError(
                f"instance horizon {inst.horizon} != backend {self.name!r} horizon {self.horizon}"
            )
        p = self.form.params.pack(inst)
        x0 = warm_start if warm_start is not None else self._last_x
        if not self.needs_start:
            x0 = self._zero_start
        elif x0 is None or len(x0) != self.form.n_x or not np.isfinite(x0).all():
            x0 = self.form.initial_guess(inst, p)
        try:
            raw = self._solve(inst, p, np.asarray(x0, dtype=float))
        except Exception as exc:  # a backend must never raise inside a loop
            raw = RawResult("failed", info={"error": f"{type(exc).__name__}: {exc}"})
        sol = self._finish(inst, p, raw)
        sol.solve_ms = (time.perf_counter() - t0) * 1e3
        if certify and raw.certify is not None and sol.ok:
            sol.lower_bound = raw.certify()
        return sol

    def _finish(self, inst: ProblemInstance, p: np.ndarray, raw: RawResult) -> Solution:
        usable = raw.status == "optimal" or raw.status in LIMIT_STATUSES
        if raw.x is None or not np.isfinite(raw.x).all() or not usable:
            # A limit without a point keeps its status (the solver stopped there, empty-handed).
            status = "failed" if raw.status == "optimal" else raw.status
            sol = Solution(
                self.name,
                status,
                None,
                None,
                None,
                None,
                None,
                0.0,
                lower_bound=raw.lower_bound,
                iterations=raw.iterations,
                info=raw.info,
            )
            sol.nodes = raw.info.get("nodes")
            return sol
        V = self.form.vars
        x = np.asarray(raw.x, dtype=float)
        sigma = np.minimum(np.maximum(x[V.sigma], inst.sigma_min_k), inst.sigma_max_k)
        u = x[V.u]
        xt, viol = self.form.true_point(inst, sigma, u, p)
        cost = self.form.cost(xt, p, with_penalty=V.soft)
        self._last_x = xt if not self.relaxation else self._last_x
        sol = Solution(
            backend=self.name,
            status=raw.status,
            cost=cost,
            z=xt[V.z],
            sigma=sigma,
            u=u,
            T=np.log(sigma) / inst.lam,
            solve_ms=0.0,
            lower_bound=raw.lower_bound,
            iterations=raw.iterations,
            z_violation=viol,
            x=xt,
            info=raw.info,
        )
        if "nodes" in raw.info:
            sol.gap, sol.nodes = raw.info.get("gap"), raw.info["nodes"]
        return sol

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        raise NotImplementedError
