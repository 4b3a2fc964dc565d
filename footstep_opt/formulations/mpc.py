"""The N-step initial-DCM MPC (13)-(17), written once as a symbolic (CasADi SX) program.

Decision vector ``x`` (in this order)::

    z     (N, 2)  initial DCM of steps 2..N+1, each in its own contact frame, m
    sigma (N,)    exp(lambda T^k)
    u     (N, 2)  step positions, each relative to the previous stance foot, m
    s     (N, 2)  only with soft z bounds: exact-penalty slacks of (17), m

Parameter vector ``p``: see :class:`ParamLayout` (everything a :class:`ProblemInstance`
holds, plus the soft-bound penalty and a cost scale).

The program is stored as pieces that every backend compiles from:

* ``f``: the cost (13) (plus ``rho * sum(s)`` with soft bounds), quadratic in ``x``;
* ``g_lin`` with ``lbg_lin <= g_lin <= ubg_lin``: linear constraints (exact stone boxes,
  soft z bounds);
* ``g_bil = 0``: the dynamics (14), bilinear; ``g_bil_w(x, w)`` is the same expression
  with each product ``x_i x_j`` (listed in ``bilinear_pairs``) replaced by an auxiliary
  ``w`` so that it is affine in ``(x, w)``; ``state_of_row`` names the variable each
  dynamics row defines (used for interval propagation);
* ``lbx <= x <= ubx``: variable bounds (sigma (16), hard z (17), paper stone boxes (15)).

Stone modes
-----------
``paper``: (15) literally, a box around each ``u_des^k``.
``exact``: the touchdown of step k relative to the current stance foot, ``sum_{j<=k} u^j``,
must lie in the k-th box placed at ``sum_{j<=k} u_des^j`` (so ``u_des`` must be the
stone-to-stone increments); the position cost is on that cumulative position too. For
k = 1 both modes coincide.
``field``: ``exact``, and every step ``u^k`` within the instance's ``u_step_min`` /
``u_step_max`` (the legs' reach from the previous foothold: stone fields, where the
chosen stones need not be a step apart).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace
from typing import Literal

import casadi as ca
import numpy as np

from footstep_opt.formulations.fastcall import FastFunction
from footstep_opt.instance import ProblemInstance

ZBounds = Literal["hard", "soft"]
Stones = Literal["paper", "exact", "field"]

SOFT_PENALTY_FACTOR = 10.0
"""Exact-penalty weight per metre of z-bound violation, relative to the largest z weight."""

SOFT_QUADRATIC = 10.0
"""Quadratic slack weight (1/m) relative to the L1 penalty."""


_SCALE_CACHE: dict[bytes, tuple[float, float]] = {}


def _penalty_and_scale(alpha: np.ndarray, beta: np.ndarray) -> tuple[float, float]:
    """``(rho, scale)`` of ``p``: the soft-bound penalty and the cost scale (the largest
    z weight and the largest weight), cached by value: a planner sends the same weights at
    every call, and this is a fifth of :meth:`ParamLayout.pack`'s time."""
    key = alpha.tobytes() + beta.tobytes()
    hit = _SCALE_CACHE.get(key)
    if hit is None:
        wz = beta[:, None] * alpha
        scale = max(float(wz.max()), 1e-12)
        wzz = float(wz[:, :2].max())
        hit = (SOFT_PENALTY_FACTOR * wzz if wzz > 0 else scale, scale)
        if len(_SCALE_CACHE) > 256:
            _SCALE_CACHE.clear()
        _SCALE_CACHE[key] = hit
    return hit


