"""The MPC (13)-(17) as numeric QCQP data, for the global reference solvers (``scip``,
``gurobi``).

CasADi gives, for an instance's parameter vector, the (constant) Hessian, gradient and
constant of the cost ``f`` (unscaled, with the soft-bound penalty in soft mode), the same
three pieces of every dynamics row (14), the Jacobian and bounds of the linear rows and the
variable bounds. A solver's model is built from these numbers: nothing of the program is
written twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from footstep_opt.formulations.mpc import MPCFormulation

INF_BOUND = 1e9
"""Bounds at or beyond this magnitude are passed to the solvers as infinite."""


@dataclass
class QCQPData:
    """One instance's QCQP: minimise ``1/2 x'Hf x + gf'x + f0`` subject to
    ``lbg <= Jl x <= ubg``, ``1/2 x'H_r x + g_r'x + c_r = 0`` for every dynamics row r, and
    ``lbx <= x <= ubx`` (cost units of (13); positions m, sigma dimensionless).

    Attributes
    ----------
    Hf : (n, n) array
        Hessian of the cost (symmetric).
    gf : (n,) array
        Gradient of the cost at ``x = 0``.
    f0 : float
        Cost at ``x = 0``.
    Jl : (m, n) array
        Jacobian of the linear rows (``m`` may be 0).
    lbg, ubg : (m,) arrays
        Their bounds (may be +-inf).
    lbx, ubx : (n,) arrays
        Variable bounds (may be +-inf).
    bil : list of (H (n, n), g (n,), c float)
        The dynamics rows, each ``1/2 x'H x + g'x + c = 0``.
    """

    Hf: np.ndarray
    gf: np.ndarray
    f0: float
    Jl: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    bil: list


@lru_cache(maxsize=32)
def _pieces_fn(N: int, z_bounds: str, stones: str) -> ca.Function:
    from footstep_opt.formulations.mpc import build_formulation

    F = build_formulation(N, z_bounds, stones)
    x, p = F.x, F.p
    zero = ca.SX.zeros(F.n_x)
    # Unscaled cost (1e2-1e5 here): the solvers' feasibility tolerances are relative to
    # the magnitudes, and a cost scaled to ~1e-4 would be swamped by them.
    Hf, gf = ca.hessian(F.f, x)
    outs = [
        ca.densify(Hf),
        ca.densify(ca.substitute(gf, x, zero)),
        ca.substitute(F.f, x, zero),
        ca.densify(ca.jacobian(F.g_lin, x)) if F.g_lin.shape[0] else ca.SX(0, F.n_x),
        F.lbg_lin,
        F.ubg_lin,
        F.lbx,
        F.ubx,
    ]
    for r in range(F.g_bil.shape[0]):
        gr = F.g_bil[r]
        H, g = ca.hessian(gr, x)
        outs += [ca.densify(H), ca.densify(ca.substitute(g, x, zero)), ca.substitute(gr, x, zero)]
    return ca.Function("qcqp_data", [p], outs)


def qcqp_data(form: MPCFormulation, p: np.ndarray) -> QCQPData:
    """The QCQP of the instance packed in ``p`` (``form.params.pack(inst)``); the CasADi
    function behind it is compiled once per ``(N, z_bounds, stones)``."""
    fn = _pieces_fn(form.N, form.z_bounds, form.stones)
    out = [np.array(v) for v in fn(np.asarray(p, float))]
    Hf, gf, f0, Jl, lbg, ubg, lbx, ubx = out[:8]
    n_bil = (len(out) - 8) // 3
    bil = [
        (out[8 + 3 * r], out[9 + 3 * r].ravel(), float(out[10 + 3 * r].ravel()[0]))
        for r in range(n_bil)
    ]
    return QCQPData(
        Hf,
        gf.ravel(),
        float(f0.ravel()[0]),
        Jl.reshape(-1, form.n_x),
        lbg.ravel(),
        ubg.ravel(),
        lbx.ravel(),
        ubx.ravel(),
        bil,
    )


def handles(form: MPCFormulation, xs) -> dict:
    """The variable handles of a model whose variables ``xs`` follow ``form.vars``:
    ``{"x": xs, "z": (N, 2), "sigma": (N,), "u": (N, 2), "s": (N, 2)}``, each an object
    array of ``xs``'s entries (or ``xs`` indexed, for a matrix variable); ``"s"`` (the soft
    bounds' slacks, m) is None with hard z bounds."""
    V = form.vars
    if isinstance(xs, list):
        xs_ = np.empty(len(xs), dtype=object)
        xs_[:] = xs
    else:
        xs_ = xs
    s = xs_[V.s] if V.soft else None
    return {"x": xs, "z": xs_[V.z], "sigma": xs_[V.sigma], "u": xs_[V.u], "s": s}


def quad_expr(H: np.ndarray, g: np.ndarray, c: float, xs) -> object:
    """``c + g' x + x' H x / 2`` as an expression of the modelling variables ``xs`` (any
    package whose variables support ``+`` and ``*``, e.g. pyscipopt), the zero terms left out."""
    e = float(c)
    n = len(xs)
    for i in range(n):
        if g[i] != 0:
            e = e + float(g[i]) * xs[i]
        for j in range(i, n):
            h = H[i, j] if i == j else H[i, j] + H[j, i]
            if h != 0:
                e = e + 0.5 * float(h) * xs[i] * xs[j]
    return e
