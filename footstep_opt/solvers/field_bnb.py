"""Region choice with ``bnb``: one tree over the stones of every step and the timing.

A node is a set of allowed candidates per step (:class:`~footstep_opt.field_instance.FieldInstance`)
and a sigma box; nodes whose sets hold no choice of stones the legs can take (consecutive
candidates within the legs' reach, :func:`~footstep_opt.field_instance.step_possible`,
checked exactly over the choices of the node) are dropped.

Bounds (all valid lower bounds of every choice of the node over its sigma box):

* **Lagrangian bound** (the one that closes the gap): for any multipliers ``lam`` of the
  dynamics (14), ``f(x) + lam' g(x) + sum_k alpha_k (sigma_k - lo_k)(sigma_k - hi_k)``,
  with ``alpha`` making each block ``{sigma^k, z^(k-1)}`` positive semidefinite
  (``bnb``'s ``lagrangian_qp``), minimised over the node's sigma box and the linear rows (the
  other variables unbounded: a larger set, so still a bound) is a convex QP whose value
  is below the node's optimum. On a stone node the step boxes are the bounding boxes of
  the allowed candidates (a set holding every choice of the node). It is taken with the
  incumbent's multipliers, the multipliers of the choice's own local optimum (leaves) and
  those of the fixed-sigma QP at the box centre (leaves); the largest counts.
* ``bnb``'s McCormick bound (after bound tightening) where no Lagrangian bound is
  available (a QP failure, or no incumbent yet at a stone node).

The Lagrangian bound at a local optimum's multipliers is exact when that point is a
stationary point of the reduced cost ``V(sigma)`` (the fixed-sigma QP's value) and the
Lagrangian is convex there (``alpha = 0``, the usual case); a point a thousandth of a unit
of gradient away from stationarity loses ``|grad V| * width`` instead, linearly in the box
widths, and leaves the search splitting sigma for seconds (seen: 5000 nodes at a 1.5e-4
gap). Every choice's local optimum is therefore polished to stationarity
(:meth:`FieldSearch._stationary`: projected Newton steps on ``V(sigma)``, its gradient from
the fixed-sigma QP's multipliers by the envelope theorem, its Hessian by finite
differences), after the converged SQP.

Branching takes the stones first: the earliest step with more than one candidate is split
into one child per candidate (nearest to the relaxed touchdown first); a node of one
candidate per step (a leaf) splits sigma, at the box centre, on the sigma with the
largest bound error (``alpha_k w_k^2 + |dV/dsigma_k| w_k`` at the box centre). Incumbents:
the previous plan's stones and the nearest candidates (index 0) before the root, then at
every stone node the candidates nearest to the relaxed touchdowns, and every leaf's local
optimum and box centre.

The search is best-first and stops as ``bnb`` does: certified (``optimal``) when the
incumbent is within ``max(atol, rtol |UB|)`` of the smallest open bound, else at the node or
time limit with the incumbent, its bound and gap (``node_limit`` / ``time_limit``). The
returned :class:`~footstep_opt.solvers.base.Solution` is that of the chosen stones'
instance, with ``info["choice"]`` (candidate index per step) and ``info["stones"]`` (their
ids).

``timing`` restricts sigma: ``"free"`` (all steps, the bilinear problem), ``"first"``
(step 1 free, the others at ``sigma_des``: z^1 = sigma^1 z^0 - u^1 is linear in sigma^1,
so the problem is a convex MIQP; the first-step timing adaptation of ALIP-MPFC, without
its linearisation) or ``"fixed"`` (every step at ``sigma_des``, a convex MIQP): sigma of a
fixed step is ``sigma_des`` clipped into its bounds (16).
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Sequence
from dataclasses import replace

import casadi as ca
import numpy as np

from footstep_opt.field_instance import FieldInstance, step_possible
from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import RawResult, Solution
from footstep_opt.solvers.bnb import MIN_SPLIT_WIDTH, BranchAndBound

TIMINGS = ("free", "first", "fixed")

NEWTON_ITERS = 6
"""Newton steps on ``V(sigma)`` per polish of a choice's local optimum."""

