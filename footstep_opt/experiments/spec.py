"""One episode, fully specified: :class:`EpisodeSpec` -> :func:`run_spec` -> EpisodeResult.

The ``run`` and ``sweep`` commands and the paper experiments all go through here, so an
episode means the same thing everywhere (same course, same planner options, same loop).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from footstep_opt.alip import ALIPParams
from footstep_opt.closed_loop import PlannerLike
from footstep_opt.episode import EpisodeResult
from footstep_opt.planner import make_planner
from footstep_opt.terrain import Course, make_course, with_random_pushes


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
    model : str or None
        MuJoCo only: the model file (``footstep-opt calibrate``) of the loop and its
        planner; None: the shipped ``footstep_opt/sim/model.toml``.
    pushes : str or None
        ``random:K:FMIN:FMAX``: K generated pushes added to the course
        (:func:`footstep_opt.terrain.random_pushes`, drawn from ``seed``).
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
    model: str | None = None
    pushes: str | None = None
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
        if self.pushes:
            parts.append(f"pushes={self.pushes}")
        if self.model:
            parts.append(f"model={self.model}")
        return ",".join(parts) or "default"


def spec_key(values: dict[str, Any]) -> tuple:
    """Episode identity from field values (an :class:`EpisodeSpec`'s, or the ``spec_*``
    strings of a sweep CSV row; None, "None" and a missing column are all empty).

    ``ankle`` is left out when off, ``model`` and ``pushes`` when unset, and ``qp_weights``,
    ``qp_target`` when empty (every ``mpc`` episode), so that the keys of sweeps written
    before those options existed stay valid. Old ``qp`` rows (no ``qp_weights``) do not
    match a new ``qp`` spec, whose QP options are always explicit: they ran a different QP
    (OSQP, Khadiv-ratio weights).
    """
    key = []
    for k, v in values.items():
        if k == "ankle" and v in (None, "", False, "False"):
            continue
        if k in ("model", "pushes", "qp_weights", "qp_target") and v in (None, "", "None"):
            continue
        key.append((k, "" if v is None or v == "None" else str(v)))
    return tuple(key)


def course_for(spec: EpisodeSpec) -> Course:
    """The course of a spec (raises ProfileError for a bad profile)."""
    course = make_course(spec.profile, spec.seed, spec.L, spec.W)
    if spec.steps is not None:
        course = course.truncated(min(spec.steps, course.n_stones))
    if spec.pushes:
        course = with_random_pushes(course, spec.pushes, spec.seed)
    return course


def loop_model(spec: EpisodeSpec):
    """The MuJoCo loop's calibrated model of a spec (``spec.model`` or the shipped file;
    :class:`footstep_opt.sim.calibration.LoopModel`), None for the ROM; raises
    ModelFileError. Read once per episode and handed to :func:`planner_params` and
    :func:`planner_for`."""
    if spec.sim != "mujoco":
        return None
    from footstep_opt.sim.calibration import load_model
    from footstep_opt.sim.settings import settings_mismatch

    model = load_model(spec.model)
    diff = settings_mismatch(model)
    if diff:  # the model depends on the gait: a file calibrated at other settings misleads
        warnings.warn(
            f"model file {spec.model or 'shipped'} was calibrated at other loop settings ("
            + "; ".join(diff)
            + "): re-run footstep-opt calibrate",
            stacklevel=2,
        )
    return model


def planner_params(sim: str, model: Any = None) -> ALIPParams:
    """The ALIP that the planner of an episode in simulator ``sim`` plans with.

    The one place where the simulator decides the planner's model parameters: the ROM is
    the exact ALIP of the default parameters; the MuJoCo Digit is planned as the ALIP of
    its calibrated model (``model``, a loaded :func:`loop_model`; None: the shipped
    ``footstep_opt/sim/model.toml``; :func:`footstep_opt.sim.loop.mujoco_alip_params`,
    ``docs/mujoco.md``).
    """
    if sim == "rom":
        return ALIPParams()
    if sim == "mujoco":
        from footstep_opt.sim.loop import mujoco_alip_params

        return mujoco_alip_params(model)
    raise ValueError(f"unknown simulator {sim!r} (expected 'rom' or 'mujoco')")


def planner_for(spec: EpisodeSpec, model: Any = None) -> PlannerLike:
    """The planner of an episode, built with its simulator's model (:func:`planner_params`;
    ``model``: the spec's :func:`loop_model` when the caller has it already, else read here).

    Raises ValueError for an unknown planner, backend, simulator or option value, so that
    the command line can check a spec before it runs anything.
    """
    s = spec.normalized()
    if model is None:
        model = loop_model(s)
    return make_planner(
        s.planner,
        s.backend,
        s.horizon,
        preset=s.preset,
        approach=s.approach,
        params=planner_params(s.sim, model),
        step_model=model,
        z_target=s.z_target,
        z_bounds=s.z_bounds,
        stones=s.stones,
        beta_base=s.beta_base,
        qp_weights=s.qp_weights,
        qp_target=s.qp_target,
    )


def run_spec(
    spec: EpisodeSpec,
    render: str | None = None,
    progress: bool = False,
    course: Course | None = None,
    ankle_options: dict[str, Any] | None = None,
    planner: PlannerLike | None = None,
) -> EpisodeResult:
    """Run one episode in the ROM or MuJoCo loop.

    ``planner`` is the episode's planner when the caller has already built it with
    :func:`planner_for` (as ``run`` does to check the options); otherwise it is built here.
    ``ankle_options`` overrides the ankle strategy's ``ankle_band`` and ``cop_limit`` (m,
    (x, y) each; ``WalkerConfig`` / ``ROMOptions``) for studies of those settings.
    """
    ankle_kw = dict(ankle_options or {})
    unknown = set(ankle_kw) - {"ankle_band", "cop_limit"}
    if unknown:
        raise ValueError(f"ankle_options: unknown keys {sorted(unknown)}")
    course = course or course_for(spec)
    model = loop_model(spec)
    params = planner_params(spec.sim, model)
    planner = planner or planner_for(spec, model)
    if spec.sim == "rom":
        from footstep_opt.rom import ROMOptions, run_episode

        rom_opts = ROMOptions(ankle_strategy=True, **ankle_kw) if spec.ankle else None
        result = run_episode(course, planner, spec.seed, options=rom_opts)
    else:
        from footstep_opt.sim.loop import MujocoOptions, run_mujoco_episode

        # The calibrated model (footstep-opt calibrate, docs/mujoco.md): the estimator's DCM
        # coordinates in which the robot walks the planner's ALIP, and the planner's
        # first-step offset (in planner_for). No correction of the measured DCM.
        result = run_mujoco_episode(
            course,
            planner,
            spec.seed,
            options=MujocoOptions(
                alip=params,
                dcm_height=model.dcm_height,
                walker=replace(MujocoOptions().walker, ankle_strategy=spec.ankle, **ankle_kw),
            ),
            render=render,
            progress=progress,
        )
    s = spec.normalized()
    result.summary["options"] = s.options_label()
    if s.planner == "qp":
        from footstep_opt.planner import qp_alpha

        result.summary["qp_weights"] = s.qp_weights
        result.summary["qp_target"] = s.qp_target
        result.summary["qp_alpha"] = list(qp_alpha(s.qp_weights))
    return result
