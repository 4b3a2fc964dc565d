"""The region-choice problem as a MIQCP, for SCIP (pyscipopt) and Gurobi (gurobipy).

An independent reference for :class:`~footstep_opt.solvers.field_bnb.FieldSearch`. The
program is read off the one symbolic formulation as :mod:`.scip` reads it (CasADi gives
the Hessian, gradient and constant of the cost and of every dynamics row (14), the linear
rows and the variable bounds, here at the parameters of the instance whose step boxes are
the bounding boxes of each step's candidates). The touchdown rows of exact stone mode
(``p^k = sum_{i<=k} u^i`` per axis, found by which row bounds move with ``u_min``/``u_max``)
then take the candidate boxes through binaries ``b_kj`` with ``sum_j b_kj = 1``, in one of two
forms (``form``):

* ``"bigm"``: ``L_kj - M^-_kj (1 - b_kj) <= p^k_d <= U_kj + M^+_kj (1 - b_kj)`` with the
  tight per-candidate ``M`` of the bounding box of the step's candidates
  (``M^-_kj = L_kj - min_i L_ki``, ``M^+_kj = max_i U_ki - U_kj``);
* ``"hull"``: the convex-hull (extended) formulation of the union of boxes: one copy
  ``y_kjd`` of the touchdown per candidate, ``p^k_d = sum_j y_kjd``,
  ``L_kj b_kj <= y_kjd <= U_kj b_kj``.

Choices the legs cannot take (:func:`~footstep_opt.field_instance.step_possible` of
consecutive candidates, and of the stance foot and step 1's) are cut by
``b_(k-1)i + b_kj <= 1`` (and ``b_1j = 0``), so the feasible set is the field search's. Every
variable also gets the bounds ``bnb``'s propagation proves on the bounding-box instance
(valid for every choice). A new model per solve; ``time_limit`` (s) bounds it.

Statuses as :mod:`.scip`'s (:data:`~footstep_opt.solvers.scip.SCIP_STATUS`; Gurobi's
``OPTIMAL`` likewise ``optimal`` only when it closed its gap, ``TIME_LIMIT``
``time_limit``, ``NODE_LIMIT`` ``node_limit``, ``INFEASIBLE`` ``infeasible``, else
``failed``); the gap of the returned point is computed as ``bnb``'s
(:func:`~footstep_opt.solvers.bnb.certified_gap`, its true cost (13) over the solver's dual
bound). :func:`root_bound` is the continuous relaxation of either form with McCormick
envelopes of the bilinear terms on those bounds (a convex QP, solved by Gurobi): the two
forms' root bounds are compared in docs/backends.md.
"""

from __future__ import annotations

import math
import time

import numpy as np

from footstep_opt.field_instance import FieldInstance
from footstep_opt.solvers.base import Backend, RawResult, Solution
from footstep_opt.solvers.bnb import certified_gap
from footstep_opt.solvers.qcqp import qcqp_data, quad_expr

FORMS = ("hull", "bigm")
DEFAULT_FORM = "hull"
"""The form of the references (the tighter root bound on the random field instances,
docs/backends.md)."""

SOLVERS = ("scip", "gurobi")
INF_BOUND = 1e9

GUROBI_STATUS = {2: "optimal", 3: "infeasible", 4: "infeasible", 8: "node_limit", 9: "time_limit"}
"""Gurobi's status codes (OPTIMAL, INFEASIBLE, INF_OR_UNBD, NODE_LIMIT, TIME_LIMIT) to ours
(INF_OR_UNBD is infeasible here: the cost (13) is bounded below by 0); any other is
``"failed"``."""


def _bnd(v: float) -> float | None:
    v = float(v)
    return None if abs(v) >= INF_BOUND else v


