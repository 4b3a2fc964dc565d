"""Region choice with ``bnb``: one tree over the stones of every step and the timing.

A node is a set of allowed candidates per step (:class:`~footstep_opt.field_instance.FieldInstance`)
and a sigma box. Its bound is ``bnb``'s McCormick bound (after bound tightening) on the
instance whose step boxes are the bounding boxes of the allowed candidates: that set holds
every choice of the node, so the bound is valid for each of them. Once every step has one
candidate the node is an ordinary ``bnb`` node (McCormick and Lagrangian bounds, sigma
branching). Branching takes the stones first: the earliest step with more than one
candidate is split into one child per candidate (in the order of the candidates' distance
to the relaxed touchdown); then sigma, as ``bnb`` does. Every node also gives an
incumbent: the fixed-sigma QP at the relaxed timing, on the candidates nearest to the
relaxed touchdowns. Nodes whose boxes admit no step the legs can take are dropped
(:meth:`FieldInstance.compatible`).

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

import numpy as np

from footstep_opt.field_instance import FieldInstance
from footstep_opt.instance import ProblemInstance
from footstep_opt.solvers.base import RawResult, Solution
from footstep_opt.solvers.bnb import IPOPT_POLISH_S, BranchAndBound

TIMINGS = ("free", "first", "fixed")

MAX_IPOPT_POLISH = 3
"""IPOPT polishes of improved incumbents per solve (each on its own choice of stones)."""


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
        sol.solve_ms = (time.perf_counter() - t0) * 1e3
        return sol

    # -- the search ---------------------------------------------------------------------
    def _search(self, finst, warm_start, warm_choice, t0):
        b = self.bnb
        N = finst.horizon
        deadline = t0 + b.time_limit
        search_end = deadline - min(0.25 * b.time_limit, 0.03)
        base = finst.base
        lo0 = np.asarray(base.sigma_min_k, float).copy()
        hi0 = np.asarray(base.sigma_max_k, float).copy()
        pack = b.form.params.pack
        V = b.form.vars
        cache: dict[tuple, tuple[ProblemInstance, np.ndarray]] = {}

        def leaf(choice: tuple) -> tuple[ProblemInstance, np.ndarray]:
            hit = cache.get(choice)
            if hit is None:
                inst = finst.assign(choice)
                hit = cache[choice] = (inst, pack(inst))
            return hit

        # incumbent: cost, x, multipliers, choice
        inc: list = [math.inf, None, None, None]
        polishes = [0]
        ipopt_done: set[tuple] = set()

        def offer(cand, choice, polish=True):
            if cand is None or cand[0] >= inc[0]:
                return
            gain = inc[0] - cand[0]
            inst_c, p_c = leaf(choice)
            inc[0], inc[1], inc[3] = cand[0], cand[1], choice
            inc[2] = cand[2] if len(cand) > 2 else b._lam_at(p_c, cand[1])
            if (
                polish
                and b.polish
                and polishes[0] < 8
                and gain > b._tol(inc[0])
                and time.perf_counter() < deadline
            ):
                polishes[0] += 1
                offer(b._sqp(inst_c, p_c, inc[1]), choice, polish=False)
                # The SQP can stall short of the local optimum (seen with soft bounds, 1 %
                # above it); IPOPT from the incumbent ends on it, once per choice.
                if (
                    choice not in ipopt_done
                    and len(ipopt_done) < MAX_IPOPT_POLISH
                    and deadline - time.perf_counter() > IPOPT_POLISH_S
                ):
                    ipopt_done.add(choice)
                    offer(b._ipopt(inst_c, inc[1]), choice, polish=False)

        def best():
            return inc

        p_base = pack(finst.relaxed([range(n) for n in finst.counts]))
        b._prepare(base, p_base)
        b._scale = float(p_base[b.form.params.slices()["scale"]][0])
        b._count = b._failed = 0

        def try_choice(choice, sigma):
            choice = tuple(int(j) for j in choice)
            if not finst.compatible([[j] for j in choice]):
                return
            inst_c, p_c = leaf(choice)
            offer(b._upper(inst_c, p_c, np.clip(sigma, lo0, hi0)), choice)

        # Incumbents before the root: the previous plan's stones at its timing, and the
        # nearest candidates (index 0) at the desired timing.
        s_warm = (
            warm_start[V.sigma]
            if warm_start is not None and np.all(np.isfinite(warm_start))
            else np.asarray(base.sigma_des, float)
        )
        if warm_choice is not None and len(warm_choice) == N:
            ok = all(0 <= int(j) < n for j, n in zip(warm_choice, finst.counts, strict=True))
            if ok:
                try_choice(warm_choice, s_warm)
        try_choice([0] * N, s_warm)

        def node(masks, lo, hi, parent_lb):
            """``(lb, masks, lo, hi, kind, k, split)`` or None (pruned)."""
            if not finst.compatible(masks):
                return None
            if all(len(m) == 1 for m in masks):
                choice = tuple(m[0] for m in masks)
                inst_c, p_c = leaf(choice)
                got = b._node(inst_c, p_c, lo, hi, parent_lb, lambda c: offer(c, choice), best)
                if got is None:
                    return None
                lb, lo2, hi2, k, s = got
                return lb, masks, lo2, hi2, "sigma", k, s
            inst_r = finst.relaxed(masks)
            p_r = pack(inst_r)
            st, mc_lb, xr, _w, box = b._relax(inst_r, p_r, lo, hi, inc[0])
            b._count += 1
            if st == "infeasible":
                return None
            k_split = next(k for k, m in enumerate(masks) if len(m) > 1)
            if st != "optimal":
                b._failed += 1
                return parent_lb, masks, lo, hi, "stone", k_split, None
            lo2 = np.maximum(lo, box[0][b._sig])
            hi2 = np.minimum(hi, box[1][b._sig])
            td = np.cumsum(xr[V.u], axis=0)
            choice = tuple(finst.nearest(k, m, td[k]) for k, m in enumerate(masks))
            sig = np.clip(xr[b._sig], lo2, hi2)
            try_choice(choice, sig)
            order = sorted(
                masks[k_split],
                key=lambda j: _box_dist(finst, k_split, j, td[k_split]),
            )
            return max(parent_lb, mc_lb), masks, lo2, hi2, "stone", k_split, tuple(order)

        masks0 = tuple(tuple(range(n)) for n in finst.counts)
        heap: list = []
        counter = 0
        root = node(masks0, lo0, hi0, -math.inf)
        if root is not None:
            heap.append((root[0], counter, root))
        pruned_lb = math.inf
        while heap:
            if inc[1] is not None and inc[0] - heap[0][0] <= b._tol(inc[0]):
                break
            if b._count >= b.max_nodes or time.perf_counter() > search_end:
                break
            _, _, (nlb, masks, lo, hi, kind, k, s) = heapq.heappop(heap)
            children = []
            if kind == "stone":
                for j in s if s is not None else masks[k]:
                    m2 = list(masks)
                    m2[k] = (j,)
                    children.append((tuple(m2), lo, hi))
            else:
                for side in (0, 1):
                    clo, chi = lo.copy(), hi.copy()
                    if side == 0:
                        chi[k] = s
                    else:
                        clo[k] = s
                    children.append((masks, clo, chi))
            for m2, clo, chi in children:
                child = node(m2, clo, chi, nlb)
                if child is None:
                    continue
                if inc[1] is not None and inc[0] - child[0] <= b._tol(inc[0]):
                    pruned_lb = min(pruned_lb, child[0])
                    continue
                counter += 1
                heapq.heappush(heap, (child[0], counter, child))
        nodes = b._count
        limit = "node_limit" if nodes >= b.max_nodes else "time_limit"
        if inc[1] is None:
            info = {"nodes": nodes}
            if heap:
                return RawResult(limit, iterations=nodes, info=info), None
            if b._failed == 0:
                return RawResult("infeasible", iterations=nodes, info=info), None
            info["error"] = f"the relaxation QP failed at {b._failed} of {nodes} nodes"
            return RawResult("failed", iterations=nodes, info=info), None
        choice = inc[3]
        if b.polish and deadline - time.perf_counter() > 0.002:
            inst_c, p_c = leaf(choice)
            offer(b._sqp(inst_c, p_c, inc[1]), choice, polish=False)
        lower = min(pruned_lb, heap[0][0] if heap else math.inf, inc[0])
        raw = b._result(inc[0], inc[1], lower, nodes, t0, limit, failed=b._failed)
        return raw, inc[3]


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
