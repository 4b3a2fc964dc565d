"""Problem instances of the N-step MPC (13)-(17): the numbers one solve needs.

The JSON schema is documented in docs/outputs.md (arrays have N rows)::

    {"horizon": N, "lambda": l, "z0": [x, y], "u_des": [[x, y]...], "z_des": [[x, y]...],
     "sigma_des": [...], "u_min": [[x, y]...], "u_max": [[x, y]...], "z_min": [[x, y]...],
     "z_max": [[x, y]...], "sigma_min": s, "sigma_max": s,
     "alpha": [[a1, a2, a3, a4, a5]...], "beta": [...]}

with optional keys ``"z_offset"``, ``"z_u_gain"``, and ``"u_step_min"``, ``"u_step_max"``
(bounds on every step ``u^k`` itself, used by the ``field`` stone mode; default unbounded).

All positions are in the current contact frame (world-aligned, origin at the stance foot),
metres; ``u^k`` is the k-th touchdown relative to the stance foot of step k.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PAPER_ALPHA = (1e4, 2e4, 1.0, 1e4, 2e4)
"""Paper weights alpha^k for (z_x, z_y, sigma, u_x, u_y)."""


class InstanceError(ValueError):
    """A malformed problem instance; the message names the offending field."""


PAPER_BETA_BASE = 10.0
"""The paper's step weight base: ``beta^k = 10^(4-k)``."""


def paper_beta(N: int) -> np.ndarray:
    """Paper step weights beta^k = 10^(4-k), k = 1..N."""
    return PAPER_BETA_BASE ** (4 - np.arange(1, N + 1, dtype=float))


