"""``gurobi``: the exact bilinear MPC handed to Gurobi (gurobipy, optional extra ``gurobi``).

A second independent global solver for checking ``bnb``, beside ``scip``. The program is
read off the one symbolic formulation (:func:`~footstep_opt.solvers.qcqp.qcqp_data`: the
Hessian, gradient and constant of the cost and of every dynamics row (14), the linear rows
and the variable bounds); :func:`build_model` makes it a Gurobi model with the convex
quadratic cost (13) (unscaled, with the soft-bound penalty in soft mode) as objective and
one bilinear equality per dynamics row, solved as a nonconvex MIQCP (``NonConvex = 2``,
one thread, relative gap 1e-4 and absolute gap 1e-6: :data:`PARAMS`). A new model is built
per solve (a reference solver, not a planner); ``time_limit`` (s) bounds each solve.

The result carries Gurobi's status (:data:`GUROBI_STATUS`: ``"optimal"`` only when Gurobi
closed its gap, ``"time_limit"`` / ``"node_limit"`` at a limit, with the best point found),
Gurobi's bound (``ObjBound``) as ``lower_bound``, its node count, and the gap of the
returned point computed as ``bnb``'s (:func:`~footstep_opt.solvers.bnb.certified_gap`: its
cost (13) with ``z`` from the true dynamics over that bound); ``info["certified"]`` says
whether it is within ``bnb``'s tolerance, ``info["gurobi_status"]`` keeps Gurobi's own
status name, ``info["gurobi_gap"]`` its own ``MIPGap``.

gurobipy's wheel carries a size-limited licence (2000 variables and constraints), far
above these programs (at most 7 N variables). The licence banner is not printed: models
live in one shared environment started with ``OutputFlag = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from footstep_opt.formulations.mpc import MPCFormulation
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.bnb import ATOL, RTOL, certified_gap
from footstep_opt.solvers.qcqp import INF_BOUND, handles, qcqp_data

try:
    import gurobipy as gp
    from gurobipy import GRB
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("the gurobi backend needs gurobipy: pip install '.[gurobi]'") from exc

PARAMS = {"NonConvex": 2, "Threads": 1, "MIPGap": RTOL, "MIPGapAbs": ATOL, "OutputFlag": 0}
"""Gurobi parameters of every model (:func:`build_model`): the bilinear equalities as
nonconvex quadratic constraints, one thread, ``bnb``'s certification gap (relative
:data:`~footstep_opt.solvers.bnb.RTOL`, absolute :data:`~footstep_opt.solvers.bnb.ATOL`,
cost units of (13)), no log."""

GUROBI_STATUS = {
    GRB.OPTIMAL: "optimal",
    GRB.TIME_LIMIT: "time_limit",
    GRB.NODE_LIMIT: "node_limit",
    GRB.ITERATION_LIMIT: "node_limit",
    GRB.SOLUTION_LIMIT: "node_limit",
    GRB.INFEASIBLE: "infeasible",
}
"""Gurobi's ``Status`` to the statuses of :mod:`footstep_opt.solvers.base`;
``INF_OR_UNBD`` is resolved by a second solve without dual reductions; any other
(``NUMERIC``, ``SUBOPTIMAL``, ``INTERRUPTED``, ``UNBOUNDED``, ...) is ``"failed"``."""

_STATUS_NAME = {
    getattr(GRB.Status, k): k for k in dir(GRB.Status) if k.isupper() and not k.startswith("_")
}

_ENV: list = []


def gurobi_env() -> gp.Env:
    """The one Gurobi environment of the process, started quiet (no licence banner)."""
    if not _ENV:
        env = gp.Env(empty=True)
        env.setParam("OutputFlag", 0)
        env.start()
        _ENV.append(env)
    return _ENV[0]


def _attr(m, name: str) -> float | None:
    """A model attribute, or None where Gurobi has none (``NodeCount``, ``ObjBound`` and
    ``MIPGap`` of a model it solved as a convex QP, without a tree)."""
    try:
        return float(getattr(m, name))
    except (AttributeError, gp.GurobiError):
        return None


def _bound(v: float) -> float:
    return float(v) if abs(v) < INF_BOUND else math.copysign(GRB.INFINITY, v)


def build_model(form: MPCFormulation, inst: ProblemInstance, p: np.ndarray):
    """The instance's program as a Gurobi model, not yet optimised: ``(model, handles)``.

    The model has one continuous variable per entry of ``form.vars`` (an ``MVar``
    ``handles["x"]``, bounds ``lbx``, ``ubx``), the quadratic cost (13) as objective
    (unscaled, with the soft-bound penalty in soft mode), the linear rows and one bilinear
    equality per dynamics row (14); :data:`PARAMS` set, no time limit. ``handles`` has
    ``"x"`` and the sub-vectors ``"z"`` (N, 2, m), ``"sigma"`` (N,), ``"u"`` (N, 2, m),
    ``"s"`` (N, 2, m; None with hard z bounds), so that a caller can add binaries and
    further linear rows before ``model.optimize()`` (the model is updated on return).

    Parameters
    ----------
    form : MPCFormulation
        The formulation (horizon, z-bound and stone modes) of ``inst``.
    inst : ProblemInstance
        The instance (its horizon must be ``form.N``).
    p : (n_p,) array
        ``form.params.pack(inst)``.

    Raises
    ------
    ValueError
        When ``inst``'s horizon is not ``form.N`` or ``p`` has the wrong size.
    """
    if inst.horizon != form.N:
        raise ValueError(f"instance horizon {inst.horizon} != formulation horizon {form.N}")
    p = np.asarray(p, float)
    if p.shape != (form.params.size,):
        raise ValueError(f"parameter vector of size {p.size}, expected {form.params.size}")
    d = qcqp_data(form, p)
    n = form.n_x
    m = gp.Model(env=gurobi_env())
    for k, v in PARAMS.items():
        m.setParam(k, v)
    x = m.addMVar(n, lb=[_bound(v) for v in d.lbx], ub=[_bound(v) for v in d.ubx], name="x")
    m.setObjective(0.5 * (x @ d.Hf @ x) + d.gf @ x + d.f0, GRB.MINIMIZE)
    for r in range(d.Jl.shape[0]):
        row = d.Jl[r]
        nz = np.flatnonzero(row)
        e = row[nz] @ x[nz]
        if abs(d.lbg[r]) < INF_BOUND and d.lbg[r] == d.ubg[r]:
            m.addConstr(e == float(d.lbg[r]), name=f"lin{r}")
            continue
        if abs(d.lbg[r]) < INF_BOUND:
            m.addConstr(e >= float(d.lbg[r]), name=f"lin{r}_lo")
        if abs(d.ubg[r]) < INF_BOUND:
            m.addConstr(e <= float(d.ubg[r]), name=f"lin{r}_hi")
    for r, (H, g, c) in enumerate(d.bil):
        if np.any(H):
            m.addConstr(0.5 * (x @ H @ x) + g @ x + c == 0, name=f"dyn{r}")
        else:  # the first step's row: z^0 is data, so the row is linear
            nz = np.flatnonzero(g)
            m.addConstr(g[nz] @ x[nz] + c == 0, name=f"dyn{r}")
    m.update()
    return m, handles(form, x)


class GurobiBackend(Backend):
    """The NLP (13)-(17) as a nonconvex MIQCP in Gurobi, solved to global optimality.

    Parameters
    ----------
    horizon, z_bounds, stones
        As every backend.
    time_limit : float
        Wall-time limit of each solve, s (positive, finite).
    threads : int
        Gurobi's ``Threads`` (default 1, as :data:`PARAMS`).
    """

    name = "gurobi"
    needs_start = False

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        time_limit: float = 10.0,
        threads: int = 1,
    ):
        time_limit = float(time_limit)
        if not (math.isfinite(time_limit) and time_limit > 0):
            raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit}")
        if isinstance(threads, bool) or int(threads) != threads or threads < 1:
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        super().__init__(horizon, z_bounds, stones)
        self.time_limit, self.threads = time_limit, int(threads)

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        m, h = build_model(self.form, inst, p)
        m.setParam("TimeLimit", self.time_limit)
        m.setParam("Threads", self.threads)
        m.optimize()
        if m.Status == GRB.INF_OR_UNBD:
            m.setParam("DualReductions", 0)
            m.optimize()
        try:
            return self._result(inst, p, m, h["x"])
        finally:
            m.dispose()

    def _result(self, inst: ProblemInstance, p: np.ndarray, m, x) -> RawResult:
        """Gurobi's status, best point, bound and the point's gap (see the module doc)."""
        code = int(m.Status)
        status = GUROBI_STATUS.get(code, "failed")
        name = _STATUS_NAME.get(code, str(code))
        info: dict = {"gurobi_status": name, "nodes": int(_attr(m, "NodeCount") or 0)}
        if status == "failed":
            info["error"] = f"Gurobi status {name}"
        lb = None if status == "infeasible" else _attr(m, "ObjBound")
        if lb is None and status == "optimal" and m.SolCount > 0 and m.IsMIP == 0:
            lb = _attr(m, "ObjVal")  # solved as a convex QP (N = 1): its optimum is the bound
        if lb is not None and not (np.isfinite(lb) and abs(lb) < 1e20):
            lb = None
        if status == "infeasible" or m.SolCount == 0:
            return RawResult(status, lower_bound=lb, iterations=info["nodes"], info=info)
        xv = np.asarray(x.X, float)
        V = self.form.vars
        sigma = np.clip(xv[V.sigma], inst.sigma_min_k, inst.sigma_max_k)
        xt, _ = self.form.true_point(inst, sigma, xv[V.u], p)
        cost = self.form.cost(xt, p, with_penalty=V.soft)
        info["gurobi_primal"], info["gurobi_gap"] = _attr(m, "ObjVal"), _attr(m, "MIPGap")
        if lb is not None:
            gap_abs, info["gap"], certified = certified_gap(cost, lb)
            info["gap_abs"], info["certified"] = gap_abs, bool(certified)
        else:
            info["gap"], info["certified"] = None, False
        return RawResult(status, xv, lower_bound=lb, iterations=info["nodes"], info=info)
