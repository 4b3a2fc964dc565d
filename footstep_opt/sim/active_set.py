"""The whole-body QP solved on a guessed active set, with its optimality checked.

From one 1 kHz tick to the next the whole-body QP changes little, and so does the set of
constraints that hold with equality at its optimum (Kuindersma et al. 2014 warm-start
Atlas's controller from the previous tick's active set). :func:`solve_on_active_set`
solves the equality-constrained QP of a guessed active set ``W``::

    min 0.5 x'Hx + f'x   s.t.   a_c'x = b_c  (c in W)

from its KKT system, and accepts the point only if it satisfies the optimality conditions
of the whole QP: every constraint within ``primal_tol`` and every active inequality's
multiplier of the right sign (within ``dual_tol``). For a strictly convex QP these
conditions identify its unique optimum, so an accepted point is the optimum that DAQP
(or any exact solver) returns; when the guess is wrong the caller solves the QP with DAQP,
and the active set of that solution is the next tick's guess.

The QP is in DAQP's form (:class:`~footstep_opt.sim.wbc._ContactQP`): ``x = [forces (nf),
accelerations]``; constraints ``c < nf`` are the simple bounds of ``x[c]`` and ``c >= nf``
the rows of ``A``, with bounds ``bl[c] <= . <= bu[c]``. ``H`` is block diagonal: a diagonal
force block and a dense acceleration block (this is how the controller builds it), which the
factorization uses. The state of a constraint is ``0`` (inactive), ``1`` (upper bound
active), ``-1`` (lower bound active) or ``2`` (equality).

The multiplier convention is DAQP's: ``H x + f + sum_c lam_c a_c = 0`` with ``lam_c >= 0`` at
an active upper bound and ``lam_c <= 0`` at an active lower bound.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from footstep_opt.sim.wbc_kernels import rows_violated

INACTIVE, UPPER, LOWER, EQUAL = 0, 1, -1, 2
"""States of a constraint in the active-set guess."""

PIVOT_REL = 1e-12
"""A pivot of the active rows' Schur complement below this fraction of its diagonal means
dependent active rows: the guess is rejected (DAQP resolves the degeneracy)."""


FAST = {"reassoc", "contract"}
"""numba's floating-point flags of the solve: reassociated sums (vectorized dot products)
and fused multiply-adds; NaN and infinity keep their meaning, so the checks still see them."""


class ActiveSetWork:
    """Preallocated buffers of :func:`solve_on_active_set` for a QP of ``n`` variables,
    ``nf`` of them forces, and ``m`` rows."""

    def __init__(self, n: int, nf: int, m: int) -> None:
        nq = n - nf
        k_max = n  # at most n independent active constraints
        self.state = np.zeros(nf + m, dtype=np.int8)
        self.x = np.zeros(n)
        self.lam = np.zeros(nf + m)
        self.Lq = np.zeros((nq, nq))
        self.Y = np.zeros((k_max, n))
        self.S = np.zeros((k_max, k_max))
        self.rhs = np.zeros(k_max)
        self.w = np.zeros(n)
        self.v = np.zeros(n)
        self.idx = np.zeros(k_max, dtype=np.intp)


@njit(cache=True)
def equalities_only(sense, state):  # pragma: no cover
    """The guess of a cold start: the equalities (DAQP's sense 5) active, nothing else."""
    for c in range(state.shape[0]):
        state[c] = 2 if (sense[c] & 4) else 0


@njit(cache=True)
def state_from_multipliers(lam, sense, k, state):  # pragma: no cover
    """The active set of a DAQP solution of the first ``k`` constraints (its multipliers
    ``lam``); the constraints after them are inactive."""
    for c in range(state.shape[0]):
        if c < k and (sense[c] & 4):
            state[c] = 2
        elif c < k and lam[c] > 0.0:
            state[c] = 1
        elif c < k and lam[c] < 0.0:
            state[c] = -1
        else:
            state[c] = 0


@njit(cache=True, fastmath=FAST)
def _factor(H, f, nf, Lq, w):  # pragma: no cover
    """Cholesky factor ``Lq`` of the acceleration block and ``w = L^-1 f`` (L: the factor of
    the block-diagonal ``H``); False when ``H`` is not positive definite."""
    n = H.shape[0]
    nq = n - nf
    for j in range(nq):
        s = H[nf + j, nf + j]
        for q in range(j):
            s -= Lq[j, q] * Lq[j, q]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        Lq[j, j] = d
        for i in range(j + 1, nq):
            t = H[nf + i, nf + j]
            for q in range(j):
                t -= Lq[i, q] * Lq[j, q]
            Lq[i, j] = t / d
    for j in range(nf):
        if not H[j, j] > 0.0:
            return False
        w[j] = f[j] / math.sqrt(H[j, j])
    for j in range(nq):
        t = f[nf + j]
        for q in range(j):
            t -= Lq[j, q] * w[nf + q]
        w[nf + j] = t / Lq[j, j]
    return True


@njit(cache=True, fastmath=FAST)
def _active_rows(H, A, bl, bu, nf, m, state, Lq, w, Y, rhs, idx):  # pragma: no cover
    """``Y_i = L^-1 a_i`` of the active constraints and the right-hand side of
    ``(Y Y') mu = -b - Y w``; their count (-1: more than ``Y`` holds)."""
    n = H.shape[0]
    nq = n - nf
    k = 0
    for c in range(nf + m):
        st = state[c]
        if st == 0:
            continue
        if k >= Y.shape[0]:
            return -1
        idx[k] = c
        if c < nf:
            for j in range(n):
                Y[k, j] = 0.0
            Y[k, c] = 1.0 / math.sqrt(H[c, c])
        else:
            r = c - nf
            for j in range(nf):
                Y[k, j] = A[r, j] / math.sqrt(H[j, j])
            for j in range(nq):
                t = A[r, nf + j]
                for q in range(j):
                    t -= Lq[j, q] * Y[k, nf + q]
                Y[k, nf + j] = t / Lq[j, j]
        # a'x = b with x = -L^-T (w + Y' mu): Y (w + Y' mu) = -b
        t = -(bl[c] if st == -1 else bu[c])
        for j in range(n):
            t -= Y[k, j] * w[j]
        rhs[k] = t
        k += 1
    return k


@njit(cache=True, fastmath=FAST)
def _multipliers(Y, S, rhs, k):  # pragma: no cover
    """``mu = (Y Y')^-1 rhs`` into ``rhs`` (Cholesky of ``S = Y Y'`` in place); False when a
    pivot is below :data:`PIVOT_REL` of its diagonal (dependent active rows)."""
    n = Y.shape[1]
    for i in range(k):
        for j in range(i + 1):
            t = 0.0
            for q in range(n):
                t += Y[i, q] * Y[j, q]
            S[i, j] = t
    for j in range(k):
        dj = S[j, j]
        s = dj
        for q in range(j):
            s -= S[j, q] * S[j, q]
        if not s > PIVOT_REL * dj:
            return False
        d = math.sqrt(s)
        S[j, j] = d
        for i in range(j + 1, k):
            t = S[i, j]
            for q in range(j):
                t -= S[i, q] * S[j, q]
            S[i, j] = t / d
    for i in range(k):
        t = rhs[i]
        for q in range(i):
            t -= S[i, q] * rhs[q]
        rhs[i] = t / S[i, i]
    for i in range(k - 1, -1, -1):
        t = rhs[i]
        for q in range(i + 1, k):
            t -= S[q, i] * rhs[q]
        rhs[i] = t / S[i, i]
    return True


@njit(cache=True, fastmath=FAST)
def _primal(H, nf, Lq, w, Y, mu, k, v, x):  # pragma: no cover
    """``x = -L^-T (w + Y' mu)``: the point of stationarity ``H x + f + sum mu_i a_i = 0``."""
    n = H.shape[0]
    nq = n - nf
    for j in range(n):
        t = w[j]
        for i in range(k):
            t += Y[i, j] * mu[i]
        v[j] = t
    for j in range(nq - 1, -1, -1):  # Lq' y = v (y in x, negated below)
        t = v[nf + j]
        for q in range(j + 1, nq):
            t -= Lq[q, j] * x[nf + q]
        x[nf + j] = t / Lq[j, j]
    for j in range(nq):
        x[nf + j] = -x[nf + j]
    for j in range(nf):
        x[j] = -v[j] / math.sqrt(H[j, j])


@njit(cache=True, fastmath=FAST)
def _optimal(A, bl, bu, nf, m, state, primal_tol, dual_tol, x, mu, k, idx, lam):  # pragma: no cover
    """The multipliers into ``lam``; True when the active inequalities' multipliers have the
    right sign and every constraint holds (the tolerances)."""
    for c in range(nf + m):
        lam[c] = 0.0
    for i in range(k):
        c = idx[i]
        lam[c] = mu[i]
        if state[c] == 1 and mu[i] < -dual_tol:
            return False
        if state[c] == -1 and mu[i] > dual_tol:
            return False
    for c in range(nf):
        if x[c] > bu[c] + primal_tol or x[c] < bl[c] - primal_tol:
            return False
    return not rows_violated(A, x, bl, bu, nf, 0, m, primal_tol)


@njit(cache=True)
def solve_on_active_set(
    H, f, A, bl, bu, sense, nf, m, state, primal_tol, dual_tol, x, lam, Lq, Y, S, rhs, w, v,
    idx,
):  # fmt: skip  # pragma: no cover
    """Solve the QP on the active set ``state`` and check its optimality (module docstring).

    Parameters
    ----------
    H : (n, n) array
        Hessian, block diagonal (diagonal force block ``H[:nf, :nf]``, zero cross blocks).
    f : (n,) array
    A : (>= m, n) array
        Rows of the constraints ``c = nf .. nf + m - 1`` (only the first ``m`` are used).
    bl, bu : (>= nf + m,) arrays
        Lower and upper bounds of the simple bounds and rows (DAQP's order).
    sense : (>= nf + m,) int array
        DAQP's constraint senses: the equalities (bit 4) are always in the active set.
    state : (nf + m,) int8 array
        The guess (0, 1, -1, 2 as in the module docstring); updated in place to this QP's
        equalities (an equality of an earlier QP that is not one now becomes inactive).
    primal_tol, dual_tol : float
        Tolerances of the checks (the constraints' units; the multipliers').
    x, lam : (n,), (nf + m,) arrays
        Out: the solution and its multipliers (DAQP's sign convention), when True.
    Lq, Y, S, rhs, w, v, idx
        Work buffers (:class:`ActiveSetWork`).

    Returns
    -------
    bool
        True when ``x`` is the QP's optimum within the tolerances.
    """
    for c in range(nf + m):
        if sense[c] & 4:
            state[c] = 2
        elif state[c] == 2:
            state[c] = 0
    if not _factor(H, f, nf, Lq, w):
        return False
    k = _active_rows(H, A, bl, bu, nf, m, state, Lq, w, Y, rhs, idx)
    if k < 0 or not _multipliers(Y, S, rhs, k):
        return False
    _primal(H, nf, Lq, w, Y, rhs, k, v, x)
    return _optimal(A, bl, bu, nf, m, state, primal_tol, dual_tol, x, rhs, k, idx, lam)
