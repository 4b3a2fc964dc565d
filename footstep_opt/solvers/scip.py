"""``scip``: the exact bilinear MPC handed to SCIP (pyscipopt, optional extra ``scip``).

An independent global solver for checking ``bnb``. The program is read off the one
symbolic formulation (:func:`~footstep_opt.solvers.qcqp.qcqp_data`: the Hessian, gradient
and constant of the cost and of every dynamics row (14), the linear rows and the variable
bounds); :func:`build_model` makes it a SCIP model with an epigraph variable for
the convex quadratic cost (SCIP wants a linear objective) and one quadratic equality per
dynamics row. A new model is built per solve (SCIP has no cheap in-place update; this is
a reference solver, not a planner). ``time_limit`` (s) bounds each solve.

The result carries SCIP's own status (:data:`SCIP_STATUS`: ``"optimal"`` when SCIP closed
its gap, ``"time_limit"`` / ``"node_limit"`` at a limit, with the best point found), SCIP's
dual bound as ``lower_bound``, the node count, and the gap of the returned point computed
as ``bnb``'s (:func:`~footstep_opt.solvers.bnb.certified_gap`: its cost (13) with ``z`` from
the true dynamics over that bound), so the two are comparable; ``info["certified"]`` says
whether it is within ``bnb``'s tolerance. SCIP's objective is its own point's, within its
feasibility tolerances: in soft mode a slack 1e-8 below 0 is worth ``rho * 1e-8`` (rho =
2e8 there), so SCIP can stop ``optimal`` with a true gap above 1e-4; the gap says so.

SCIP's LP solver, SoPlex built without GMP, writes "Cannot set feasibility tolerance to
small value ... without GMP" to the C-level stderr whenever SCIP tightens its LP
tolerance (the nonlinear handler's ``tightenlpfeastol``, then the LP's stability retries),
whatever ``hideOutput`` says. The solve runs with file descriptors 1 and 2 redirected
(:func:`soplex_quiet`); those lines are counted in ``info["soplex_gmp_warnings"]`` and
anything else written there is passed on.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
from collections.abc import Iterator

import numpy as np

from footstep_opt.formulations.mpc import MPCFormulation
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import Backend, RawResult
from footstep_opt.solvers.bnb import certified_gap
from footstep_opt.solvers.qcqp import INF_BOUND, handles, qcqp_data, quad_expr

try:
    import pyscipopt
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("the scip backend needs pyscipopt: pip install '.[scip]'") from exc

SCIP_STATUS = {
    "optimal": "optimal",
    "gaplimit": "optimal",  # SCIP's gap limit (``gap``, 1e-6) reached: its certificate
    "timelimit": "time_limit",
    "nodelimit": "node_limit",
    "totalnodelimit": "node_limit",
    "stallnodelimit": "node_limit",
    "infeasible": "infeasible",
}
"""pyscipopt's ``getStatus()`` to the statuses of :mod:`footstep_opt.solvers.base`; any
other (``memlimit``, ``userinterrupt``, ``unbounded``, ``unknown``, ...) is ``"failed"``."""

GMP_WARNING = re.compile(rb"Cannot set \w+ tolerance to small value \S+ without GMP - using \S+\n?")
"""SoPlex's warning when asked for an LP tolerance below 1e-10 without GMP (harmless:
it keeps 1e-10)."""


@contextlib.contextmanager
def _filtered_fd(fd: int, info: dict) -> Iterator[None]:
    """Run the block with file descriptor ``fd`` in a temporary file, then write its bytes
    back to ``fd`` without SoPlex's GMP warnings (counted into
    ``info["soplex_gmp_warnings"]``)."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    try:
        saved = os.dup(fd)
    except OSError:  # no such descriptor to redirect
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield
        finally:
            for stream in (sys.stdout, sys.stderr):
                stream.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            rest, n = GMP_WARNING.subn(b"", tmp.read())
            info["soplex_gmp_warnings"] = info.get("soplex_gmp_warnings", 0) + n
            while rest:
                rest = rest[os.write(fd, rest) :]


@contextlib.contextmanager
def soplex_quiet(info: dict) -> Iterator[None]:
    """Run the block without SoPlex's GMP tolerance warnings (:data:`GMP_WARNING`) on the
    C-level stderr (where this build writes them) or stdout: both descriptors go to
    temporary files, the warnings are counted into ``info["soplex_gmp_warnings"]`` and every
    other byte is passed on."""
    with _filtered_fd(1, info), _filtered_fd(2, info):
        yield