FD_STEP = 1e-6
"""Finite-difference step of the Hessian of ``V(sigma)``, relative to ``max(1, |sigma|)``."""


def timing_instance(inst: ProblemInstance, timing: str) -> ProblemInstance:
    """``inst`` with the sigma bounds of ``timing`` (module docstring)."""
    if timing == "free":
        return inst
    if timing not in TIMINGS:
        raise ValueError(f"timing: must be one of {TIMINGS}, got {timing!r}")
    lo = np.asarray(inst.sigma_min_k, float).copy()
    hi = np.asarray(inst.sigma_max_k, float).copy()
    fixed = np.clip(np.asarray(inst.sigma_des, float), lo, hi)
    start = 1 if timing == "first" else 0
    lo[start:], hi[start:] = fixed[start:], fixed[start:]
    return replace(inst, sigma_min=lo, sigma_max=hi)


class FieldSearch:
    """The region-choice search on one :class:`BranchAndBound` (its engines are reused).

    Parameters
    ----------
    bnb : BranchAndBound
        The backend whose pieces bound and polish the nodes (exact stone mode).
    timing : str
        ``"free"``, ``"first"`` or ``"fixed"`` (module docstring).
    """

    def __init__(self, bnb: BranchAndBound, timing: str = "free"):
        if bnb.form.stones == "paper":
            raise ValueError("region choice needs the exact or field stone mode, not 'paper'")
        if timing not in TIMINGS:
            raise ValueError(f"timing: must be one of {TIMINGS}, got {timing!r}")
        self.bnb, self.timing = bnb, timing
        F = bnb.form
        lam = ca.SX.sym("lam", F.g_bil.shape[0])
        lagr = F.f / F.scale + ca.dot(lam, F.g_bil)
        # dV/dsigma of the fixed-sigma QP's value (scaled), by the envelope theorem
        self._grad = FastFunction(
            ca.Function("field_sigma_grad", [F.x, F.p, lam], [ca.gradient(lagr, F.x)[F.vars.sigma]])
        )
        sl = F.params.slices()
        self._sl_umin, self._sl_umax = sl["u_min"], sl["u_max"]
        self._xlo = np.full(F.n_x, -np.inf)
        self._xhi = np.full(F.n_x, np.inf)
        self.stats: dict = {}

    @property
    def name(self) -> str:
        return self.bnb.name if self.timing == "free" else f"{self.bnb.name}-timing-{self.timing}"

    def solve(
        self,
        finst: FieldInstance,
        warm_start: np.ndarray | None = None,
        warm_choice: Sequence[int] | None = None,
    ) -> Solution:
        """Choose a candidate per step and the timing; the chosen instance's solution."""
        t0 = time.perf_counter()
        b = self.bnb
        if not isinstance(finst, FieldInstance):
            raise TypeError(f"a FieldInstance is needed, got {type(finst).__name__}")
        if finst.horizon != b.horizon:
            raise ValueError(f"instance horizon {finst.horizon} != backend horizon {b.horizon}")
        base = timing_instance(finst.base, self.timing)
        finst = replace(finst, base=base)
        try:
            raw, choice = self._search(finst, warm_start, warm_choice, t0)
        except Exception as exc:  # a planner call must never raise inside a loop
            raw, choice = RawResult("failed", info={"error": f"{type(exc).__name__}: {exc}"}), None
        if choice is None:
            inst = finst.assign([0] * finst.horizon)
        else:
            inst = finst.assign(choice)
        p = b.form.params.pack(inst)
        sol = b._finish(inst, p, raw)
        sol.backend = self.name
        if choice is not None:
            sol.info["choice"] = [int(j) for j in choice]
            sol.info["stones"] = [int(finst.ids[k][j]) for k, j in enumerate(choice)]
        sol.info.update(self.stats)
        sol.solve_ms = (time.perf_counter() - t0) * 1e3
        return sol

    # -- pieces -------------------------------------------------------------------------
    def _lagrangian(self, p, lam, slo, shi):
        """``(bound, alpha, x)`` of the Lagrangian bound (module docstring) with
        multipliers ``lam`` on the sigma box ``[slo, shi]``; ``(None, None, None)`` when
        the QP fails or no alpha convexifies it."""
        b = self.bnb
        tpl = b.lag_tpl
        lo, hi = self._xlo.copy(), self._xhi.copy()
        lo[b._sig], hi[b._sig] = slo, shi
        alpha = b.convexifying_alpha(p, lam, lo, hi)
        if alpha is None:
            return None, None, None
        P_nz, q, A_nz, l_, u_ = tpl.evaluate(lam, alpha, lo, hi, p)
        res = b.lag_engine.solve(P_nz, q, A_nz, l_, u_)
        self.stats["lagrangian_qps"] = self.stats.get("lagrangian_qps", 0) + 1
        if res.status != "optimal":
            return None, None, None
        const = float(tpl.meta["const"](lam, alpha, lo, hi, p)[0][0])
        return (res.obj + const) * b._scale, alpha, res.x

    def _dV(self, p, x, lam) -> np.ndarray:
        """Gradient of the fixed-sigma QP's (scaled) value in sigma at its solution."""
        return self._grad(x, p, lam)[0].copy()

    def _stationary(self, inst, p, cand, lo, hi, deadline):
        """Projected Newton steps on ``V(sigma)`` from ``cand = (cost, x, lam)`` until its
        projected gradient is negligible for the bound (module docstring); the best point
        found as ``(cost, x, lam)``."""
        b = self.bnb
        s = np.clip(cand[1][b._sig], lo, hi)
        cur = b._upper(inst, p, s)
        if cur is None:
            return cand
        if cur[0] > cand[0]:
            return cand
        g = self._dV(p, cur[1], cur[2])
        width = float(np.max(hi - lo)) if len(lo) else 0.0
        for _ in range(NEWTON_ITERS):
            gtol = 0.05 * b._tol(cur[0]) / (b._scale * max(width, 1e-9))
            at_lo, at_hi = s <= lo + 1e-12, s >= hi - 1e-12
            free = ~((at_lo & (g > 0)) | (at_hi & (g < 0)) | (hi - lo < 1e-12))
            if not np.any(free) or float(np.max(np.abs(g[free]))) <= gtol:
                break
            if time.perf_counter() > deadline:
                break
            idx = np.flatnonzero(free)
            H = np.zeros((len(idx), len(idx)))
            ok = True
            for c, k in enumerate(idx):
                h = FD_STEP * max(1.0, abs(s[k]))
                if s[k] + h > hi[k]:
                    h = -h
                e = s.copy()
                e[k] += h
                out = b.fixed.solve_at(p, e)
                if out is None:
                    ok = False
                    break
                H[:, c] = (self._dV(p, *out)[idx] - g[idx]) / h
            if not ok:
                break
            H = 0.5 * (H + H.T)
            w, Q = np.linalg.eigh(H)
            w = np.maximum(np.abs(w), 1e-8 * max(1.0, float(np.max(np.abs(w)))))
            d = np.zeros_like(s)
            d[idx] = -(Q @ ((Q.T @ g[idx]) / w))
            t, moved = 1.0, False
            while t > 1e-3:
                sn = np.clip(s + t * d, lo, hi)
                up = b._upper(inst, p, sn)
                if up is not None and up[0] <= cur[0] + 1e-13 * abs(cur[0]):
                    gn = self._dV(p, up[1], up[2])
                    s, cur, g, moved = sn, up, gn, True
                    break
                t *= 0.5
            if not moved:
                break
        self.stats["newton_polishes"] = self.stats.get("newton_polishes", 0) + 1
        return cur

    # -- the search ---------------------------------------------------------------------
    def _search(self, finst, warm_start, warm_choice, t0):
        tree = _FieldTree(self, finst, warm_start, warm_choice, t0)
        out = tree.run()
        self.stats = tree.stats
        return out


