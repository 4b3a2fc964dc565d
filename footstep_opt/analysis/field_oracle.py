"""Full-preview oracle for stone fields: can ANY step sequence cross a field, and on which stones?

For a :class:`~footstep_opt.stone_field.FieldCourse` this module answers, from exactly the
ROM loop's standing start (:meth:`ROMSimulator.initial_state`, its DCM from
:func:`footstep_opt.analysis.viability.initial_dcm`), whether some sequence of footholds
(a region per step: a stone, the start strip or the exit strip) and step durations walks
the field's ``n_steps`` course steps under the ROM's failure rules:

* every step's initial DCM inside the bounds (24)-(26) of its swing side widened by
  ``ROMOptions.viability_factor`` (3), and the DCM after the last touchdown too (the ROM's
  exit check);
* every touchdown after the approach on a stone or a strip (the regions'
  boxes; :meth:`FieldCourse.landing`);
* the goal: the last two touchdowns beyond ``goal_x`` (on the exit strip:
  :meth:`FieldCourse.goal_failure`);
* every ``T`` in ``[T_min, T_max]`` (the first step's too: it starts from standing).

Two rules go beyond the ROM loop's, as every planner's do:

* every step is one the legs can take: forward ``u_x`` in
  :data:`~footstep_opt.terrain.REACH_L`, lateral ``side * u_y`` in
  ``[MIN_LATERAL, MAX_LATERAL]`` (the paper's limits (21)-(23);
  :func:`footstep_opt.field_instance.step_possible` at the level of boxes);
* the approach steps land on the start strip (the ROM does not check them; the start strip
  is the ground that holds them).

Search
------
A depth-first search over the region of each step after the approach. A node is a prefix:
the approach on the start strip, then one region per step. Its children are the regions a
step can reach from the prefix's last foothold (forward/backward propagation of the
footholds' boxes through the reach limits; an empty box is a proof), that can still reach
the goal within the course's steps (a shortest path over the regions' graph of
:func:`step_possible`, an over-approximation: a proof when even it is too long), ordered by
the distance of their reachable part to the gait's target of that step
(``course.targets``): the field gait first, then its neighbours.

Each prefix is checked by the viability NLP of that prefix (:mod:`viability`'s machinery:
the boxes of its regions, the leg-reach rows on the steps, the last DCM inside the widened
bounds of the next step, which any continuation must meet):

1. the parent's verified plan extended by one step, the new step's ``sigma`` and touchdown
   chosen in closed form (the step's constraints are linear in the touchdown for a fixed
   ``sigma``, so the feasible ``sigma`` form an interval), then the independent check;
2. else interval propagation (a proof when an interval empties), IPOPT warm-started from
   the parent's plan, the McCormick LP with a Farkas certificate, IPOPT from the nominal
   starts, a small branch and bound on the durations
   (:func:`footstep_opt.analysis.recovery._branch_and_bound`).

A prefix shown infeasible (a certificate: reach, steps, interval, relaxation, branch and
bound) prunes its subtree. A prefix neither shown feasible nor proven infeasible is not
extended, and it makes a negative verdict uncertified. A prefix of the course's ``n_steps``
steps whose last two touchdowns lie on the exit strip is a crossing.

Verdicts
--------
``crossable``: a verified plan (its region ids, durations, touchdowns, DCMs; ``certified``).
``not crossable``: every branch was proven infeasible (``certified``).
``unknown``: the budget (wall time, nodes) ran out, or some branch is uncertified.

The field oracle differs from :func:`~footstep_opt.analysis.viability.viability_for_course`
(a course of one stone per step) in the final DCM (widened bounds here, as the ROM checks;
the strict bounds there) and in the leg reach (checked here, not there).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from footstep_opt.alip import ALIPParams, nominal_dcm_x, nominal_dcm_y
from footstep_opt.analysis.viability import (
    _intervals,
    _Plan,
    _Problem,
    _relaxation_infeasible,
    _solve_nlp,
    _verify,
    _z_box,
    initial_dcm,
    push_offsets,
    write_result_rows,
)
from footstep_opt.field_instance import MAX_LATERAL, step_possible
from footstep_opt.stone_field import FieldCourse
from footstep_opt.terrain import MIN_LATERAL, REACH_L

CROSSABLE = "crossable"
NOT_CROSSABLE = "not crossable"
UNKNOWN = "unknown"

DEFAULT_BUDGET_S = 60.0
"""Wall-time budget of one field's search, s."""

