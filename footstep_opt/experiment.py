"""One episode, fully specified: :class:`EpisodeSpec` -> :func:`run_spec` -> EpisodeResult.

The ``run`` and ``sweep`` commands and the paper experiments all go through here, so an
episode means the same thing everywhere (same course, same planner options, same loop).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from footstep_opt.episode import EpisodeResult
from footstep_opt.planner import make_planner
from footstep_opt.terrain import Course, make_course


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that defines one episode.

    Attributes
    ----------
    sim : str
        ``"rom"`` or ``"mujoco"``.
    profile : str
        Profile name (``I``, ``II``, ``III``, ``IV``, ``push``, ``flat``, a shipped profile
        name) or a TOML path.
    planner : str
        ``"mpc"`` or ``"qp"``.
    backend : str
        MPC backend (ignored for ``qp``, which is the ALIP-QP on Clarabel).
    horizon : int
        N (ignored for ``qp``: 1).
    seed : int
        Profile draw and episode seed.
    L, W : float or None
        Constant step for Profiles I and flat, m.
    z_target, z_bounds, stones : str or None
        Planner options (None: the defaults, or the preset's).
    preset : str or None
        ``"paper"`` for the paper's reading.
    steps : int or None
        Only the first ``steps`` stones.
    approach : str
        ``"reference"`` or ``"self"`` (see :func:`footstep_opt.planner.make_planner`).
    beta_base : float or None
        Override of the step-weight decay.
    ankle : bool
        MuJoCo only: the walker's ankle strategy (``WalkerConfig.ankle_strategy``): the
        stance foot's centre of pressure helps when stepping cannot keep the DCM near the
        planner's target. False: zero stance-ankle torque (the paper's setting).
    qp_weights, qp_target : str or None
        ALIP-QP only (``--qp-weights tuned|khadiv``, ``--qp-target stone|gait``; None: the
        tuned selection's). :meth:`normalized` fills them in for ``qp`` and clears them for
        ``mpc``.
    """

    sim: str = "rom"
    profile: str = "II"
    planner: str = "mpc"
    backend: str = "ipopt"
    horizon: int = 4
    seed: int = 0
    L: float | None = None
    W: float | None = None
    z_target: str | None = None
    z_bounds: str | None = None
    stones: str | None = None
    preset: str | None = None
    steps: int | None = None
    approach: str = "reference"
    beta_base: float | None = None
    ankle: bool = False
    qp_weights: str | None = None
    qp_target: str | None = None
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def normalized(self) -> EpisodeSpec:
        """Canonical form: the QP has no backend choice and horizon 1, and its weights and
        target rule are explicit; the MPC has no QP options."""
        if self.planner == "qp":
            from footstep_opt.planner import default_qp_target

            return replace(
                self,
                backend="alip-qp",
                horizon=1,
                qp_weights=self.qp_weights or "tuned",
                qp_target=self.qp_target or default_qp_target(),
            )
        if self.qp_weights is not None or self.qp_target is not None:
            return replace(self, qp_weights=None, qp_target=None)
        return self

    def key(self) -> tuple:
        """Identity of the episode (for resuming sweeps)."""
        d = asdict(self.normalized())
        d.pop("extra")
        return spec_key(d)

    def options_label(self) -> str:
        """Short label of the non-default planner options."""
        parts = [
            f"{k}={getattr(self, k)}"
            for k in (
                "preset",
                "z_target",
                "z_bounds",
                "stones",
                "beta_base",
                "qp_weights",
                "qp_target",
            )
            if getattr(self, k) is not None
        ]
        if self.approach != "reference":
            parts.append(f"approach={self.approach}")
        if self.ankle:
            parts.append("ankle")
        return ",".join(parts) or "default"