@dataclass
class ProblemInstance:
    """Everything (13)-(17) needs for one solve.

    Attributes
    ----------
    horizon : int
        N, number of steps ahead.
    lam : float
        lambda = sqrt(g / z_0), 1/s.
    z0 : (2,) array
        Initial DCM of the current step, contact frame, m.
    u_des, z_des : (N, 2) arrays
        Desired step positions (11) and initial-DCM targets (6), (7), m.
    sigma_des : (N,) array
        Desired exp(lambda T), dimensionless.
    u_min, u_max : (N, 2) arrays
        Step-position box (15) of each step, m (in `paper` stone mode, bounds on u^k;
        in `exact` mode, the box offsets are applied to the touchdown world position).
    z_min, z_max : (N, 2) arrays
        Viability bounds (17), m (may be +/-inf).
    sigma_min, sigma_max : float or (N,) array
        Bounds (16) on sigma; a scalar applies to every step (the schema of
        docs/outputs.md), an array gives per-step bounds (the planner tightens step 1 so
        that it cannot end before the next planner call). ``sigma_min_k``/``sigma_max_k``
        are always (N,).
    alpha : (N, 5) array
        Weights for (z_x, z_y, sigma, u_x, u_y).
    beta : (N,) array
        Step weights.
    z_offset : (2,) array
        Affine term of the first step's map, ``z^1 = sigma^1 z^0 - u^1 + z_offset`` (m;
        default 0: the ALIP map (10)). An identified robot model's prediction of what the
        current step adds from the planner call to touchdown beyond the ALIP
        (``footstep_opt.sim.calibration``); optional key ``"z_offset"`` in JSON.
    u_step_min, u_step_max : (N, 2) arrays
        Bounds on each step ``u^k`` (the touchdown relative to the previous one, m): the
        legs' reach. Only the ``field`` stone mode applies them (default -/+inf; optional
        JSON keys ``"u_step_min"``, ``"u_step_max"``).
    z_u_gain : (2,) array
        Gain ``g`` of the first step's map on its own step, per axis:
        ``z^1 = sigma^1 z^0 - (1 - g) u^1 + z_offset`` (default 0; optional JSON key
        ``"z_u_gain"``).
    """

    horizon: int
    lam: float
    z0: np.ndarray
    u_des: np.ndarray
    z_des: np.ndarray
    sigma_des: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    z_min: np.ndarray
    z_max: np.ndarray
    sigma_min: float | np.ndarray
    sigma_max: float | np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    z_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    z_u_gain: np.ndarray = field(default_factory=lambda: np.zeros(2))
    u_step_min: np.ndarray | None = None
    u_step_max: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.validate()

    # -- validation -----------------------------------------------------------------
    def validate(self) -> None:
        """Check shapes, finiteness and ordering; raise :class:`InstanceError`."""
        N = self.horizon
        if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 1:
            raise InstanceError(f"'horizon' must be a positive integer, got {N!r}")
        self.horizon = int(N)
        self.lam = _scalar("lambda", self.lam)
        if self.lam <= 0:
            raise InstanceError(f"'lambda' must be positive, got {self.lam}")
        self.z0 = _array("z0", self.z0, (2,))
        self.z_offset = _array("z_offset", self.z_offset, (2,))
        self.z_u_gain = _array("z_u_gain", self.z_u_gain, (2,))
        for name, shape in (
            ("u_des", (N, 2)),
            ("z_des", (N, 2)),
            ("sigma_des", (N,)),
            ("u_min", (N, 2)),
            ("u_max", (N, 2)),
            ("alpha", (N, 5)),
            ("beta", (N,)),
        ):
            setattr(self, name, _array(name, getattr(self, name), shape))
        for name in ("z_min", "z_max"):
            setattr(self, name, _array(name, getattr(self, name), (N, 2), allow_inf=True))
        for name, fill in (("u_step_min", -math.inf), ("u_step_max", math.inf)):
            v = getattr(self, name)
            v = np.full((N, 2), fill) if v is None else _array(name, v, (N, 2), allow_inf=True)
            setattr(self, name, v)
        self.sigma_min = _scalar_or_steps("sigma_min", self.sigma_min, N)
        self.sigma_max = _scalar_or_steps("sigma_max", self.sigma_max, N)
        self.sigma_min_k = np.broadcast_to(self.sigma_min, (N,)).astype(float)
        self.sigma_max_k = np.broadcast_to(self.sigma_max, (N,)).astype(float)
        if (self.sigma_min_k <= 1.0).any():
            raise InstanceError(f"'sigma_min' must exceed 1 (T > 0), got {self.sigma_min}")
        bad = np.flatnonzero(self.sigma_min_k > self.sigma_max_k)
        if bad.size:
            k = int(bad[0])
            raise InstanceError(
                f"'sigma_min' ({self.sigma_min_k[k]}) is greater than 'sigma_max' "
                f"({self.sigma_max_k[k]})" + (f" at step {k + 1}" if N > 1 else "")
            )
        _ordered("u_min", "u_max", self.u_min, self.u_max)
        _ordered("z_min", "z_max", self.z_min, self.z_max)
        _ordered("u_step_min", "u_step_max", self.u_step_min, self.u_step_max)
        if (self.alpha < 0).any() or (self.beta < 0).any():
            raise InstanceError("'alpha' and 'beta' must be non-negative")

    # -- conversion ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        def lst(a: np.ndarray) -> Any:
            return a.tolist()

        d: dict[str, Any] = {"horizon": self.horizon, "lambda": self.lam, "z0": lst(self.z0)}
        for name in ("u_des", "z_des", "sigma_des", "u_min", "u_max", "z_min", "z_max"):
            d[name] = lst(getattr(self, name))
        for name in ("sigma_min", "sigma_max"):
            v = getattr(self, name)
            d[name] = float(v) if np.ndim(v) == 0 else [float(a) for a in v]
        d["alpha"] = lst(self.alpha)
        d["beta"] = lst(self.beta)
        if np.any(self.z_offset != 0.0):
            d["z_offset"] = lst(self.z_offset)
        if np.any(self.z_u_gain != 0.0):
            d["z_u_gain"] = lst(self.z_u_gain)
        if np.isfinite(self.u_step_min).any() or np.isfinite(self.u_step_max).any():
            d["u_step_min"] = lst(self.u_step_min)
            d["u_step_max"] = lst(self.u_step_max)
        return d

    @classmethod
    def from_dict(cls, d: Any) -> ProblemInstance:
        """Build from a decoded JSON object; every problem raises :class:`InstanceError`."""
        if not isinstance(d, dict):
            raise InstanceError("instance must be a JSON object")
        required = (
            "horizon",
            "lambda",
            "z0",
            "u_des",
            "z_des",
            "sigma_des",
            "u_min",
            "u_max",
            "z_min",
            "z_max",
            "sigma_min",
            "sigma_max",
            "alpha",
            "beta",
        )
        missing = [k for k in required if k not in d]
        if missing:
            raise InstanceError(f"missing key(s): {', '.join(repr(k) for k in missing)}")
        optional = {"meta", "z_offset", "z_u_gain", "u_step_min", "u_step_max"}
        unknown = sorted(set(d) - set(required) - optional)
        if unknown:
            raise InstanceError(f"unknown key(s): {', '.join(repr(k) for k in unknown)}")
        return cls(
            horizon=d["horizon"],
            lam=d["lambda"],
            z0=d["z0"],
            u_des=d["u_des"],
            z_des=d["z_des"],
            sigma_des=d["sigma_des"],
            u_min=d["u_min"],
            u_max=d["u_max"],
            z_min=d["z_min"],
            z_max=d["z_max"],
            sigma_min=d["sigma_min"],
            sigma_max=d["sigma_max"],
            alpha=d["alpha"],
            beta=d["beta"],
            meta=dict(d.get("meta") or {}),
            z_offset=d.get("z_offset", [0.0, 0.0]),
            z_u_gain=d.get("z_u_gain", [0.0, 0.0]),
            u_step_min=d.get("u_step_min"),
            u_step_max=d.get("u_step_max"),
        )

    @classmethod
    def load(cls, path: str | Path) -> ProblemInstance:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            msg = f"cannot read instance file {str(path)!r}: {exc.strerror or exc}"
            raise InstanceError(msg) from None
        except UnicodeDecodeError as exc:
            raise InstanceError(
                f"{path}: not a UTF-8 text file (byte at offset {exc.start})"
            ) from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InstanceError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
        except RecursionError:
            raise InstanceError(f"{path}: not valid JSON (nested too deeply)") from None
        try:
            return cls.from_dict(d)
        except InstanceError as exc:
            raise InstanceError(f"{path}: {exc}") from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))