DEFAULT_MAX_NODES = 20000
"""Prefixes examined at most per field."""

BNB_BOXES = 24
"""Boxes of the branch and bound on the durations tried on a prefix nothing else decided."""

GOAL_MARGIN = 1e-6
"""The exit strip of the search begins this far beyond ``goal_x``, m: the ROM's goal test
(``x >= goal_x``) has no tolerance, so a plan's touchdown is kept off that edge."""

SIGMA_GRID = 25
"""Durations tried by the closed-form extension of a parent's plan by one step."""

FIELD_COLUMNS: tuple[str, ...] = (
    "seed",
    "viable",
    "rmse_m",
    "verdict",
    "certified",
    "status",
    "steps",
    "stones",
    "T",
    "solve_s",
    "nodes",
    "nlp_solves",
    "uncertified",
)
"""Columns of a field's ``viability.csv``: the contract ``seed, viable, rmse_m`` first
(``viable``: crossable), then the field oracle's (docs/outputs.md)."""


# ---------------------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------------------


@dataclass
class FieldViability:
    """Verdict of the field oracle for one field.

    Attributes
    ----------
    verdict : str
        :data:`CROSSABLE`, :data:`NOT_CROSSABLE` or :data:`UNKNOWN`.
    certified : bool
        The verdict is proven (a verified plan, or every branch certified infeasible).
    status : str
        How the verdict was reached (``"plan verified"``, ``"every branch certified
        infeasible"``, ``"budget: ..."``, ``"uncertified branches: K"``).
    regions : list[int]
        Region id of every course step of the plan (approach included: 0 is the start
        strip, 1..n the stones, n + 1 the exit strip); empty when not crossable.
    steps : int
        Steps after the approach up to the second touchdown beyond ``goal_x`` (0 when no
        plan).
    T : (n_steps,) array
        Step durations of the plan, s.
    touchdowns : (n_steps, 2) array
        World touchdowns of the plan, m.
    z : (n_steps + 1, 2) array
        Initial DCMs of the plan's steps (contact frames), then the final DCM, m.
    rmse_m : float
        RMSE of the plan's touchdowns on field stones to those stones' centres, m (NaN
        without a plan or without a step on a field stone).
    solve_s : float
        Wall time of the search, s.
    nodes : int
        Prefixes examined.
    nlp_solves : int
        IPOPT solves run.
    pruned : dict[str, int]
        Prefixes proven infeasible, by proof (``reach``, ``steps``, ``interval``,
        ``relaxation``, ``bnb``).
    uncertified : int
        Prefixes neither shown feasible nor proven infeasible (not extended).
    """

    verdict: str
    certified: bool
    status: str
    regions: list[int] = field(default_factory=list)
    steps: int = 0
    T: np.ndarray = field(default_factory=lambda: np.zeros(0))
    touchdowns: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    z: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    rmse_m: float = math.nan
    solve_s: float = 0.0
    nodes: int = 0
    nlp_solves: int = 0
    pruned: dict[str, int] = field(default_factory=dict)
    uncertified: int = 0
    approach_steps: int = 0
    seed: int | None = None
    name: str = ""

    @property
    def viable(self) -> bool:
        """Crossable (the ``viable`` column of ``viability.csv``)."""
        return self.verdict == CROSSABLE

    @property
    def stones(self) -> list[int]:
        """Region ids of the steps after the approach up to the goal."""
        a = self.approach_steps
        return self.regions[a : a + self.steps]

    def csv_row(self) -> list[object]:
        """The ``viability.csv`` row (:data:`FIELD_COLUMNS`)."""
        a = self.approach_steps
        return [
            "" if self.seed is None else int(self.seed),
            int(self.viable),
            _fmt(self.rmse_m),
            self.verdict,
            int(self.certified),
            self.status,
            self.steps,
            " ".join(str(i) for i in self.stones),
            " ".join(f"{t:.4f}" for t in self.T[a : a + self.steps]),
            f"{self.solve_s:.3f}",
            self.nodes,
            self.nlp_solves,
            self.uncertified,
        ]

    def to_dict(self) -> dict[str, object]:
        """The JSON record of one field (``viability.json``'s ``fields``)."""
        return {
            "seed": self.seed,
            "name": self.name,
            "verdict": self.verdict,
            "certified": self.certified,
            "status": self.status,
            "steps": self.steps,
            "stones": self.stones,
            "regions": list(self.regions),
            "T": [float(t) for t in self.T],
            "touchdowns": [[float(a), float(b)] for a, b in self.touchdowns],
            "rmse_m": None if not math.isfinite(self.rmse_m) else self.rmse_m,
            "solve_s": self.solve_s,
            "nodes": self.nodes,
            "nlp_solves": self.nlp_solves,
            "pruned": dict(self.pruned),
            "uncertified": self.uncertified,
        }


