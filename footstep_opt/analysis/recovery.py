"""Reactive recoverability oracle: from a state inside a course, can ANY plan still cross it?

The full-preview oracle (:mod:`footstep_opt.analysis.viability`) knows every push before
the episode starts, so it bounds what a clairvoyant planner could do. A planner in the loop
learns of a push only when it happens. This module answers the question a reactive planner
faces at one planner call: from the state it was given, with no knowledge of later pushes
(none are assumed), is there a sequence of step positions and durations that crosses the
rest of the course under the loop's failure rules?

State and problem (world frame x forward, y left; metres, seconds)
-----------------------------------------------------------------
A planner call of course step ``k`` at step time ``t`` gives the stance foot ``p`` (world)
and the measured DCM ``xi`` (contact frame of step ``k``). Without a force the DCM grows as
``xi(T) = exp(lambda (T - t)) xi(t)``, so the rest of step ``k`` is the step-to-step map
(10) with the initial DCM ``z = exp(-lambda t) xi`` and ``sigma_k = exp(lambda T_k)``
bounded below by ``exp(lambda t)`` (the step cannot end before now) as well as by
``T_min``. The remaining steps ``k .. n - 1`` of the course (stones, then the exit steps)
are the viability oracle's problem from that state:

* each touchdown in its target box, widened by the loop's box tolerance
  (:data:`~footstep_opt.closed_loop.BOX_TOL`, 1 mm) as the loop's failure rule is;
* each later step's initial DCM inside the bounds (24)-(26) widened by the loop's
  ``viability_factor`` (the ROM's failure rule), the final DCM inside the strict bounds;
* every ``T`` in ``[T_min, T_max]`` (the planner's decision set).

At ``t = 0`` (a step's start) the state is that step's initial DCM and it must itself lie
inside its widened bounds; later in a step it is not bounded (it was checked at the step's
start).

Answers
-------
``"recoverable"``: IPOPT found a plan and an independent check verified it (the steps are
recomputed from the returned ``sigma`` and ``z``, so (10) holds to rounding).
``"not recoverable"``: proven. The certificate is, in this order of cost, ``interval``
(forward/backward interval propagation of the z bounds empties an interval), ``relaxation``
(the McCormick linear relaxation over the propagated intervals is infeasible, with a
verified Farkas vector), or ``branch and bound (B boxes)``: the range of ``sigma`` of the
first steps is split, and the relaxation of every box is infeasible. The certificates are
tried on prefixes of the remaining steps (:data:`CERTIFY_STEPS`; a prefix is a relaxation of
the whole: any crossing plan's first steps satisfy it), then on the whole rest of the
course.
``"unknown"``: neither (the multi-start found no plan and no certificate was found within
:data:`MAX_BOXES` boxes).

What it does not model: the ROM's other failure rules (the CoM more than 1 m from the
stance foot, a step longer than 3 s) never bind within ``T_max``; a touchdown is applied at
the planned time rounded to the 1 ms tick (about 0.5 mm of DCM travel). In the MuJoCo loop
the state is the estimator's DCM and the oracle judges the planner's ALIP model of the robot
(``docs/loops.md``), not the robot itself.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from footstep_opt.alip import ALIPParams
from footstep_opt.analysis.viability import (
    _intervals,
    _Problem,
    _problem,
    _relaxation_infeasible,
    _solve_nlp,
)
from footstep_opt.closed_loop import BOX_TOL
from footstep_opt.terrain import Course

RECOVERABLE = "recoverable"
NOT_RECOVERABLE = "not recoverable"
UNKNOWN = "unknown"

CERTIFY_STEPS = (4, 6, 8, 12)
"""Lengths of the prefixes of the remaining course on which a certificate is tried before
the whole (a push is usually lost, or not, within a few steps)."""

SPLIT_MIN = 0.02
"""A sigma range narrower than this fraction of its upper end is not split further."""

MAX_BOXES = 256
"""Largest number of sigma boxes the branch and bound of a certificate examines. With
:data:`CERTIFY_STEPS` and :data:`SPLIT_MIN` it sets the search's effort, which decides only
how many answers are ``unknown`` (docs/recovery.md, "Answers and certificates")."""


@dataclass
class Recovery:
    """The oracle's answer for one state.

    Attributes
    ----------
    verdict : str
        :data:`RECOVERABLE`, :data:`NOT_RECOVERABLE` or :data:`UNKNOWN`.
    certificate : str
        ``"plan"`` (recoverable), ``"interval"``, ``"relaxation"`` or ``"branch and bound
        (B boxes)"`` (not recoverable), ``""`` (unknown).
    steps : int
        Course steps left to cross (the step under way included).
    T : (steps,) array
        Step durations of the plan found, s (the first from its step's touchdown; NaN when
        none).
    touchdowns : (steps, 2) array
        World touchdowns of the plan found, m (NaN when none).
    solve_s : float
        Wall time of the answer, s.
    """

    verdict: str
    certificate: str
    steps: int
    T: np.ndarray = field(default_factory=lambda: np.zeros(0))
    touchdowns: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    solve_s: float = 0.0

    @property
    def recoverable(self) -> bool | None:
        """True, False (certified) or None (unknown)."""
        if self.verdict == RECOVERABLE:
            return True
        if self.verdict == NOT_RECOVERABLE:
            return False
        return None


def recoverability(
    course: Course,
    step: int,
    t: float,
    stance: np.ndarray,
    xi: np.ndarray,
    params: ALIPParams | None = None,
    viability_factor: float | None = None,
    max_boxes: int = MAX_BOXES,
    cop_limit: tuple[float, float] | None = None,
) -> Recovery:
    """Can the rest of ``course`` be crossed from a planner call's state?

    Parameters
    ----------
    course : Course
        The course; its pushes are ignored (the oracle does not know the future).
    step : int
        Course step under way (0-based, approach included; ``calls.csv``'s ``step``).
    t : float
        Time since that step's touchdown, s (``>= 0``).
    stance : (2,) array
        World position of the stance foot, m.
    xi : (2,) array
        DCM (2) in the contact frame of the stance foot, m.
    params : ALIPParams, optional
        The planner's model (default :class:`~footstep_opt.alip.ALIPParams`, the ROM's).
    viability_factor : float, optional
        Widening of the bounds (24)-(26) in the failure rule (default: the ROM's, 3).
    max_boxes : int
        Limit of the certificate's branch and bound.
    cop_limit : (float, float), optional
        An ankle: the centre of pressure may move within ``[-c, c]`` (m, x and y) of the
        stance foot, in any profile over a step; None: a point foot (zero ankle torque).

    Returns
    -------
    Recovery
    """
    t0 = time.perf_counter()
    params = params or ALIPParams()
    if viability_factor is None:
        from footstep_opt.rom.simulator import ROMOptions

        viability_factor = ROMOptions().viability_factor
    if not 0 <= step < course.n_steps:
        raise ValueError(f"step {step} is not a step of the course (0..{course.n_steps - 1})")
    if not (math.isfinite(t) and t >= 0):
        raise ValueError(f"t = {t} s: need a finite step time >= 0")
    xi = np.asarray(xi, dtype=float)
    n = course.n_steps - step
    if not np.all(np.isfinite(xi)):
        return Recovery(NOT_RECOVERABLE, "interval", n, solve_s=time.perf_counter() - t0)
    lam = params.lam
    prob = _problem(
        replace(course, pushes=[]),
        params,
        viability_factor,
        z0=math.exp(-lam * t) * xi,
        start=step,
        p0=np.asarray(stance, dtype=float),
        sigma0_min=math.exp(lam * t),
        bound_z0=(t == 0.0),
    )
    prob.half = prob.half + BOX_TOL
    if cop_limit is not None:
        prob.cop = np.abs(np.asarray(cop_limit, dtype=float))
        prob.a0 = math.exp(-lam * t)
    if prob.smin[0] > prob.smax[0]:  # the step is already longer than T_max
        prob.smax[0] = prob.smin[0]
    plan, _ = _solve_nlp(prob, params, first_only=True)
    if plan.ok:
        assert plan.sigma is not None and plan.p is not None
        return Recovery(
            RECOVERABLE,
            "plan",
            n,
            T=np.log(plan.sigma) / lam,
            touchdowns=plan.p,
            solve_s=time.perf_counter() - t0,
        )
    cert = _certificate(prob, max_boxes)
    verdict = NOT_RECOVERABLE if cert else UNKNOWN
    return Recovery(
        verdict,
        cert,
        n,
        T=np.full(n, np.nan),
        touchdowns=np.full((n, 2), np.nan),
        solve_s=time.perf_counter() - t0,
    )


def _truncated(prob: _Problem, k: int) -> _Problem:
    """The first ``k`` steps of ``prob``; the last ``z`` keeps its (widened) bound."""
    return replace(
        prob,
        n=k,
        centers=prob.centers[:k],
        half=prob.half[:k],
        weight=prob.weight[:k],
        zlo=prob.zlo[: k + 1],
        zhi=prob.zhi[: k + 1],
        smin=prob.smin[:k],
        smax=prob.smax[:k],
        guesses=[],
        push=None,
    )


def _certificate(prob: _Problem, max_boxes: int) -> str:
    """A proof that ``prob`` has no solution (its name), or ``""``.

    Tried on the first :data:`CERTIFY_STEPS` steps, then on longer prefixes (a proof on a
    prefix is a proof on the whole), each by interval propagation, the relaxation and the
    branch and bound (both splitting rules).
    """
    lengths = sorted({k for k in CERTIFY_STEPS if k < prob.n} | {prob.n})
    parts = [_truncated(prob, k) if k < prob.n else prob for k in lengths]
    for p in parts:
        iv = _intervals(p)
        if iv is None:
            return "interval"
        if _relaxation_infeasible(p, *iv):
            return "relaxation"
    for p in parts:
        for rule in ("first", "widest"):
            boxes = _branch_and_bound(p, max_boxes, rule)
            if boxes:
                return f"branch and bound ({boxes} boxes)"
    return ""


def _branch_and_bound(prob: _Problem, max_boxes: int, rule: str = "first") -> int:
    """Split the sigma ranges until every box's relaxation is infeasible.

    Returns the number of boxes examined when all were pruned, 0 when a box survived the
    limit. A box is split at the geometric mean of a step's sigma range (the middle of its
    duration range). ``rule = "first"``: the earliest step whose range is wider than 2 %
    (the steps right after the state decide most); ``"widest"``: the step whose McCormick
    envelope is widest (its sigma range times the width of its DCM interval).
    """
    stack = [(prob.smin.copy(), prob.smax.copy())]
    boxes = 0
    while stack:
        s0, s1 = stack.pop()
        boxes += 1
        if boxes > max_boxes:
            return 0
        box = replace(prob, smin=s0, smax=s1)
        iv = _intervals(box)
        if iv is None:
            continue
        if _relaxation_infeasible(box, *iv):
            continue
        if rule == "first":
            wide = np.flatnonzero((s1 - s0) > SPLIT_MIN * s1)
            if wide.size == 0:
                return 0
            k = int(wide[0])
        else:
            lo, hi = iv
            width = np.max(hi[:-1] - lo[:-1], axis=1)
            k = int(np.argmax((s1 - s0) * width))
            if s1[k] - s0[k] < SPLIT_MIN * s1[k]:
                return 0
        mid = math.sqrt(s0[k] * s1[k])
        a_hi, b_lo = s1.copy(), s0.copy()
        a_hi[k], b_lo[k] = mid, mid
        stack.append((b_lo, s1.copy()))
        stack.append((s0.copy(), a_hi))
    return boxes


# ---------------------------------------------------------------------------------------
# One episode: which pushes left a recoverable state, and where a recoverable state was lost
# ---------------------------------------------------------------------------------------

COMPLETED = "completed"
LOST = "lost a recoverable state"
UNRECOVERABLE = "unrecoverable from the push"
NOT_CROSSABLE = "not crossable from the start"
UNDECIDED = "unknown"


@dataclass
class EpisodeRecovery:
    """The oracle's reading of one episode.

    Attributes
    ----------
    pushes : int
        Pushes that acted (a push on a step the episode never reached is not counted).
    post_push : list[Recovery]
        The answer at the first planner call after each push that acted, in order.
    recoverable : bool or None
        True: every post-push state admits a crossing plan (vacuously with no push, when
        the start state does); False: one does not (certified), or the start state does
        not; None: unknown.
    label : str
        :data:`COMPLETED`, :data:`LOST` (the episode failed from a recoverable state),
        :data:`UNRECOVERABLE`, :data:`NOT_CROSSABLE` or :data:`UNDECIDED`.
    lost_at_step : int or None
        For :data:`LOST`: the step (numbered as ``failure.step``: stone number, 0 in the
        approach, ``n_stones + j`` on exit step ``j``) of the last planner call whose state
        was recoverable; after it every call's state, and the failure, were not.
    lost_at_t : float or None
        Step time of that call, s.
    lost_reason : str
        For :data:`LOST`: the episode's failure reason, and the solver failures from the
        lost call on, if any.
    oracle_calls : int
        States judged.
    oracle_s : float
        Their total wall time, s.
    agrees : bool
        False when the oracle contradicts the episode: a completed episode with a post-push
        state not found recoverable.
    """

    pushes: int
    post_push: list[Recovery]
    recoverable: bool | None
    label: str
    lost_at_step: int | None = None
    lost_at_t: float | None = None
    lost_reason: str = ""
    oracle_calls: int = 0
    oracle_s: float = 0.0
    agrees: bool = True


def post_push_calls(course: Course, calls: list[tuple]) -> list[int]:
    """Indices into ``calls`` of the first planner call after each push that acted.

    ``calls`` are rows of :data:`footstep_opt.closed_loop.CALL_COLUMNS`; a push is on stone
    ``push.step`` during ``[t_start, t_end]`` of that stone's step.
    """
    out = []
    for push in sorted(course.pushes, key=lambda q: (q.step, q.t_end)):
        i = course.course_step(push.step)
        for j, c in enumerate(calls):
            if c[0] == i and c[1] >= push.t_end - 1e-9:
                out.append(j)
                break
    return out


def classify_episode(
    course: Course,
    calls: list[tuple],
    summary: dict,
    params: ALIPParams | None = None,
    viability_factor: float | None = None,
    cop_limit: tuple[float, float] | None = None,
) -> EpisodeRecovery:
    """Judge one episode with the oracle (:func:`recoverability`).

    Parameters
    ----------
    course : Course
        The episode's course, its pushes included.
    calls : list of tuple
        The episode's planner calls (``EpisodeResult.calls`` or ``calls.csv``).
    summary : dict
        Its ``summary.json`` fields (``completed``, ``failure``).
    params, viability_factor, cop_limit
        The planner's model, the failure rule's widening and the ankle's CoP limit (None:
        a point foot; see :func:`recoverability`).

    Returns
    -------
    EpisodeRecovery
        Post-push verdicts for every episode; for a failed one, where it was lost. The
        search for the loss bisects the calls after the last push: between pushes the
        recoverable calls are a prefix (a plan from a later state, before the next push,
        is a plan from the earlier one).
    """
    n_checks = 0
    spent = 0.0

    def judge(j: int) -> Recovery:
        nonlocal n_checks, spent
        c = calls[j]
        r = recoverability(
            course, c[0], c[1], c[2:4], c[4:6], params, viability_factor, cop_limit=cop_limit
        )
        n_checks += 1
        spent += r.solve_s
        return r

    idx = post_push_calls(course, calls)
    post = [judge(j) for j in idx]
    answers = [r.recoverable for r in post]
    completed = bool(summary.get("completed"))
    if False in answers:
        rec: bool | None = False
    elif None in answers:
        rec = None
    else:
        rec = True
    out = EpisodeRecovery(len(idx), post, rec, COMPLETED if completed else UNDECIDED)
    if completed:
        out.agrees = rec is True
    elif rec is False:
        out.label = UNRECOVERABLE
    elif rec is True and calls:
        start = idx[-1] if idx else 0
        if not idx:
            first = judge(0)
            if first.recoverable is not True:
                out.recoverable = first.recoverable
                out.label = NOT_CROSSABLE if first.recoverable is False else UNDECIDED
                out.oracle_calls, out.oracle_s = n_checks, spent
                return out
        lo, hi = start, len(calls)  # calls[lo] recoverable; calls[hi:] are not
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if judge(mid).recoverable is True:
                lo = mid
            else:
                hi = mid
        fail = summary.get("failure") or {}
        k_fail = sum(1 for c in calls[lo:] if not c[7])
        out.label = LOST
        out.lost_at_step = course.failure_step(calls[lo][0])
        out.lost_at_t = float(calls[lo][1])
        out.lost_reason = str(fail.get("reason", ""))
        if k_fail:
            out.lost_reason += f"; {k_fail} solver failure{'s' if k_fail > 1 else ''} after it"
    out.oracle_calls, out.oracle_s = n_checks, spent
    return out