def _scalar(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
        raise InstanceError(f"'{name}' must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise InstanceError(f"'{name}' must be finite, got {v}")
    return v


def _scalar_or_steps(name: str, v: Any, N: int) -> float | np.ndarray:
    if isinstance(v, list | tuple | np.ndarray):
        return _array(name, v, (N,))
    return _scalar(name, v)


def _array(name: str, v: Any, shape: tuple[int, ...], allow_inf: bool = False) -> np.ndarray:
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise InstanceError(f"'{name}' must be numeric with shape {list(shape)}") from None
    if a.shape != shape:
        raise InstanceError(f"'{name}' has shape {list(a.shape)}, expected {list(shape)}")
    # a sum is finite when every entry is (the element-wise checks run only when it is not:
    # the planner builds an instance per call)
    if not math.isfinite(a.sum()):
        if np.isnan(a).any():
            raise InstanceError(f"'{name}' contains NaN")
        if not allow_inf and np.isinf(a).any():
            raise InstanceError(f"'{name}' contains an infinite value")
    return a


def _ordered(lo_name: str, hi_name: str, lo: np.ndarray, hi: np.ndarray) -> None:
    above = lo > hi
    if above.any():
        k, d = np.argwhere(above)[0]
        raise InstanceError(
            f"'{lo_name}' exceeds '{hi_name}' at step {k + 1}, {'xy'[d]}: {lo[k, d]} > {hi[k, d]}"
        )