# ---------------------------------------------------------------------------------------
# Search
# ---------------------------------------------------------------------------------------


@dataclass
class _Node:
    regions: tuple[int, ...]
    plan: _Plan
    fwd: np.ndarray  # (2, 2) forward-propagated box of the last foothold: [lo, hi]


class _Search:
    """The depth-first search of one field (module docstring)."""

    def __init__(
        self,
        course: FieldCourse,
        params: ALIPParams,
        factor: float,
        budget_s: float,
        max_nodes: int,
    ):
        self.course, self.params, self.factor = course, params, factor
        self.t_end = time.perf_counter() + budget_s
        self.max_nodes = max_nodes
        self.N = course.n_steps
        self.A = course.approach_steps
        self.sides = np.array([course.swing_side(i) for i in range(self.N + 1)])
        reg = course.regions
        self.ids = [s.id for s in reg]
        if self.ids != list(range(len(reg))):
            raise ValueError("a field's regions must have the ids 0..n+1 in order")
        self.lo = np.array([s.lower for s in reg], dtype=float)
        self.hi = np.array([s.upper for s in reg], dtype=float)
        self.start_id, self.exit_id = 0, len(reg) - 1
        self.lo[self.exit_id, 0] += GOAL_MARGIN
        self.is_stone = np.array([0 < i < self.exit_id for i in self.ids])
        self.centers = np.array([s.center for s in reg], dtype=float)
        # step bounds per swing side: u_x in REACH_L, side * u_y in [MIN_LATERAL, MAX_LATERAL]
        self.ubox = {
            s: (
                np.array([REACH_L[0], MIN_LATERAL if s > 0 else -MAX_LATERAL]),
                np.array([REACH_L[1], MAX_LATERAL if s > 0 else -MIN_LATERAL]),
            )
            for s in (1, -1)
        }
        self.zbox = {s: _z_box(params, s, factor) for s in (1, -1)}
        self.z0 = initial_dcm(course, params)
        self.p0 = np.asarray(course.initial_stance, dtype=float)
        self.push = push_offsets(course, params) if course.pushes else None
        if self.push is not None and not np.any(self.push):
            self.push = None
        self.goal_steps = self._goal_distances()
        self.nodes = 0
        self.nlp_solves = 0
        self.pruned: dict[str, int] = {}
        self.uncertified = 0
        self.out_of_budget = ""
        self.proofs: list[tuple[tuple[int, ...], str]] | None = None  # set to a list: kept

    # ---- region graph -----------------------------------------------------------------

    def _goal_distances(self) -> dict[tuple[int, int], int]:
        """``D[(r, s)]``: the fewest further touchdowns that end with two on the exit strip,
        from a last touchdown on region r with the next swing side s, over the graph of
        :func:`step_possible` between whole regions (an over-approximation)."""
        R = len(self.ids)
        inf = 10**6
        succ = {
            (r, s): [
                q for q in range(R)
                if step_possible(self.lo[r], self.hi[r], self.lo[q], self.hi[q], float(s))
            ]
            for r in range(R) for s in (1, -1)
        }  # fmt: skip
        D = {(r, s): inf for r in range(R) for s in (1, -1)}
        for s in (1, -1):
            if self.exit_id in succ[(self.exit_id, s)]:
                D[(self.exit_id, s)] = 1
        for _ in range(R * 2 + 2):
            changed = False
            for (r, s), v in D.items():
                if r == self.exit_id:
                    continue
                best = min((D[(q, -s)] for q in succ[(r, s)]), default=inf)
                if best + 1 < v:
                    D[(r, s)] = best + 1
                    changed = True
            if not changed:
                break
        return D

    def _remaining_ok(self, regions: Sequence[int]) -> bool:
        """Whether the goal is still reachable within the course's steps (a necessary
        condition, :meth:`_goal_distances`)."""
        m = len(regions)
        ex = self.exit_id
        if m >= 2 and regions[-1] == ex and regions[-2] == ex:
            need = 0
        else:
            need = self.goal_steps[(regions[-1], int(self.sides[m]))]
        return m + need <= self.N

    # ---- boxes ------------------------------------------------------------------------

    def _step_box(self, prev: np.ndarray, i: int) -> np.ndarray:
        """The box a touchdown of step ``i`` can reach from the box ``prev`` (2, 2)."""
        ul, uh = self.ubox[int(self.sides[i])]
        return np.array([prev[0] + ul, prev[1] + uh])

    def _boxes(self, regions: Sequence[int]) -> np.ndarray | None:
        """(m, 2, 2) boxes of the footholds of a prefix: each region cut to what the legs
        reach from the previous foothold and to what reaches the next (one forward and one
        backward pass; exact per axis for this chain), or None when one empties."""
        m = len(regions)
        B = np.empty((m, 2, 2))
        prev = np.array([self.p0, self.p0])
        for i, r in enumerate(regions):
            reach = self._step_box(prev, i)
            lo = np.maximum(self.lo[r], reach[0])
            hi = np.minimum(self.hi[r], reach[1])
            if np.any(lo > hi):
                return None
            B[i] = lo, hi
            prev = B[i]
        for i in range(m - 2, -1, -1):
            ul, uh = self.ubox[int(self.sides[i + 1])]
            B[i, 0] = np.maximum(B[i, 0], B[i + 1, 0] - uh)
            B[i, 1] = np.minimum(B[i, 1], B[i + 1, 1] - ul)
            if np.any(B[i, 0] > B[i, 1]):
                return None
        return B

    def _problem(self, regions: Sequence[int], B: np.ndarray) -> _Problem:
        """The viability NLP's numbers of a prefix with foothold boxes ``B``."""
        p = self.params
        m = len(regions)
        centers = 0.5 * (B[:, 0] + B[:, 1])
        half = 0.5 * (B[:, 1] - B[:, 0])
        weight = np.array([1.0 if self.is_stone[r] else 0.0 for r in regions])
        zlo = np.empty((m + 1, 2))
        zhi = np.empty((m + 1, 2))
        for i in range(m + 1):
            zlo[i], zhi[i] = self.zbox[int(self.sides[i])]
        ulo = np.array([self.ubox[int(self.sides[i])][0] for i in range(m)])
        uhi = np.array([self.ubox[int(self.sides[i])][1] for i in range(m)])
        smin = np.full(m, p.sigma_min)
        smax = np.full(m, p.sigma_max)
        prob = _Problem(
            n=m, z0=self.z0, p0=self.p0, centers=centers, half=half, weight=weight,
            zlo=zlo, zhi=zhi, smin=smin, smax=smax, guesses=[],
            push=None if self.push is None else self.push[:m], ulo=ulo, uhi=uhi,
        )  # fmt: skip
        prob.guesses = self._guesses(prob)
        return prob

    def _guesses(self, prob: _Problem) -> list[np.ndarray]:
        """Nominal starts: the gait's targets cut to the boxes, ``T`` at T_des, T_min,
        T_max, the DCMs of the nominal gait (6), (7) between those touchdowns."""
        p, m, w = self.params, prob.n, self.course.step_width
        tg = np.array([self.course.targets[i].center for i in range(m)], dtype=float)
        pg = np.clip(tg, prob.centers - prob.half, prob.centers + prob.half)
        nxt = np.vstack([pg[1:], pg[-1:] + [self.course.gait_length, 0.0]])
        out = []
        for T in (p.T_des, p.T_min, p.T_max):
            s = float(p.sigma(T))
            zg = np.empty((m, 2))
            for i in range(m):
                side = int(self.sides[i + 1])
                L = float(nxt[i, 0] - pg[i, 0])
                W = float(nxt[i, 1] - pg[i, 1]) - side * w if i < m - 1 else 0.0
                zg[i] = [nominal_dcm_x(L, s), nominal_dcm_y(side, W, s, w)]
            zg = np.clip(zg, prob.zlo[1:], prob.zhi[1:])
            out.append(np.concatenate([np.full(m, s), (pg - prob.centers).ravel(), zg.ravel()]))
        return out

    # ---- one prefix -------------------------------------------------------------------

    def _extend(self, parent: _Plan, prob: _Problem) -> _Plan | None:
        """The parent's plan with one more step in closed form, verified, or None.

        For a fixed ``sigma`` the new touchdown ``p`` must lie in its box, in the legs'
        reach of the stance ``q`` and make ``z' = sigma (z + e) - (p - q)`` land in the next
        bounds: per axis an interval of ``p``, non-empty for ``sigma`` in an interval.
        Among :data:`SIGMA_GRID` durations of that interval the one whose ``z'`` is closest
        to the nominal gait's initial DCM is kept (then ``p`` closest to the box centre).
        """
        assert parent.sigma is not None and parent.z is not None and parent.p is not None
        m = prob.n
        k = m - 1
        q = parent.p[-1] if k > 0 else self.p0
        z = parent.z[-1] + (0.0 if prob.push is None else prob.push[k])
        blo = np.maximum(prob.centers[k] - prob.half[k], q + prob.ulo[k])
        bhi = np.minimum(prob.centers[k] + prob.half[k], q + prob.uhi[k])
        if np.any(blo > bhi):
            return None
        zlo, zhi = prob.zlo[m], prob.zhi[m]
        # need: sigma z - zhi <= p - q <= sigma z - zlo  and  blo <= p <= bhi
        s_lo, s_hi = prob.smin[k], prob.smax[k]
        for a in range(2):
            # sigma z[a] >= blo - q + zlo  and  sigma z[a] <= bhi - q + zhi
            lo_v, hi_v = blo[a] - q[a] + zlo[a], bhi[a] - q[a] + zhi[a]
            if abs(z[a]) < 1e-12:
                if lo_v > 0 or hi_v < 0:
                    return None
                continue
            a1, a2 = lo_v / z[a], hi_v / z[a]
            if z[a] < 0:
                a1, a2 = a2, a1
            s_lo, s_hi = max(s_lo, a1), min(s_hi, a2)
        if s_lo > s_hi:
            return None
        side = int(self.sides[m])
        s_des = self.params.sigma_des
        w = self.course.step_width
        zstar = np.array(
            [nominal_dcm_x(self.course.gait_length, s_des), nominal_dcm_y(side, 0.0, s_des, w)]
        )
        zstar = np.clip(zstar, zlo, zhi)
        best = None
        for s in np.linspace(s_lo, s_hi, SIGMA_GRID) if s_hi > s_lo else [s_lo]:
            plo = np.maximum(blo, q + s * z - zhi)
            phi = np.minimum(bhi, q + s * z - zlo)
            if np.any(plo > phi + 1e-12):
                continue
            pt = np.clip(q + s * z - zstar, plo, phi)
            pt = np.clip(pt, np.minimum(plo, phi), np.maximum(plo, phi))
            zn = s * z - (pt - q)
            cost = float(np.sum((zn - zstar) ** 2))
            if best is None or cost < best[0] - 1e-15:
                best = (cost, s, pt, zn)
        if best is None:
            return None
        _, s, pt, zn = best
        sigma = np.append(parent.sigma, s)
        zz = np.vstack([parent.z, zn])
        pp = np.vstack([parent.p, pt]) if k > 0 else pt[None]
        x = np.concatenate([sigma, (pp - prob.centers).ravel(), zz[1:].ravel()])
        plan = _verify(prob, x)
        return plan if plan.ok else None

    def _warm(self, parent: _Plan | None, prob: _Problem) -> list[np.ndarray]:
        """A start from the parent's plan and one nominal step."""
        if parent is None or parent.sigma is None:
            return []
        m = prob.n
        k = m - 1
        q = parent.p[-1] if k > 0 else self.p0
        side = int(self.sides[k])
        step = np.array([self.course.gait_length, side * self.course.step_width])
        pt = np.clip(q + step, prob.centers[k] - prob.half[k], prob.centers[k] + prob.half[k])
        s = self.params.sigma_des
        zn = np.clip(s * parent.z[-1] - (pt - q), prob.zlo[m], prob.zhi[m])
        pp = np.vstack([parent.p, pt]) if k > 0 else pt[None]
        sigma = np.append(parent.sigma, s)
        zz = np.vstack([parent.z[1:], zn])
        return [np.concatenate([sigma, (pp - prob.centers).ravel(), zz.ravel()])]

    def evaluate(self, regions: tuple[int, ...], parent: _Plan | None) -> tuple[str, _Plan | None]:
        """``("feasible", plan)``, ``("pruned:<proof>", None)`` or ``("uncertified", None)``."""
        B = self._boxes(regions)
        if B is None:
            return "pruned:reach", None
        prob = self._problem(regions, B)
        if parent is not None:
            plan = self._extend(parent, prob)
            if plan is not None:
                return "feasible", plan
        certify = prob.push is None
        iv = _intervals(prob) if certify else None
        if certify and iv is None:
            return "pruned:interval", None
        warm = self._warm(parent, prob)
        saved = prob.guesses
        if warm:
            plan, runs = _solve_nlp(replace(prob, guesses=[]), self.params, warm, first_only=True)
            self.nlp_solves += runs
            if plan.ok:
                return "feasible", plan
        if certify and _relaxation_infeasible(prob, *iv):
            return "pruned:relaxation", None
        plan, runs = _solve_nlp(replace(prob, guesses=saved), self.params, first_only=True)
        self.nlp_solves += runs
        if plan.ok:
            return "feasible", plan
        if certify:
            from footstep_opt.analysis.recovery import _branch_and_bound

            if _branch_and_bound(prob, BNB_BOXES, "first"):
                return "pruned:bnb", None
        return "uncertified", None

    # ---- the tree ---------------------------------------------------------------------

    def _children(self, node: _Node) -> list[int]:
        """Regions the next step can take, nearest to the gait's target first."""
        i = len(node.regions)
        reach = self._step_box(node.fwd, i)
        tgt = np.asarray(self.course.targets[i].center, dtype=float)
        out = []
        for r in self.ids:
            lo = np.maximum(self.lo[r], reach[0])
            hi = np.minimum(self.hi[r], reach[1])
            if np.any(lo > hi):
                self._prune("reach")
                continue
            if not self._remaining_ok((*node.regions, r)):
                self._prune("steps")
                continue
            d = float(np.hypot(*(np.clip(tgt, lo, hi) - tgt)))
            out.append((d, r))
        out.sort()
        return [r for _, r in out]

    def _prune(self, why: str) -> None:
        self.pruned[why] = self.pruned.get(why, 0) + 1

    def _fwd(self, prev: np.ndarray, i: int, r: int) -> np.ndarray:
        reach = self._step_box(prev, i)
        return np.array([np.maximum(self.lo[r], reach[0]), np.minimum(self.hi[r], reach[1])])

    def run(self) -> _Node | None:
        """The first crossing found (a full-length node), or None."""
        root_regions = (self.start_id,) * self.A
        if not root_regions:
            root = _Node((), _Plan(True, 0.0, np.zeros(0), self.z0[None], np.zeros((0, 2))),
                         np.array([self.p0, self.p0]))  # fmt: skip
        else:
            self.nodes += 1
            status, plan = self.evaluate(root_regions, None)
            if status != "feasible":
                self._record(status)
                return None
            fwd = np.array([self.p0, self.p0])
            for i, r in enumerate(root_regions):
                fwd = self._fwd(fwd, i, r)
            root = _Node(root_regions, plan, fwd)
        stack: list[_Node | tuple[_Node, int]] = [root]
        while stack:
            item = stack.pop()
            if isinstance(item, _Node):
                node = item
                if len(node.regions) == self.N:
                    return node  # full length; _remaining_ok made its last two exits
                for r in reversed(self._children(node)):
                    stack.append((node, r))
                continue
            node, r = item
            if time.perf_counter() > self.t_end:
                self.out_of_budget = "wall time"
                return None
            if self.nodes >= self.max_nodes:
                self.out_of_budget = "nodes"
                return None
            self.nodes += 1
            regions = (*node.regions, r)
            status, plan = self.evaluate(regions, node.plan)
            if status != "feasible":
                self._record(status)
                if self.proofs is not None:
                    self.proofs.append((regions, status))
                continue
            stack.append(_Node(regions, plan, self._fwd(node.fwd, len(node.regions), r)))
        return None

    def _record(self, status: str) -> None:
        if status.startswith("pruned:"):
            self._prune(status.split(":", 1)[1])
        else:
            self.uncertified += 1


