"""One episode, fully specified: :class:`EpisodeSpec` -> :func:`prepare` -> :class:`Episode`
-> :func:`run_episode` -> EpisodeResult.

An :class:`EpisodeSpec` is what the user asked for (plain values: the identity of an episode,
the spec columns of a sweep's ``episodes.csv``); :func:`prepare` checks it and builds, once,
everything an episode runs on (the course with its pushes, the MuJoCo loop's model, the
planner's ALIP and options) into an :class:`Episode`; the drivers (``run``, ``sweep``,
``compare``, ``paper``, ``tune``) run Episodes and never parse a spec again. So an episode
means the same thing everywhere (same course, same planner options, same loop).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

from footstep_opt.alip import ALIPParams
from footstep_opt.closed_loop import Perturbation, PlannerLike, check_trial
from footstep_opt.episode import EpisodeResult
from footstep_opt.planner import PlannerOptions, build_planner, planner_options
from footstep_opt.terrain import Course, PushSpec, make_course, parse_pushes, with_random_pushes

if TYPE_CHECKING:
    from footstep_opt.sim.calibration import LoopModel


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
    trial : int
        0: the episode itself; ``t`` in ``1 .. MAX_TRIALS - 1``: the episode from a seeded
        perturbation of its initial state
        (:meth:`footstep_opt.closed_loop.Perturbation.from_trial`, drawn from
        ``(seed, trial)``), to judge an outcome as a rate over trials.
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
    trial: int = 0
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
    """Episode identity from field values (an :class:`EpisodeSpec`'s, or the spec column
    strings of a sweep CSV row, :func:`footstep_opt.experiments.episode_table.spec_values`;
    None, "None" and a missing column are all empty).

    ``ankle`` is left out when off, ``model`` and ``pushes`` when unset, ``qp_weights``,
    ``qp_target`` when empty (every ``mpc`` episode) and ``trial`` when 0 or empty, so that
    the keys of sweeps written before those options existed stay valid. Old ``qp`` rows (no
    ``qp_weights``) do not match a new ``qp`` spec, whose QP options are always explicit:
    they ran a different QP (OSQP, Khadiv-ratio weights).
    """
    key = []
    for k, v in values.items():
        if k == "ankle" and v in (None, "", False, "False"):
            continue
        if k in ("model", "pushes", "qp_weights", "qp_target") and v in (None, "", "None"):
            continue
        if k == "trial" and v in (None, "", "None", 0, "0"):
            continue
        key.append((k, "" if v is None or v == "None" else str(v)))
    return tuple(key)


class SpecError(ValueError):
    """A spec value that is not valid; ``option`` is the command-line option that sets it
    (``"--model"``, ``"--qp-weights"``, ...; None when the message names it already)."""

    def __init__(self, message: str, option: str | None = None):
        super().__init__(message)
        self.option = option


@dataclass(frozen=True)
class Episode:
    """A checked episode: its spec and everything built from it, once.

    Attributes
    ----------
    spec : EpisodeSpec
        The spec in canonical form (:meth:`EpisodeSpec.normalized`).
    course : Course
        The course: profile, ``steps`` truncation and ``pushes`` applied.
    model : LoopModel or None
        The MuJoCo loop's calibrated model (:func:`loop_model`); None for the ROM.
    params : ALIPParams
        The ALIP the planner plans with (:func:`planner_params`).
    options : PlannerOptions
        The planner's options (preset and overrides; :func:`footstep_opt.planner.planner_options`).
    qp_alpha : tuple of 5 float or None
        ALIP-QP only: the weights of ``spec.qp_weights`` for (z_x, z_y, sigma, u_x, u_y).
    """

    spec: EpisodeSpec
    course: Course
    model: LoopModel | None
    params: ALIPParams
    options: PlannerOptions
    qp_alpha: tuple[float, float, float, float, float] | None = None

    def planner(self) -> PlannerLike:
        """A fresh planner of the episode (planners keep state across one episode)."""
        s = self.spec
        return build_planner(
            s.planner,
            s.backend,
            self.options,
            self.params,
            s.approach,
            self.model,
            self.qp_alpha,
        )

    def with_planner(self, **fields: Any) -> Episode:
        """The same course and loop model with other planner fields (``planner``,
        ``backend``, ``qp_weights``, ...), checked as :func:`prepare` checks them."""
        spec = replace(self.spec, **fields)
        _check_dropped(spec)
        s = spec.normalized()
        options, alpha = _planner_config(s)
        return Episode(s, self.course, self.model, self.params, options, alpha)


def check_backend(name: str) -> None:
    """Refuse an unknown MPC backend name (a :class:`SpecError` listing the valid ones)."""
    from footstep_opt.solvers.names import parse_backend_name

    try:
        parse_backend_name(name)
    except ValueError as exc:
        raise SpecError(str(exc), "--backend") from None


def check_qp_options(weights: str | None, target: str | None) -> tuple | None:
    """Check ``qp_weights`` and ``qp_target`` (None: not given); returns the weights
    (:func:`footstep_opt.planner.qp_alpha`), None when not given."""
    from footstep_opt.planner import qp_alpha

    alpha = None
    if weights is not None:
        try:
            alpha = qp_alpha(weights)
        except ValueError:
            raise SpecError(
                f"expected tuned, khadiv or five weights A:B:C:D:E, got {weights!r}",
                "--qp-weights",
            ) from None
    if target not in (None, "stone", "gait"):
        raise SpecError(f"expected stone or gait, got {target!r}", "--qp-target")
    return alpha


def prepare(spec: EpisodeSpec, models: dict[tuple, Any] | None = None) -> Episode:
    """Check ``spec`` and build its :class:`Episode`.

    In this order: the MPC backend name and the planner options (the QP options checked
    even for an MPC spec, which then drops them), the model file (read once; for the ROM
    only checked: it has no use for it), the pushes, the course. ``models``: the loaded
    model files by (MuJoCo loop or not, path), shared by the episodes of a sweep (filled
    here).

    Raises
    ------
    SpecError
        A bad backend, QP option, trial or model file (``option`` says which).
    ProfileError
        A bad profile or ``pushes``.
    ValueError
        A bad planner option.
    """
    _check_dropped(spec)
    s = spec.normalized()
    options, alpha = _planner_config(s)
    try:
        check_trial(s.trial)
    except ValueError as exc:
        raise SpecError(str(exc), "--trial") from None
    model = _model(s, models)
    pushes = parse_pushes(s.pushes) if s.pushes else None
    course = _course(s, pushes)
    return Episode(s, course, model, planner_params(s.sim, model), options, alpha)


def prepare_all(specs: list[EpisodeSpec]) -> list[Episode]:
    """:func:`prepare` of every spec, each model file read once."""
    models: dict[tuple, Any] = {}
    return [prepare(s, models) for s in specs]


def _check_dropped(spec: EpisodeSpec) -> None:
    """Check the QP options of an MPC spec, which :meth:`EpisodeSpec.normalized` drops."""
    if spec.planner != "qp":
        check_qp_options(spec.qp_weights, spec.qp_target)


def _planner_config(s: EpisodeSpec) -> tuple[PlannerOptions, tuple | None]:
    """The checked planner options and ALIP-QP weights of a normalized spec."""
    if s.planner == "mpc":
        check_backend(s.backend)
        from footstep_opt.limits import MAX_HORIZON

        if isinstance(s.horizon, bool) or not 1 <= s.horizon <= MAX_HORIZON:
            raise SpecError(f"must be in 1..{MAX_HORIZON}, got {s.horizon}", "--horizon")
    alpha = check_qp_options(s.qp_weights, s.qp_target)
    options = planner_options(
        s.planner,
        s.horizon,
        s.preset,
        z_target=s.z_target,
        z_bounds=s.z_bounds,
        stones=s.stones,
        beta_base=s.beta_base,
        qp_target=s.qp_target,
    )
    if s.planner not in ("mpc", "qp"):
        raise ValueError(f"unknown planner {s.planner!r} (expected 'mpc' or 'qp')")
    if s.approach not in ("reference", "self"):
        raise ValueError(f"approach must be 'reference' or 'self', got {s.approach!r}")
    return options, alpha


def _model(spec: EpisodeSpec, models: dict[tuple, Any] | None) -> Any:
    """The loop model of ``spec`` (None for the ROM, whose ``--model`` is only checked)."""
    from footstep_opt.sim.calibration import ModelFileError, load_model

    models = {} if models is None else models
    if spec.sim != "mujoco" and spec.model is None:
        return None
    key = (spec.sim == "mujoco", spec.model)
    try:
        if key not in models:
            models[key] = loop_model(spec) if key[0] else load_model(spec.model)
    except ModelFileError as exc:
        raise SpecError(str(exc), "--model") from None
    return models[key] if key[0] else None


def course_for(spec: EpisodeSpec) -> Course:
    """The course of a spec (raises ProfileError for a bad profile or ``pushes``)."""
    return _course(spec, parse_pushes(spec.pushes) if spec.pushes else None)


def _course(spec: EpisodeSpec, pushes: PushSpec | None) -> Course:
    course = make_course(spec.profile, spec.seed, spec.L, spec.W)
    if spec.steps is not None:
        course = course.truncated(min(spec.steps, course.n_stones))
    if pushes is not None:
        course = with_random_pushes(course, pushes, spec.seed)
    return course


def loop_model(spec: EpisodeSpec):
    """The MuJoCo loop's calibrated model of a spec (``spec.model`` or the shipped file;
    :class:`footstep_opt.sim.calibration.LoopModel`), None for the ROM; raises
    ModelFileError. Read once per episode (:func:`prepare`) and handed to
    :func:`planner_params` and :func:`planner_for`."""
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
    ``docs/loops.md``).
    """
    if sim == "rom":
        return ALIPParams()
    if sim == "mujoco":
        from footstep_opt.sim.loop import mujoco_alip_params

        return mujoco_alip_params(model)
    raise ValueError(f"unknown simulator {sim!r} (expected 'rom' or 'mujoco')")