class _FieldTree:
    """One region-choice search (the state :meth:`FieldSearch.solve` keeps per call)."""

    def __init__(self, search: FieldSearch, finst, warm_start, warm_choice, t0):
        self.search = search
        b = self.b = search.bnb
        self.finst = finst
        self.t0 = t0
        self.deadline = t0 + b.time_limit
        self.search_end = self.deadline - min(0.25 * b.time_limit, 0.03)
        self.stats: dict = {}
        base = self.base = finst.base
        self.lo0 = np.asarray(base.sigma_min_k, float).copy()
        self.hi0 = np.asarray(base.sigma_max_k, float).copy()
        self.V = b.form.vars
        self.comp = _Compatibility(finst)
        self.p_all = b.form.params.pack(finst.relaxed([range(n) for n in finst.counts]))
        b._prepare(base, self.p_all)
        b._scale = float(self.p_all[b.form.params.slices()["scale"]][0])
        b._count = b._failed = 0
        self.cache: dict[tuple, tuple[ProblemInstance, np.ndarray]] = {}
        # incumbent: cost, x, multipliers, choice; loc: each choice's polished local optimum
        self.inc: list = [math.inf, None, None, None]
        self.loc: dict[tuple, tuple | None] = {}
        self.pruned = math.inf
        N = finst.horizon
        s_warm = (
            warm_start[self.V.sigma]
            if warm_start is not None and np.all(np.isfinite(warm_start))
            else np.asarray(base.sigma_des, float)
        )
        if warm_choice is not None and len(warm_choice) == N:
            ok = all(0 <= int(j) < n for j, n in zip(warm_choice, finst.counts, strict=True))
            if ok:
                self.try_choice(warm_choice, s_warm)
        self.try_choice([0] * N, s_warm)

    # -- pieces -------------------------------------------------------------------------
    def p_masks(self, masks) -> np.ndarray:
        finst = self.finst
        p = self.p_all.copy()
        lo = np.array([finst.lo[k][list(m)].min(axis=0) for k, m in enumerate(masks)])
        hi = np.array([finst.hi[k][list(m)].max(axis=0) for k, m in enumerate(masks)])
        p[self.search._sl_umin], p[self.search._sl_umax] = lo.ravel(), hi.ravel()
        return p

    def leaf(self, choice: tuple) -> tuple[ProblemInstance, np.ndarray]:
        hit = self.cache.get(choice)
        if hit is None:
            inst = self.finst.assign(choice)
            hit = self.cache[choice] = (inst, self.p_masks([[j] for j in choice]))
        return hit

    def offer(self, cand, choice) -> None:
        inc = self.inc
        if cand is None or cand[0] >= inc[0]:
            return
        _inst_c, p_c = self.leaf(choice)
        inc[0], inc[1], inc[3] = cand[0], cand[1], choice
        inc[2] = cand[2] if len(cand) > 2 else self.b._lam_at(p_c, cand[1])

    def local(self, choice, sigma):
        """The choice's local optimum from ``sigma`` (once per choice), offered."""
        if choice in self.loc:
            return self.loc[choice]
        b, lo0, hi0 = self.b, self.lo0, self.hi0
        inst_c, p_c = self.leaf(choice)
        best = b._upper(inst_c, p_c, np.clip(sigma, lo0, hi0))
        if best is None:
            best = b._upper(inst_c, p_c, np.clip(self.base.sigma_des, lo0, hi0))
        if best is not None and b.polish and time.perf_counter() < self.deadline:
            sq = b._sqp(inst_c, p_c, best[1])
            if sq is not None and sq[0] < best[0]:
                lam = b._lam_at(p_c, sq[1])
                if lam is not None:
                    best = (sq[0], sq[1], lam)
            best = self.search._stationary(inst_c, p_c, best, lo0, hi0, self.deadline)
        self.loc[choice] = best
        self.offer(best, choice)
        return best

    def try_choice(self, choice, sigma) -> None:
        choice = tuple(int(j) for j in choice)
        if self.comp.choice_ok(choice):
            self.local(choice, sigma)

    def prunable(self, lb) -> bool:
        inc = self.inc
        if inc[1] is not None and inc[0] - lb <= self.b._tol(inc[0]):
            self.pruned = min(self.pruned, lb)
            return True
        return False

    # -- nodes --------------------------------------------------------------------------
    def stone_node(self, masks, parent_lb):
        b, finst, inc, V = self.b, self.finst, self.inc, self.V
        lo0, hi0 = self.lo0, self.hi0
        if not self.comp.any_ok(masks):
            return None
        p_r = self.p_masks(masks)
        b._count += 1
        lb, xr = parent_lb, None
        if inc[2] is not None:
            got, _al, _x = self.search._lagrangian(p_r, inc[2], lo0, hi0)
            if got is not None:
                lb = max(lb, got)
                if self.prunable(lb):
                    return None
        st, mc_lb, x, _w, _box = b._relax(self.base, p_r, lo0, hi0, inc[0])
        if st == "infeasible":
            return None
        if st != "optimal":
            b._failed += 1
        else:
            lb, xr = max(lb, mc_lb), x
        if self.prunable(lb):
            return None
        k_split = next(k for k, m in enumerate(masks) if len(m) > 1)
        order = tuple(masks[k_split])
        if xr is not None:
            td = np.cumsum(xr[V.u], axis=0)
            near = tuple(finst.nearest(k, m, td[k]) for k, m in enumerate(masks))
            self.try_choice(near, np.clip(xr[b._sig], lo0, hi0))
            order = tuple(
                sorted(masks[k_split], key=lambda j: _box_dist(finst, k_split, j, td[k_split]))
            )
        if self.prunable(lb):
            return None
        return lb, masks, lo0, hi0, "stone", k_split, order

    def leaf_node(self, masks, lo, hi, parent_lb):
        b, inc = self.b, self.inc
        choice = tuple(m[0] for m in masks)
        if not self.comp.choice_ok(choice):
            return None
        inst_c, p_c = self.leaf(choice)
        b._count += 1
        lb = parent_lb
        if inc[2] is not None:
            got, _al, _ = self.search._lagrangian(p_c, inc[2], lo, hi)
            if got is not None:
                lb = max(lb, got)
        if self.prunable(lb):
            return None
        mine = self.local(choice, 0.5 * (lo + hi))
        if mine is not None and mine[2] is not None:
            got, _al, _ = self.search._lagrangian(p_c, mine[2], lo, hi)
            if got is not None:
                lb = max(lb, got)
        if self.prunable(lb):
            return None
        # bnb's node (McCormick after tightening, the fixed-sigma QP at the relaxed
        # sigma, the Lagrangian bounds on the tightened box with that point's and the
        # choice's own polished multipliers) for what the cheap bounds left
        own = [inc[0], inc[1], mine[2] if mine is not None else inc[2]]
        got = b._node(inst_c, p_c, lo, hi, lb, lambda c: self.offer(c, choice), lambda: own)
        b._count -= 1
        if got is None:
            return None
        lb2, lo2, hi2, k, s = got
        lb2 = max(lb, lb2)
        if self.prunable(lb2):
            return None
        if not np.any(hi2 - lo2 >= MIN_SPLIT_WIDTH):
            return lb2, masks, lo2, hi2, "stuck", -1, None
        return lb2, masks, lo2, hi2, "sigma", k, s

    def node(self, masks, lo, hi, parent_lb):
        if all(len(m) == 1 for m in masks):
            return self.leaf_node(masks, lo, hi, parent_lb)
        return self.stone_node(masks, parent_lb)

    # -- the search ---------------------------------------------------------------------
    @staticmethod
    def children(masks, lo, hi, kind, k, s) -> list:
        if kind == "stone":
            out = []
            for j in s:
                m2 = list(masks)
                m2[k] = (j,)
                out.append((tuple(m2), lo, hi))
            return out
        clo, chi = lo.copy(), hi.copy()
        chi[k] = s
        lo2, hi2 = lo.copy(), hi.copy()
        lo2[k] = s
        return [(masks, clo, chi), (masks, lo2, hi2)]

    def run(self):
        b, inc = self.b, self.inc
        masks0 = tuple(tuple(range(n)) for n in self.finst.counts)
        heap: list = []
        counter = 0
        stuck_lb = math.inf
        root = self.node(masks0, self.lo0, self.hi0, -math.inf)
        if root is not None:
            heap.append((root[0], counter, root))
        while heap:
            if inc[1] is not None and inc[0] - heap[0][0] <= b._tol(inc[0]):
                break
            if b._count >= b.max_nodes or time.perf_counter() > self.search_end:
                break
            _, _, (nlb, masks, lo, hi, kind, k, s) = heapq.heappop(heap)
            if inc[1] is not None and inc[0] - nlb <= b._tol(inc[0]):
                self.pruned = min(self.pruned, nlb)
                continue
            if kind == "stuck":
                stuck_lb = min(stuck_lb, nlb)
                continue
            for m2, clo, chi in self.children(masks, lo, hi, kind, k, s):
                child = self.node(m2, clo, chi, nlb)
                if child is None:
                    continue
                counter += 1
                heapq.heappush(heap, (child[0], counter, child))
        return self.result(heap, stuck_lb)

    def result(self, heap, stuck_lb):
        b, inc = self.b, self.inc
        nodes = b._count
        self.stats["choices_solved"] = len(self.loc)
        limit = "node_limit" if nodes >= b.max_nodes else "time_limit"
        if inc[1] is None:
            info = {"nodes": nodes}
            if heap:
                return RawResult(limit, iterations=nodes, info=info), None
            if b._failed == 0:
                return RawResult("infeasible", iterations=nodes, info=info), None
            info["error"] = f"the relaxation QP failed at {b._failed} of {nodes} nodes"
            return RawResult("failed", iterations=nodes, info=info), None
        lower = min(self.pruned, stuck_lb, heap[0][0] if heap else math.inf, inc[0])
        raw = b._result(inc[0], inc[1], lower, nodes, self.t0, limit, failed=b._failed)
        return raw, inc[3]