# ---------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------


def field_viability(
    course: FieldCourse,
    params: ALIPParams | None = None,
    viability_factor: float | None = None,
    budget_s: float = DEFAULT_BUDGET_S,
    max_nodes: int = DEFAULT_MAX_NODES,
) -> FieldViability:
    """Can the field be crossed from the ROM's standing start, and on which stones?

    Parameters
    ----------
    course : FieldCourse
        The stone field (:mod:`footstep_opt.stone_field`).
    params : ALIPParams, optional
        Model parameters (default :class:`~footstep_opt.alip.ALIPParams`).
    viability_factor : float, optional
        Widening of the bounds (24)-(26) (default ``ROMOptions().viability_factor``, the
        ROM failure rule).
    budget_s : float
        Wall-time budget of the search, s (> 0).
    max_nodes : int
        Prefixes examined at most (>= 1).

    Returns
    -------
    FieldViability

    Raises
    ------
    TypeError
        ``course`` is not a :class:`FieldCourse` (a course of one stone per step has
        :func:`~footstep_opt.analysis.viability.viability_for_course`).
    ValueError
        A non-positive or non-finite budget, a bad ``max_nodes`` or ``viability_factor``.
    """
    if not isinstance(course, FieldCourse):
        raise TypeError(
            f"field_viability: needs a stone field (FieldCourse), got {type(course).__name__}"
            " (a course of one stone per step: viability_for_course)"
        )
    if isinstance(budget_s, bool) or not isinstance(budget_s, int | float):
        raise ValueError(f"budget_s: must be a number of seconds, got {budget_s!r}")
    if not (math.isfinite(budget_s) and budget_s > 0):
        raise ValueError(f"budget_s: must be a positive number of seconds, got {budget_s!r}")
    if isinstance(max_nodes, bool) or not isinstance(max_nodes, int) or max_nodes < 1:
        raise ValueError(f"max_nodes: must be a positive integer, got {max_nodes!r}")
    if course.start_strip is None or course.exit_strip is None:
        raise ValueError("field_viability: the field has no start or exit strip")
    t0 = time.perf_counter()
    params = params or ALIPParams()
    if viability_factor is None:
        from footstep_opt.rom.simulator import ROMOptions

        viability_factor = ROMOptions().viability_factor
    if not (math.isfinite(viability_factor) and viability_factor > 0):
        raise ValueError(f"viability_factor: must be positive, got {viability_factor!r}")
    search = _Search(course, params, float(viability_factor), float(budget_s), max_nodes)
    found = search.run()
    common = dict(
        solve_s=time.perf_counter() - t0,
        nodes=search.nodes,
        nlp_solves=search.nlp_solves,
        pruned=dict(search.pruned),
        uncertified=search.uncertified,
        approach_steps=course.approach_steps,
        seed=course.seed,
        name=course.name,
    )
    if found is not None:
        plan = found.plan
        regions = list(found.regions)
        return FieldViability(
            verdict=CROSSABLE,
            certified=True,
            status="plan verified",
            regions=regions,
            steps=_goal_step(regions, search.exit_id) + 1 - course.approach_steps,
            T=np.log(plan.sigma) / params.lam,
            touchdowns=plan.p.copy(),
            z=plan.z.copy(),
            rmse_m=_stone_rmse(plan.p, regions, search),
            **common,
        )
    if search.out_of_budget:
        lim = f"{budget_s:g} s" if search.out_of_budget == "wall time" else f"{max_nodes} nodes"
        return FieldViability(UNKNOWN, False, f"budget: {lim} spent", **common)
    if search.uncertified:
        return FieldViability(
            UNKNOWN, False, f"uncertified branches: {search.uncertified}", **common
        )
    return FieldViability(NOT_CROSSABLE, True, "every branch certified infeasible", **common)