def spec_key(values: dict[str, Any]) -> tuple:
    """Episode identity from field values (an :class:`EpisodeSpec`'s, or the ``spec_*``
    strings of a sweep CSV row; None, "None" and a missing column are all empty).

    ``ankle`` is left out when off, and ``qp_weights``, ``qp_target`` when empty (every
    ``mpc`` episode), so that the keys of sweeps written before those options existed stay
    valid. Old ``qp`` rows (no ``qp_weights``) do not match a new ``qp`` spec, whose QP
    options are always explicit: they ran a different QP (OSQP, Khadiv-ratio weights).
    """
    key = []
    for k, v in values.items():
        if k == "ankle" and v in (None, "", False, "False"):
            continue
        if k in ("qp_weights", "qp_target") and v in (None, "", "None"):
            continue
        key.append((k, "" if v is None or v == "None" else str(v)))
    return tuple(key)


def course_for(spec: EpisodeSpec) -> Course:
    """The course of a spec (raises ProfileError for a bad profile)."""
    course = make_course(spec.profile, spec.seed, spec.L, spec.W)
    if spec.steps is not None:
        course = course.truncated(min(spec.steps, course.n_stones))
    return course


def planner_for(spec: EpisodeSpec):
    s = spec.normalized()
    opts = {
        "z_target": s.z_target,
        "z_bounds": s.z_bounds,
        "stones": s.stones,
        "beta_base": s.beta_base,
        "qp_weights": s.qp_weights,
        "qp_target": s.qp_target,
    }
    return make_planner(
        s.planner, s.backend, s.horizon, preset=s.preset, approach=s.approach, **opts
    )


def run_spec(
    spec: EpisodeSpec,
    render: str | None = None,
    progress: bool = False,
    course: Course | None = None,
    ankle_options: dict[str, Any] | None = None,
) -> EpisodeResult:
    """Run one episode in the ROM or MuJoCo loop.

    ``ankle_options`` overrides the ankle strategy's ``ankle_band`` and ``cop_limit`` (m,
    (x, y) each; ``WalkerConfig`` / ``ROMOptions``) for studies of those settings.
    """
    ankle_kw = dict(ankle_options or {})
    unknown = set(ankle_kw) - {"ankle_band", "cop_limit"}
    if unknown:
        raise ValueError(f"ankle_options: unknown keys {sorted(unknown)}")
    course = course or course_for(spec)
    planner = planner_for(spec)
    if spec.sim == "rom":
        from footstep_opt.rom import ROMOptions, run_episode

        rom_opts = ROMOptions(ankle_strategy=True, **ankle_kw) if spec.ankle else None
        result = run_episode(course, planner, spec.seed, options=rom_opts)
    elif spec.sim == "mujoco":
        from footstep_opt.sim.loop import (
            MUJOCO_DCM_GROWTH_HEIGHT,
            MujocoOptions,
            mujoco_alip_params,
            run_mujoco_episode,
        )

        # The MuJoCo Digit is an ALIP of effective height MUJOCO_ALIP_HEIGHT (measured,
        # docs/mujoco.md): the planner and the loop's DCM estimate use those parameters;
        # the DCM handed to the planner is corrected for its faster measured growth in x
        # (MUJOCO_DCM_GROWTH_HEIGHT).
        params = mujoco_alip_params()
        s = spec.normalized()
        planner = make_planner(
            s.planner,
            s.backend,
            s.horizon,
            preset=s.preset,
            approach=s.approach,
            params=params,
            z_target=s.z_target,
            z_bounds=s.z_bounds,
            stones=s.stones,
            beta_base=s.beta_base,
            qp_weights=s.qp_weights,
            qp_target=s.qp_target,
        )
        result = run_mujoco_episode(
            course,
            planner,
            spec.seed,
            options=MujocoOptions(
                alip=params,
                dcm_growth_height=MUJOCO_DCM_GROWTH_HEIGHT,
                walker=replace(MujocoOptions().walker, ankle_strategy=spec.ankle, **ankle_kw),
            ),
            render=render,
            progress=progress,
        )
    else:
        raise ValueError(f"unknown simulator {spec.sim!r} (expected 'rom' or 'mujoco')")
    s = spec.normalized()
    result.summary["options"] = s.options_label()
    if s.planner == "qp":
        from footstep_opt.planner import qp_alpha

        result.summary["qp_weights"] = s.qp_weights
        result.summary["qp_target"] = s.qp_target
        result.summary["qp_alpha"] = list(qp_alpha(s.qp_weights))
    return result