class _Compatibility:
    """Which choices of stones are steps the legs can take: the pairwise
    :func:`~footstep_opt.field_instance.step_possible` of consecutive candidates (and of the
    stance foot and step 1's), and whether a node's candidate sets hold such a choice."""

    def __init__(self, finst: FieldInstance):
        N = finst.horizon
        boxes = [[finst.world_boxes(k, [j]) for j in range(finst.counts[k])] for k in range(N)]
        z = np.zeros(2)
        self.first = [step_possible(z, z, lo, hi, float(finst.side[0])) for lo, hi in boxes[0]]
        self.pair = [
            [
                [step_possible(a[0], a[1], c[0], c[1], float(finst.side[k])) for c in boxes[k]]
                for a in boxes[k - 1]
            ]
            for k in range(1, N)
        ]

    def choice_ok(self, choice: Sequence[int]) -> bool:
        if not self.first[choice[0]]:
            return False
        return all(self.pair[k - 1][choice[k - 1]][choice[k]] for k in range(1, len(choice)))

    def any_ok(self, masks: Sequence[Sequence[int]]) -> bool:
        reach = {j for j in masks[0] if self.first[j]}
        for k in range(1, len(masks)):
            if not reach:
                return False
            tab = self.pair[k - 1]
            reach = {j for j in masks[k] if any(tab[i][j] for i in reach)}
        return bool(reach)