def _goal_step(regions: Sequence[int], exit_id: int) -> int:
    """The first course step whose touchdown and the previous are on the exit strip."""
    for i in range(1, len(regions)):
        if regions[i] == exit_id and regions[i - 1] == exit_id:
            return i
    raise AssertionError("a crossing ends with two touchdowns on the exit strip")


def _stone_rmse(p: np.ndarray, regions: Sequence[int], search: _Search) -> float:
    idx = [i for i, r in enumerate(regions) if search.is_stone[r]]
    if not idx:
        return math.nan
    d = p[idx] - search.centers[[regions[i] for i in idx]]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


# ---------------------------------------------------------------------------------------
# Seeds and files
# ---------------------------------------------------------------------------------------


def _one(job: tuple[str, int, float]) -> FieldViability:
    from footstep_opt.terrain import make_course

    profile, seed, budget = job
    res = field_viability(make_course(profile, seed=seed), budget_s=budget)
    res.seed = int(seed)
    return res


def run_field_viability(
    profile: str,
    seeds: Iterable[int],
    out_dir: str | Path,
    workers: int = 1,
    budget_s: float = DEFAULT_BUDGET_S,
    progress: bool = True,
) -> list[FieldViability]:
    """Field-oracle verdict for every seed of a field profile (``field`` or a field TOML
    file); writes ``out_dir/viability.csv`` (:data:`FIELD_COLUMNS`) and
    ``out_dir/viability.json``. ``workers > 1``: a :mod:`multiprocessing` pool."""
    from footstep_opt.terrain import make_course

    seeds = [int(s) for s in seeds]
    first = make_course(str(profile), seed=seeds[0] if seeds else 0)
    if not isinstance(first, FieldCourse):
        raise TypeError(f"profile {profile!r}: not a stone field")
    if not (math.isfinite(budget_s) and budget_s > 0):
        raise ValueError(f"budget_s: must be a positive number of seconds, got {budget_s!r}")
    jobs = [(str(profile), s, float(budget_s)) for s in seeds]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f"field oracle {profile}", file=sys.stderr, unit="seed")
    results: list[FieldViability] = []
    t0 = time.perf_counter()
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(workers) as pool:
            for r in pool.imap(_one, jobs, chunksize=1):
                results.append(r)
                if bar is not None:
                    bar.update(1)
    else:
        for job in jobs:
            results.append(_one(job))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    write_field_csv(results, Path(out_dir) / "viability.csv")
    write_field_json(str(profile), results, Path(out_dir) / "viability.json", budget_s, wall)
    return results