def planner_for(spec: EpisodeSpec, model: Any = None) -> PlannerLike:
    """The planner of a spec without its course, built with its simulator's model
    (:func:`planner_params`; ``model``: the spec's :func:`loop_model` when the caller has
    it already, else read here), with the options checked as :func:`prepare` checks them.
    Raises ValueError for an unknown planner, backend, simulator or option value.
    """
    s = spec.normalized()
    options, alpha = _planner_config(s)
    if model is None:
        model = loop_model(s)
    return build_planner(
        s.planner, s.backend, options, planner_params(s.sim, model), s.approach, model, alpha
    )


def run_spec(
    spec: EpisodeSpec,
    render: str | None = None,
    progress: bool = False,
    ankle_options: dict[str, Any] | None = None,
    planner: PlannerLike | None = None,
    viewer: bool = False,
) -> EpisodeResult:
    """Check, build and run one episode: :func:`run_episode` of :func:`prepare`."""
    return run_episode(
        prepare(spec),
        render=render,
        progress=progress,
        ankle_options=ankle_options,
        planner=planner,
        viewer=viewer,
    )


def run_episode(
    episode: Episode,
    render: str | None = None,
    progress: bool = False,
    ankle_options: dict[str, Any] | None = None,
    planner: PlannerLike | None = None,
    viewer: bool = False,
) -> EpisodeResult:
    """Run one prepared episode in the ROM or MuJoCo loop.

    ``planner`` is the episode's planner when the caller has already built it
    (:meth:`Episode.planner`, as ``run`` does to check the options before any simulation);
    otherwise a fresh one is built here. ``ankle_options`` overrides the ankle strategy's
    ``ankle_band`` and ``cop_limit`` (m, (x, y) each; ``WalkerConfig`` / ``ROMOptions``) for
    studies of those settings. ``render`` (an ``.mp4`` path) and ``viewer`` (MuJoCo's live
    viewer, :mod:`footstep_opt.sim.viewer`) apply to the MuJoCo loop only (ValueError in
    the ROM).
    """
    if episode.spec.sim != "mujoco" and (render or viewer):
        raise ValueError("render and viewer need the MuJoCo loop (sim='mujoco')")
    ankle_kw = dict(ankle_options or {})
    unknown = set(ankle_kw) - {"ankle_band", "cop_limit"}
    if unknown:
        raise ValueError(f"ankle_options: unknown keys {sorted(unknown)}")
    s = episode.spec
    planner = planner or episode.planner()
    perturbation = Perturbation.from_trial(s.sim, s.seed, s.trial)
    if s.sim == "rom":
        from footstep_opt.rom import ROMOptions
        from footstep_opt.rom import run_episode as run_rom_episode

        rom_opts = ROMOptions(ankle_strategy=True, **ankle_kw) if s.ankle else None
        result = run_rom_episode(
            episode.course, planner, s.seed, options=rom_opts, perturbation=perturbation
        )
    else:
        from footstep_opt.sim.loop import MujocoOptions, run_mujoco_episode

        # The calibrated model (footstep-opt calibrate, docs/loops.md): the estimator's DCM
        # coordinates in which the robot walks the planner's ALIP, and the planner's
        # first-step offset (in Episode.planner). No correction of the measured DCM.
        result = run_mujoco_episode(
            episode.course,
            planner,
            s.seed,
            options=MujocoOptions(
                alip=episode.params,
                dcm_height=episode.model.dcm_height,
                walker=replace(MujocoOptions().walker, ankle_strategy=s.ankle, **ankle_kw),
            ),
            render=render,
            progress=progress,
            perturbation=perturbation,
            viewer=viewer,
        )
    result.summary["options"] = s.options_label()
    if s.planner == "qp":
        result.summary["qp_weights"] = s.qp_weights
        result.summary["qp_target"] = s.qp_target
        result.summary["qp_alpha"] = list(episode.qp_alpha)
    return result