def _moved(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Where two bound vectors differ (infinite entries equal to themselves)."""
    with np.errstate(invalid="ignore"):
        same = (a == b) | (np.isfinite(a) & np.isfinite(b) & (np.abs(a - b) <= 1e-12))
    return ~same


class FieldMIQCP(Backend):
    """The region-choice MIQCP on SCIP or Gurobi (module docstring).

    Parameters
    ----------
    horizon : int
    z_bounds : str
        ``"soft"`` (the planner's) or ``"hard"``.
    solver : str
        ``"scip"`` or ``"gurobi"``.
    form : str
        ``"hull"`` (default) or ``"bigm"``.
    time_limit : float
        Per solve, s.
    gap : float
        The solver's relative gap limit.
    """

    needs_start = False

    def __init__(
        self,
        horizon: int,
        z_bounds: str = "soft",
        solver: str = "scip",
        form: str = DEFAULT_FORM,
        time_limit: float = 10.0,
        gap: float = 1e-6,
    ):
        super().__init__(horizon, z_bounds, "field")
        if solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {SOLVERS}, got {solver!r}")
        if form not in FORMS:
            raise ValueError(f"form: must be one of {FORMS}, got {form!r}")
        if solver == "scip":
            import pyscipopt  # noqa: F401  (ImportError: the caller skips)
        else:
            import gurobipy  # noqa: F401
        self.solver, self.formulation = solver, form
        self.time_limit, self.gap_limit = float(time_limit), float(gap)
        self._bnb = None

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"{self.solver}-field-{self.formulation}"

    # -- data ---------------------------------------------------------------------------
    def _data(self, finst: FieldInstance) -> dict:
        """Every number of the model of ``finst``."""
        F = self.form
        sl = F.params.slices()
        inst = finst.relaxed([range(n) for n in finst.counts])
        p = F.params.pack(inst)
        q = qcqp_data(F, p)
        lbg, ubg = q.lbg.copy(), q.ubg.copy()
        # touchdown rows: which row bounds move with u_min / u_max of step k, axis d
        rows = {}
        for k in range(finst.horizon):
            for d in range(2):
                pp = p.copy()
                pp[sl["u_min"].start + 2 * k + d] -= 0.125
                pp[sl["u_max"].start + 2 * k + d] += 0.25
                q2 = qcqp_data(F, pp)
                dl = np.flatnonzero(_moved(q2.lbg, lbg))
                du = np.flatnonzero(_moved(q2.ubg, ubg))
                if len(dl) != 1 or len(du) != 1 or dl[0] != du[0]:
                    raise ValueError("field MIQCP: touchdown rows not found in the formulation")
                r = int(dl[0])
                rows[(k, d)] = (r, float(lbg[r] - inst.u_min[k, d]))
        # bounds bnb's propagation proves on the bounding-box instance (valid for all)
        blo, bhi = q.lbx.copy(), q.ubx.copy()
        got = self._propagated(inst, p)
        if got is not None:
            blo, bhi = np.maximum(blo, got[0]), np.minimum(bhi, got[1])
        return {
            "inst": inst, "p": p, "Hf": q.Hf, "gf": q.gf, "f0": q.f0,
            "Jl": q.Jl, "lbg": lbg, "ubg": ubg, "lbx": blo, "ubx": bhi, "rows": rows,
            "bil": q.bil,
            "scale": float(p[sl["scale"]][0]),
        }  # fmt: skip

    def _propagated(self, inst, p):
        from footstep_opt.solvers.bnb import BranchAndBound

        if self._bnb is None:
            self._bnb = BranchAndBound(self.horizon, self.z_bounds, "field")
        b = self._bnb
        b._prepare(inst, p)
        got = b.relax.bounds(p)
        if got is None:
            return None
        return b._tighten(got[0].copy(), got[1].copy(), math.inf)

    # -- the model, on either solver ----------------------------------------------------
    def _build(self, m, finst: FieldInstance, D: dict, relax: bool = False):
        """Variables and constraints on the adapter ``m``; returns ``(x vars, b vars)``."""
        from footstep_opt.solvers.field_bnb import _Compatibility

        n = self.form.n_x
        xs = [m.var(f"x{i}", _bnd(D["lbx"][i]), _bnd(D["ubx"][i])) for i in range(n)]
        m.objective(D["Hf"], D["gf"], D["f0"], xs)
        td_rows = {r: kd for kd, (r, _c) in D["rows"].items()}
        Jl, lbg, ubg = D["Jl"], D["lbg"], D["ubg"]
        for r in range(Jl.shape[0]):
            if r in td_rows:
                continue
            terms = [(float(Jl[r, i]), xs[i]) for i in range(n) if Jl[r, i] != 0]
            m.linear(terms, _bnd(lbg[r]), _bnd(ubg[r]))
        for H, g, c in D["bil"]:
            m.bilinear(H, g, c, xs)
        bvars = []
        for k in range(finst.horizon):
            M = finst.counts[k]
            bk = [m.binary(f"b{k}_{j}", relax) for j in range(M)]
            bvars.append(bk)
            m.linear([(1.0, v) for v in bk], 1.0, 1.0)
            for d in range(2):
                r, c = D["rows"][(k, d)]
                e = [(float(Jl[r, i]), xs[i]) for i in range(n) if Jl[r, i] != 0]
                L, U = finst.lo[k][:, d] + c, finst.hi[k][:, d] + c
                lo_all, hi_all = float(L.min()), float(U.max())
                m.linear(e, lo_all, hi_all)
                if M == 1:
                    continue
                if self.formulation == "bigm":
                    for j in range(M):
                        # e >= L_j - (L_j - lo_all)(1 - b_j);  e <= U_j + (hi_all - U_j)(1 - b_j)
                        m.linear(e + [(-(L[j] - lo_all), bk[j])], lo_all, None)
                        m.linear(e + [((hi_all - U[j]), bk[j])], None, hi_all)
                else:
                    ys = [m.var(f"y{k}_{d}_{j}", min(L[j], 0.0), max(U[j], 0.0)) for j in range(M)]
                    m.linear(e + [(-1.0, y) for y in ys], 0.0, 0.0)
                    for j in range(M):
                        m.linear([(1.0, ys[j]), (-float(L[j]), bk[j])], 0.0, None)
                        m.linear([(1.0, ys[j]), (-float(U[j]), bk[j])], None, 0.0)
        comp = _Compatibility(finst)
        for j, ok in enumerate(comp.first):
            if not ok:
                m.linear([(1.0, bvars[0][j])], None, 0.0)
        for k in range(1, finst.horizon):
            for i, row in enumerate(comp.pair[k - 1]):
                for j, ok in enumerate(row):
                    if not ok:
                        m.linear([(1.0, bvars[k - 1][i]), (1.0, bvars[k][j])], None, 1.0)
        return xs, bvars

    def solve_field(self, finst: FieldInstance) -> Solution:
        """The region-choice optimum of ``finst`` (or the best point at a limit), the chosen
        instance's :class:`Solution` with ``info["choice"]``, ``info["stones"]``."""
        t0 = time.perf_counter()
        if finst.horizon != self.horizon:
            raise ValueError(f"instance horizon {finst.horizon} != backend horizon {self.horizon}")
        D = self._data(finst)
        m = _Gurobi(self) if self.solver == "gurobi" else _SCIP(self)
        xs, bvars = self._build(m, finst, D)
        info: dict = {}
        status, lb, nodes, x, bval = m.optimize(xs, bvars, info)
        info["nodes"] = nodes
        choice = None
        if x is not None:
            choice = [int(np.argmax(bv)) for bv in bval]
        inst = finst.assign(choice if choice is not None else [0] * finst.horizon)
        p = self.form.params.pack(inst)
        raw = RawResult(status, x, lower_bound=lb, iterations=nodes, info=info)
        sol = self._finish(inst, p, raw)
        if sol.cost is not None and lb is not None:
            gap_abs, sol.info["gap"], cert = certified_gap(sol.cost, lb)
            sol.info["gap_abs"], sol.info["certified"] = gap_abs, bool(cert)
        else:
            sol.info["gap"], sol.info["certified"] = None, False
        if choice is not None:
            sol.info["choice"] = choice
            sol.info["stones"] = [int(finst.ids[k][j]) for k, j in enumerate(choice)]
        sol.nodes = nodes
        sol.solve_ms = (time.perf_counter() - t0) * 1e3
        return sol

    def _solve(self, inst, p, x0):  # pragma: no cover - region choice only
        raise NotImplementedError("FieldMIQCP solves FieldInstances: use solve_field")


class _SCIP:
    """Model adapter: pyscipopt (epigraph objective, quadratic equalities)."""

    def __init__(self, owner: FieldMIQCP):
        import pyscipopt

        self.ps = pyscipopt
        self.owner = owner
        m = pyscipopt.Model()
        m.hideOutput()
        m.setParam("limits/time", owner.time_limit)
        m.setParam("limits/gap", owner.gap_limit)
        m.setParam("parallel/maxnthreads", 1)
        self.m = m

    def var(self, name, lb, ub):
        return self.m.addVar(name, lb=lb, ub=ub)

    def binary(self, name, relax):
        return self.m.addVar(name, vtype="C" if relax else "B", lb=0.0, ub=1.0)

    def _quad(self, H, g, c, xs):
        return quad_expr(H, g, c, xs)

    def objective(self, H, g, c, xs):
        t = self.m.addVar("t", lb=None, ub=None)
        self.m.addCons(self._quad(H, g, c, xs) <= t)
        self.m.setObjective(t, "minimize")

    def linear(self, terms, lo, hi):
        e = self.ps.quicksum(a * v for a, v in terms)
        if lo is not None and hi is not None and lo == hi:
            self.m.addCons(e == lo)
            return
        if lo is not None:
            self.m.addCons(e >= lo)
        if hi is not None:
            self.m.addCons(e <= hi)

    def bilinear(self, H, g, c, xs):
        self.m.addCons(self._quad(H, g, c, xs) == 0)

    def optimize(self, xs, bvars, info):
        from footstep_opt.solvers.scip import SCIP_STATUS, soplex_quiet

        with soplex_quiet(info):
            self.m.optimize()
        st = self.m.getStatus()
        status = SCIP_STATUS.get(st, "failed")
        info["solver_status"] = st
        if status == "failed":
            info["error"] = f"SCIP status {st}"
        lb = float(self.m.getDualbound())
        lb = lb if np.isfinite(lb) and abs(lb) < 1e20 else None
        nodes = int(self.m.getNNodes())
        if status == "infeasible" or self.m.getNSols() == 0:
            return status, lb, nodes, None, None
        sol = self.m.getBestSol()
        x = np.array([self.m.getSolVal(sol, v) for v in xs])
        bval = [[self.m.getSolVal(sol, v) for v in bk] for bk in bvars]
        return status, lb, nodes, x, bval


class _Gurobi:
    """Model adapter: gurobipy (quadratic objective, bilinear equalities, NonConvex 2)."""

    def __init__(self, owner: FieldMIQCP):
        import gurobipy as gp

        self.gp = gp
        env = gp.Env(empty=True)
        env.setParam("OutputFlag", 0)
        env.start()
        m = gp.Model(env=env)
        m.Params.TimeLimit = owner.time_limit
        m.Params.MIPGap = owner.gap_limit
        m.Params.Threads = 1
        m.Params.NonConvex = 2
        self.m, self.env = m, env

    def var(self, name, lb, ub):
        g = self.gp.GRB
        return self.m.addVar(lb=-g.INFINITY if lb is None else lb,
                             ub=g.INFINITY if ub is None else ub, name=name)  # fmt: skip

    def binary(self, name, relax):
        g = self.gp.GRB
        return self.m.addVar(lb=0.0, ub=1.0, vtype=g.CONTINUOUS if relax else g.BINARY, name=name)

    def _quad(self, H, g, c, xs):
        e = self.gp.QuadExpr(float(c))
        nz_g = np.flatnonzero(g)
        if len(nz_g):
            e.addTerms([float(g[i]) for i in nz_g], [xs[i] for i in nz_g])
        ii, jj = np.nonzero(np.triu(H + H.T - np.diag(np.diag(H))))
        for i, j in zip(ii, jj, strict=True):
            h = H[i, j] if i == j else H[i, j] + H[j, i]
            e.addTerms(0.5 * float(h), xs[i], xs[j])
        return e

    def objective(self, H, g, c, xs):
        self.m.setObjective(self._quad(H, g, c, xs), self.gp.GRB.MINIMIZE)

    def linear(self, terms, lo, hi):
        e = self.gp.LinExpr([a for a, _ in terms], [v for _, v in terms])
        if lo is not None and hi is not None and lo == hi:
            self.m.addConstr(e == lo)
            return
        if lo is not None:
            self.m.addConstr(e >= lo)
        if hi is not None:
            self.m.addConstr(e <= hi)

    def bilinear(self, H, g, c, xs):
        self.m.addQConstr(self._quad(H, g, c, xs) == 0)

    def optimize(self, xs, bvars, info):
        m = self.m
        m.optimize()
        st = int(m.Status)
        status = GUROBI_STATUS.get(st, "failed")
        info["solver_status"] = st
        if status == "failed":
            info["error"] = f"Gurobi status {st}"
        try:
            lb = float(m.ObjBound)
        except (AttributeError, self.gp.GurobiError):
            lb = None
        if lb is not None and not (np.isfinite(lb) and abs(lb) < 1e20):
            lb = None
        nodes = int(m.NodeCount)
        if status == "infeasible" or m.SolCount == 0:
            self._close()
            return status, lb, nodes, None, None
        x = np.array([v.X for v in xs])
        bval = [[v.X for v in bk] for bk in bvars]
        self._close()
        return status, lb, nodes, x, bval

    def _close(self):
        self.m.dispose()
        self.env.dispose()


class _McCormickRelaxation(_Gurobi):
    """The continuous relaxation of a form with McCormick envelopes (a convex QP)."""

    def __init__(self, owner, lbx, ubx):
        super().__init__(owner)
        self.m.Params.NonConvex = -1
        self.lbx, self.ubx = lbx, ubx
        self.w: dict = {}

    def bilinear(self, H, g, c, xs):
        e = self.gp.LinExpr(float(c))
        nz_g = np.flatnonzero(g)
        if len(nz_g):
            e.addTerms([float(g[i]) for i in nz_g], [xs[i] for i in nz_g])
        n = len(xs)
        for i in range(n):
            for j in range(i, n):
                h = H[i, j] if i == j else H[i, j] + H[j, i]
                if h == 0:
                    continue
                if i == j:
                    raise ValueError("McCormick relaxation: a square term in a dynamics row")
                e.addTerms(0.5 * float(h), self._w(i, j, xs))
        self.m.addConstr(e == 0)

    def _w(self, i, j, xs):
        if (i, j) in self.w:
            return self.w[(i, j)]
        li, ui, lj, uj = self.lbx[i], self.ubx[i], self.lbx[j], self.ubx[j]
        if not all(abs(v) < INF_BOUND for v in (li, ui, lj, uj)):
            raise ValueError("McCormick relaxation: an unbounded factor of a product")
        w = self.m.addVar(lb=-self.gp.GRB.INFINITY, name=f"w{i}_{j}")
        xi, xj = xs[i], xs[j]
        a = self.m.addConstr
        a(w >= li * xj + lj * xi - li * lj)
        a(w >= ui * xj + uj * xi - ui * uj)
        a(w <= ui * xj + lj * xi - ui * lj)
        a(w <= li * xj + uj * xi - li * uj)
        self.w[(i, j)] = w
        return w

    def solve(self):
        self.m.optimize()
        st = int(self.m.Status)
        val = float(self.m.ObjVal) if st == 2 else None
        self._close()
        return val


def root_bound(
    finst: FieldInstance, form: str = DEFAULT_FORM, z_bounds: str = "soft"
) -> float | None:
    """The root bound of ``form``: its continuous relaxation (binaries in [0, 1]) with
    McCormick envelopes of the bilinear terms on the propagated bounds, solved by Gurobi
    (cost units of (13); None if the QP fails)."""
    owner = FieldMIQCP(finst.horizon, z_bounds, "gurobi", form)
    D = owner._data(finst)
    m = _McCormickRelaxation(owner, D["lbx"], D["ubx"])
    owner._build(m, finst, D, relax=True)
    return m.solve()