def write_field_csv(results: Sequence[FieldViability], path: str | Path) -> Path:
    """Write a field's ``viability.csv`` (:data:`FIELD_COLUMNS`)."""
    return write_result_rows(FIELD_COLUMNS, results, path)


def write_field_json(
    profile: str,
    results: Sequence[FieldViability],
    path: str | Path,
    budget_s: float = DEFAULT_BUDGET_S,
    wall_s: float | None = None,
) -> Path:
    """Write a field's ``viability.json``: the profile, ``kind = "field"``, the seeds, the
    counts (``crossable`` = ``viable``, ``not_crossable``, ``unknown``, ``certified``), the
    budget, the wall time, every field's record (:meth:`FieldViability.to_dict`) and the
    provenance."""
    from footstep_opt.provenance import provenance

    def count(v: str) -> int:
        return sum(r.verdict == v for r in results)

    doc = {
        "profile": profile,
        "kind": "field",
        "seeds": [r.seed for r in results],
        "viable": count(CROSSABLE),
        "crossable": count(CROSSABLE),
        "not_crossable": count(NOT_CROSSABLE),
        "unknown": count(UNKNOWN),
        "certified": sum(bool(r.certified) for r in results),
        "budget_s": float(budget_s),
        "wall_s": wall_s,
        "fields": [r.to_dict() for r in results],
        "provenance": provenance(),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.6g}"