@dataclass(frozen=True)
class ParamLayout:
    """Offsets of each field inside the parameter vector ``p`` for horizon N."""

    N: int

    @property
    def fields(self) -> list[tuple[str, int]]:
        N = self.N
        return [
            ("z0", 2),
            ("u_des", 2 * N),
            ("z_des", 2 * N),
            ("sigma_des", N),
            ("u_min", 2 * N),
            ("u_max", 2 * N),
            ("z_min", 2 * N),
            ("z_max", 2 * N),
            ("sigma_min", N),
            ("sigma_max", N),
            ("alpha", 5 * N),
            ("beta", N),
            ("rho", 1),
            ("scale", 1),
            ("z_offset", 2),
            ("z_u_gain", 2),
            ("u_step_min", 2 * N),
            ("u_step_max", 2 * N),
        ]

    @property
    def size(self) -> int:
        return 25 * self.N + 8

    def slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, n in self.fields:
            out[name] = slice(i, i + n)
            i += n
        return out

    def pack(self, inst: ProblemInstance) -> np.ndarray:
        """Parameter vector of an instance (z bounds of +/-inf become +/-1e10 in ``p``)."""
        if inst.horizon != self.N:
            raise ValueError(f"instance horizon {inst.horizon} != formulation horizon {self.N}")
        rho, scale = _penalty_and_scale(inst.alpha, inst.beta)
        return np.concatenate(
            (
                inst.z0,
                inst.u_des.ravel(),
                inst.z_des.ravel(),
                inst.sigma_des,
                inst.u_min.ravel(),
                inst.u_max.ravel(),
                np.maximum(inst.z_min.ravel(), -1e10),
                np.minimum(inst.z_max.ravel(), 1e10),
                inst.sigma_min_k,
                inst.sigma_max_k,
                inst.alpha.ravel(),
                inst.beta,
                (rho, scale),
                inst.z_offset,
                inst.z_u_gain,
                np.maximum(inst.u_step_min.ravel(), -1e10),
                np.minimum(inst.u_step_max.ravel(), 1e10),
            )
        )


class VarLayout:
    """Index arrays of the decision vector (computed once: they sit on the hot path)."""

    def __init__(self, N: int, soft: bool):
        self.N, self.soft = N, soft
        self.z = np.arange(2 * N).reshape(N, 2)
        self.sigma = 2 * N + np.arange(N)
        self.u = 3 * N + np.arange(2 * N).reshape(N, 2)
        self.s = (5 * N + np.arange(2 * N).reshape(N, 2)) if soft else np.zeros((0, 2), int)
        self.size = (7 if soft else 5) * N

    def pack(self, z: np.ndarray, sigma: np.ndarray, u: np.ndarray, s=None) -> np.ndarray:
        x = np.zeros(self.size)
        x[self.z] = z
        x[self.sigma] = sigma
        x[self.u] = u
        if self.soft:
            x[self.s] = 0.0 if s is None else s
        return x