def build_model(form: MPCFormulation, inst: ProblemInstance, p: np.ndarray):
    """The instance's program as a SCIP model, not yet solved: ``(model, handles)``.

    Variables follow ``form.vars``; the convex quadratic cost (13) (unscaled, with the
    soft-bound penalty in soft mode) is the epigraph variable ``handles["t"]`` that the
    model minimises; every dynamics row (14) is a quadratic equality. ``handles`` also has
    ``"x"`` (the list of variables) and ``"z"``, ``"sigma"``, ``"u"``, ``"s"``
    (:func:`~footstep_opt.solvers.qcqp.handles`), so that a caller can add variables and
    rows before ``optimize()``. Output is hidden; limits and tolerances are the caller's.

    Parameters
    ----------
    form : MPCFormulation
        The formulation (horizon, z-bound and stone modes) of ``inst``.
    inst : ProblemInstance
        The instance (its horizon must be ``form.N``).
    p : (n_p,) array
        ``form.params.pack(inst)``.
    """
    if inst.horizon != form.N:
        raise ValueError(f"instance horizon {inst.horizon} != formulation horizon {form.N}")
    d = qcqp_data(form, p)
    n = form.n_x
    m = pyscipopt.Model()
    m.hideOutput()

    def bnd(v):
        v = float(v)
        return None if abs(v) >= INF_BOUND else v

    xs = [m.addVar(f"x{i}", lb=bnd(d.lbx[i]), ub=bnd(d.ubx[i])) for i in range(n)]

    def quad(H, g, c):
        return quad_expr(H, g, c, xs)

    t = m.addVar("t", lb=None, ub=None)
    m.addCons(quad(d.Hf, d.gf, d.f0) <= t)
    for r in range(d.Jl.shape[0]):
        e = pyscipopt.quicksum(float(d.Jl[r, i]) * xs[i] for i in range(n) if d.Jl[r, i] != 0)
        lo, hi = bnd(d.lbg[r]), bnd(d.ubg[r])
        if lo is not None:
            m.addCons(e >= lo)
        if hi is not None:
            m.addCons(e <= hi)
    for H, g, c in d.bil:
        m.addCons(quad(H, g, c) == 0)
    m.setObjective(t, "minimize")
    return m, {**handles(form, xs), "t": t}


class SCIPBackend(Backend):
    """The NLP (13)-(17) as a nonconvex QCQP in SCIP, solved to global optimality."""

    name = "scip"
    needs_start = False

    def __init__(
        self,
        horizon: int,
        z_bounds="hard",
        stones="paper",
        time_limit: float = 10.0,
        gap: float = 1e-6,
        threads: int = 1,
    ):
        super().__init__(horizon, z_bounds, stones)
        self.time_limit, self.gap_limit = float(time_limit), float(gap)

    def _solve(self, inst: ProblemInstance, p: np.ndarray, x0: np.ndarray) -> RawResult:
        m, h = build_model(self.form, inst, p)
        m.setParam("limits/time", self.time_limit)
        m.setParam("limits/gap", self.gap_limit)
        m.setParam("parallel/maxnthreads", 1)
        info: dict = {}
        with soplex_quiet(info):
            m.optimize()
        return self._result(inst, p, m, h["x"], info)

    def _result(self, inst: ProblemInstance, p: np.ndarray, m, xs, info: dict) -> RawResult:
        """SCIP's status, best point, dual bound and the point's gap (see the module doc)."""
        scip_status = m.getStatus()
        status = SCIP_STATUS.get(scip_status, "failed")
        info.update(scip_status=scip_status, nodes=int(m.getNNodes()))
        if status == "failed":
            info["error"] = f"SCIP status {scip_status}"
        lb = float(m.getDualbound())
        lb = lb if np.isfinite(lb) and abs(lb) < 1e20 else None  # SCIP's +-1e20 is infinite
        if status == "infeasible" or m.getNSols() == 0:
            return RawResult(status, lower_bound=lb, iterations=info["nodes"], info=info)
        sol = m.getBestSol()
        x = np.array([m.getSolVal(sol, v) for v in xs])
        V = self.form.vars
        sigma = np.clip(x[V.sigma], inst.sigma_min_k, inst.sigma_max_k)
        xt, _ = self.form.true_point(inst, sigma, x[V.u], p)
        cost = self.form.cost(xt, p, with_penalty=V.soft)
        info["scip_primal"], info["scip_gap"] = float(m.getPrimalbound()), float(m.getGap())
        if lb is not None:
            gap_abs, info["gap"], certified = certified_gap(cost, lb)
            info["gap_abs"], info["certified"] = gap_abs, bool(certified)
        else:
            info["gap"], info["certified"] = None, False
        return RawResult(status, x, lower_bound=lb, iterations=info["nodes"], info=info)