def _box_dist(finst: FieldInstance, k: int, j: int, p: np.ndarray) -> float:
    rel = np.asarray(p, float) - finst.shift[k]
    d = np.maximum(np.maximum(finst.lo[k][j] - rel, rel - finst.hi[k][j]), 0.0)
    return float(d @ d)


class _TimingMIQP(BranchAndBound):
    """``bnb`` with the timing restricted (:func:`timing_instance`): on an instance of one
    stone per step a certified QP; on a stone field a convex MIQP over the stones."""

    field_timing = "fixed"
    method = "miqp-fixed"

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.method if self.qp_solver == "daqp" else f"{self.method}-{self.qp_solver}"

    def solve(self, inst, warm_start=None, certify=True):  # type: ignore[override]
        return super().solve(timing_instance(inst, self.field_timing), warm_start, certify)


class FixedTimingMIQP(_TimingMIQP):
    """``miqp-fixed``: every step at the nominal timing (``sigma_des``); the stones chosen
    by branch and bound on a convex MIQP."""

    field_timing = "fixed"
    method = "miqp-fixed"


class FirstStepTimingMIQP(_TimingMIQP):
    """``miqp-t1``: the first step's timing free, the others nominal (the first-step timing
    adaptation of ALIP-MPFC; exact here, since z^1 is linear in sigma^1); the stones chosen
    by branch and bound on a convex MIQP."""

    field_timing = "first"
    method = "miqp-t1"