class MPCFormulation:
    """The symbolic program for one (horizon, z-bound mode, stone mode).

    Build with :func:`build_formulation` (cached: the same options give the same object).
    """

    def __init__(self, horizon: int, z_bounds: ZBounds = "hard", stones: Stones = "paper"):
        if z_bounds not in ("hard", "soft"):
            raise ValueError(f"z_bounds must be 'hard' or 'soft', got {z_bounds!r}")
        if stones not in ("paper", "exact", "field"):
            raise ValueError(f"stones must be 'paper', 'exact' or 'field', got {stones!r}")
        if int(horizon) < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        N = self.N = int(horizon)
        self.z_bounds, self.stones = z_bounds, stones
        self.params = ParamLayout(N)
        self.vars = VarLayout(N, soft=(z_bounds == "soft"))
        self.p = ca.SX.sym("p", self.params.size)
        self.x = ca.SX.sym("x", self.vars.size)
        P = self._param_views()
        self.scale = P.scale
        V, x = self.vars, self.x
        z = [ca.vertcat(x[V.z[k, 0]], x[V.z[k, 1]]) for k in range(N)]
        sig = [x[V.sigma[k]] for k in range(N)]
        u = [ca.vertcat(x[V.u[k, 0]], x[V.u[k, 1]]) for k in range(N)]
        pos, pos_des = self._stone_positions(P, u)
        self._build_cost(P, z, sig, pos, pos_des)
        self._build_dynamics(P, z, sig, u)
        self._build_linear_rows(P, z, u, pos, pos_des)
        self._build_bounds(P)
        self._cost_fn = FastFunction(ca.Function("cost", [x, self.p], [self.f_track, self.f]))
        self._compile_rollouts(P)

    def _param_views(self) -> SimpleNamespace:
        """The parameters as SX views: per-step rows ``(N, cols)`` and scalars."""
        p, sl = self.p, self.params.slices()

        def pm(name: str, cols: int | None = None) -> ca.SX:
            v = p[sl[name]]
            return ca.reshape(v, cols, -1).T if cols else v  # row-major (N, cols)

        P = SimpleNamespace(z0=pm("z0"))
        P.u_des, P.z_des, P.sigma_des = pm("u_des", 2), pm("z_des", 2), pm("sigma_des")
        P.u_min, P.u_max = pm("u_min", 2), pm("u_max", 2)
        P.z_min, P.z_max = pm("z_min", 2), pm("z_max", 2)
        P.alpha, P.beta = pm("alpha", 5), pm("beta")
        P.rho, P.scale = p[sl["rho"]], p[sl["scale"]]
        P.z_off, P.z_ug = pm("z_offset"), pm("z_u_gain")
        P.step_min, P.step_max = pm("u_step_min", 2), pm("u_step_max", 2)
        return P

    def _stone_positions(self, P: SimpleNamespace, u: list) -> tuple[list, list]:
        """Position expressions the cost and stone constraints act on, and their targets."""
        N, u_des = self.N, P.u_des
        if self.stones == "paper":
            pos = u
            pos_des = [u_des[k, :].T for k in range(N)]
        else:
            pos, pos_des = [], []
            acc, acc_des = ca.SX.zeros(2), ca.SX.zeros(2)
            for k in range(N):
                acc, acc_des = acc + u[k], acc_des + u_des[k, :].T
                pos.append(acc)
                pos_des.append(acc_des)
        return pos, pos_des

    def _build_cost(self, P: SimpleNamespace, z: list, sig: list, pos: list, pos_des: list) -> None:
        """The cost (13) ``f_track`` and ``f`` (with the soft-bound penalty)."""
        N, V, x = self.N, self.vars, self.x
        alpha, beta, z_des, sigma_des, rho = P.alpha, P.beta, P.z_des, P.sigma_des, P.rho
        f = 0
        for k in range(N):
            a = alpha[k, :]
            ez = z[k] - z_des[k, :].T
            ep = pos[k] - pos_des[k]
            f += beta[k] * (
                a[0] * ez[0] ** 2
                + a[1] * ez[1] ** 2
                + a[2] * (sig[k] - sigma_des[k]) ** 2
                + a[3] * ep[0] ** 2
                + a[4] * ep[1] ** 2
            )
        self.f_track = f
        if V.soft:
            # Exact L1 penalty plus a small quadratic that keeps the QPs strictly convex
            # (a 1 cm violation costs 10% more than the L1 term alone).
            sv = x[V.s.ravel()]
            f = f + rho * (ca.sum1(sv) + SOFT_QUADRATIC * ca.sumsqr(sv))
        self.f = f

    def _build_dynamics(self, P: SimpleNamespace, z: list, sig: list, u: list) -> None:
        """The dynamics (14) ``g_bil``, and ``g_bil_w`` affine in ``(x, w)`` with
        ``w_k,d = sigma^k z^(k-1)_d`` for k >= 2."""
        N, V = self.N, self.vars
        z0, z_off, z_ug = P.z0, P.z_off, P.z_ug
        pairs: list[tuple[int, int]] = []
        for k in range(1, N):
            for d in range(2):
                pairs.append((int(V.sigma[k]), int(V.z[k - 1, d])))
        self.bilinear_pairs = pairs
        self.w = ca.SX.sym("w", len(pairs))
        rows_w, rows, state_of_row = [], [], []
        for k in range(N):
            for d in range(2):
                if k == 0:
                    # affine first-step map: z^1 = sigma^1 z^0 - u^1 + z_offset + g u^1
                    prod_w = prod = sig[0] * z0[d] + z_off[d] + z_ug[d] * u[0][d]
                else:
                    j = pairs.index((int(V.sigma[k]), int(V.z[k - 1, d])))
                    prod_w, prod = self.w[j], sig[k] * z[k - 1][d]
                rows_w.append(z[k][d] - prod_w + u[k][d])
                rows.append(z[k][d] - prod + u[k][d])
                state_of_row.append(int(V.z[k, d]))
        self.g_bil_w = ca.vertcat(*rows_w)
        self.g_bil = ca.vertcat(*rows)
        self.state_of_row = np.array(state_of_row)

    def _build_linear_rows(
        self, P: SimpleNamespace, z: list, u: list, pos: list, pos_des: list
    ) -> None:
        """Linear rows ``lbg_lin <= g_lin <= ubg_lin``: exact stone boxes, soft z bounds."""
        N, V, x, stones = self.N, self.vars, self.x, self.stones
        u_des, u_min, u_max, z_min, z_max = P.u_des, P.u_min, P.u_max, P.z_min, P.z_max
        g_lin, lbg, ubg = [], [], []
        if stones != "paper":
            for k in range(N):
                off = pos_des[k] - u_des[k, :].T  # box of step k placed at cumulative target
                g_lin.append(pos[k])
                lbg.append(off + u_min[k, :].T)
                ubg.append(off + u_max[k, :].T)
        if V.soft:
            inf = ca.inf
            for k in range(N):
                s_k = ca.vertcat(x[V.s[k, 0]], x[V.s[k, 1]])
                g_lin += [z[k] + s_k, z[k] - s_k]
                lbg += [z_min[k, :].T, -inf * ca.SX.ones(2)]
                ubg += [inf * ca.SX.ones(2), z_max[k, :].T]
        self.g_lin = ca.vertcat(*g_lin) if g_lin else ca.SX(0, 1)
        self.lbg_lin = ca.vertcat(*lbg) if lbg else ca.SX(0, 1)
        self.ubg_lin = ca.vertcat(*ubg) if ubg else ca.SX(0, 1)

    def _build_bounds(self, P: SimpleNamespace) -> None:
        """Variable bounds ``lbx <= x <= ubx``: sigma (16), hard z (17), paper stones (15)."""
        N, V, p, sl = self.N, self.vars, self.p, self.params.slices()
        z_bounds, stones = self.z_bounds, self.stones
        u_min, u_max, z_min, z_max = P.u_min, P.u_max, P.z_min, P.z_max
        inf = ca.inf
        lbx = [None] * V.size
        ubx = [None] * V.size
        for k in range(N):
            for d in range(2):
                hard = z_bounds == "hard"
                lbx[V.z[k, d]] = z_min[k, d] if hard else -inf
                ubx[V.z[k, d]] = z_max[k, d] if hard else inf
                paper = stones == "paper"
                lbx[V.u[k, d]] = u_min[k, d] if paper else -inf
                ubx[V.u[k, d]] = u_max[k, d] if paper else inf
                if stones == "field":  # the legs' reach on every step
                    lbx[V.u[k, d]] = P.step_min[k, d]
                    ubx[V.u[k, d]] = P.step_max[k, d]
                if V.soft:
                    lbx[V.s[k, d]] = 0.0
                    ubx[V.s[k, d]] = inf
            lbx[V.sigma[k]] = p[sl["sigma_min"]][k]
            ubx[V.sigma[k]] = p[sl["sigma_max"]][k]
        self.lbx = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in lbx])
        self.ubx = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in ubx])

    def _compile_rollouts(self, P: SimpleNamespace) -> None:
        """Rollouts by the true dynamics (10) and the initial guess, compiled once (every
        backend calls them)."""
        N, V, p, sl = self.N, self.vars, self.p, self.params.slices()
        z0, z_off, z_ug, z_min, z_max = P.z0, P.z_off, P.z_ug, P.z_min, P.z_max
        sigma_des, stones = P.sigma_des, self.stones

        def rollout(sg: ca.SX, uv: ca.SX) -> tuple[ca.SX, ca.SX]:
            zs, vs = [], []
            zx, zy = z0[0], z0[1]
            for k in range(N):
                ux, uy = uv[2 * k], uv[2 * k + 1]
                if k == 0:
                    zx = sg[0] * zx - (1.0 - z_ug[0]) * ux + z_off[0]
                    zy = sg[0] * zy - (1.0 - z_ug[1]) * uy + z_off[1]
                else:
                    zx, zy = sg[k] * zx - ux, sg[k] * zy - uy
                zs += [zx, zy]
                vs += [
                    ca.fmax(ca.fmax(z_min[k, 0] - zx, zx - z_max[k, 0]), 0.0),
                    ca.fmax(ca.fmax(z_min[k, 1] - zy, zy - z_max[k, 1]), 0.0),
                ]
            vmax = vs[0]
            for v in vs[1:]:
                vmax = ca.fmax(vmax, v)
            # The decision vector is laid out as (z, sigma, u[, s]).
            return ca.vertcat(*zs, sg, uv, *(vs if V.soft else [])), vmax

        sig_in, u_in = ca.SX.sym("sigma", N), ca.SX.sym("u", 2 * N)
        self._rollout_fn = FastFunction(
            ca.Function("rollout", [sig_in, u_in, p], list(rollout(sig_in, u_in)))
        )
        sig0 = ca.fmin(ca.fmax(sigma_des, p[sl["sigma_min"]]), p[sl["sigma_max"]])
        u0 = p[sl["u_des"]]  # row-major (N, 2), as u in x
        if stones == "paper":
            u0 = ca.fmin(ca.fmax(u0, p[sl["u_min"]]), p[sl["u_max"]])
        self._guess_fn = FastFunction(ca.Function("initial_guess", [p], [rollout(sig0, u0)[0]]))

    # -- numeric helpers shared by every backend ----------------------------------------
    @property
    def n_x(self) -> int:
        return self.vars.size

    def cost(self, x: np.ndarray, p: np.ndarray, with_penalty: bool = False) -> float:
        """Cost (13) at ``x`` (with the soft-bound penalty if asked)."""
        track, full = self._cost_fn(x, p)
        return float(full[0] if with_penalty else track[0])

    def true_point(
        self,
        inst: ProblemInstance,
        sigma: np.ndarray,
        u: np.ndarray,
        p: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """Decision vector with ``z`` rolled out by the true dynamics (10) from (sigma, u).

        Returns ``(x, violation)`` where ``violation`` is the largest z-bound violation (m).
        Soft slacks are set to the violations, so the penalty cost is exact too. ``p``:
        the instance's parameter vector, if the caller has it (saves packing it again).
        """
        if p is None:
            p = self.params.pack(inst)
        x, vmax = self._rollout_fn(sigma, np.ravel(u), p)
        return x.copy(), float(vmax[0])

    def initial_guess(self, inst: ProblemInstance, p: np.ndarray | None = None) -> np.ndarray:
        """Rollout of the desired timing and step positions, clipped to their bounds."""
        if p is None:
            p = self.params.pack(inst)
        return self._guess_fn(p)[0].copy()


@lru_cache(maxsize=64)
def build_formulation(
    horizon: int, z_bounds: ZBounds = "hard", stones: Stones = "paper"
) -> MPCFormulation:
    """The (cached) symbolic MPC for these options."""
    return MPCFormulation(horizon, z_bounds, stones)
