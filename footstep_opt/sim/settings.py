"""Settings of the MuJoCo loop, in one place.

:class:`LoopSettings` holds the controller settings the loop was tuned at (and its
calibrated model depends on); :data:`LOOP` is the instance the loop runs with. They are
applied to the walker's :class:`WalkerConfig` and the whole-body QP's :class:`WBCGains`
(:meth:`LoopSettings.walker_config`, :meth:`LoopSettings.wbc_gains`), whose other fields
keep the controller defaults defined here. The settings were chosen by the study script
``controller_settings.py``; docs/decisions.md records the candidates and the measurements.
``footstep-opt calibrate`` writes :func:`loop_settings` into the model file, and
:func:`settings_mismatch` compares a model file with the running loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from footstep_opt.alip import ANKLE_BAND, COP_LIMIT


@dataclass(frozen=True)
class LoopSettings:
    """The MuJoCo loop's controller settings (see the attributes' documentation)."""

    com_height: float = 0.85
    """CoM height held by the walker (``WalkerConfig.com_height``), m. Lower than the 0.9 m
    standing default: at L = 0.5 m (1 m/s) the 0.9 m posture straightens the stance leg, the
    stance foot rolls and the swing foot lags (falls); 0.85 m walks L = 0.2-0.5 m. Chosen on
    flat ground and Profile II tuning seeds 1000-1009 among 0.80, 0.85 and 0.90 m, see
    docs/decisions.md."""

    swing_follow: float = 1.0
    """``WalkerConfig.swing_follow``: the swing foot leaves with the CoM velocity. Starting
    the swing quintic at rest in the world left the trailing leg of a long or fast step
    behind a body moving at ~1 m/s: its knee reached the straight limit, the WBC (which does
    not model joint limits) saturated the knee in extension and lifted the pelvis 7-10 cm,
    then the stance knee straightened and the swing foot could not reach the ground. Chosen
    on flat ground and Profile II tuning seeds 1000-1009 (1.0 against 0.5), see
    docs/decisions.md."""

    height_weight: float = 300.0
    """``WBCGains.height_w``: the weight of the pelvis-height task against the swing (100)
    and torso (100) tasks. Chosen on flat ground and Profile II tuning seeds 1000-1009, with
    and without pushes, among 100, 300, 1000 and 3000, see docs/decisions.md."""

    swing_weight: float = 100.0
    """``WBCGains.swing_w`` of the position rows (the rotation rows stay 30): the swing-foot
    task's weight against the pelvis height and the torso; the controller default. Measured
    against 30, 50, 300 and 1000 on flat ground and Profile II tuning seeds 1000-1009 (and
    on the pushed seeds 1000-1059, where 100 and 1000 tie and 100 is kept for its smaller
    residual), see docs/decisions.md. Not recorded in model files."""

    swing_frame: str = "world"
    """``WBCGains.swing_frame``: the frame of the swing-foot position task (``"world"`` or
    ``"pelvis"``). Chosen on flat ground and Profile II tuning seeds 1000-1009, see
    docs/decisions.md."""

    arms: str = "actuated"
    """The robot's arms (:data:`~footstep_opt.sim.model.ARM_MODES`): ``"fixed"``, one rigid
    body each (the packaged model), or ``"actuated"``, Digit's four arm joints per arm with
    their motors, held by the whole-body QP's arm posture task and free for its
    angular-momentum task. Chosen together with :attr:`angmom_weight` on flat ground and
    Profile II tuning seeds 1000-1009, see docs/decisions.md."""

    angmom_weight: float = 0.3
    """``WBCGains.angmom_w``: the weight of the centroidal angular-momentum task (x, y; 0:
    off). Chosen with the actuated arms on flat ground and Profile II tuning seeds
    1000-1009, see docs/decisions.md."""

    swing_xy_end: float = 1.0
    """``WalkerConfig.swing_xy_end``: the phase at which the swing foot's horizontal
    reference reaches its target (1: at the planned touchdown). Chosen on flat ground and
    Profile II tuning seeds 1000-1009, see docs/decisions.md."""

    stance_load: float = 0.0
    """``WalkerConfig.stance_load``: the stance foot's least normal force in single support,
    a fraction of the weight. Chosen on flat ground and Profile II tuning seeds 1000-1009,
    see docs/decisions.md."""

    def walker_config(self) -> WalkerConfig:
        """The walker's configuration at these settings (the other fields: defaults)."""
        return WalkerConfig(
            com_height=self.com_height,
            swing_follow=self.swing_follow,
            stance_load=self.stance_load,
            swing_xy_end=self.swing_xy_end,
        )

    def wbc_gains(self) -> WBCGains:
        """The whole-body QP's gains at these settings: the controller defaults with the
        pelvis-height weight, the swing task's position weights and frame and the
        angular-momentum weight of these settings."""
        g = WBCGains(
            height_w=self.height_weight,
            swing_frame=self.swing_frame,
            angmom_w=self.angmom_weight,
        )
        g.swing_w[:3] = self.swing_weight
        return g


LOOP = LoopSettings()
"""The settings the MuJoCo loop runs with (read whenever its options are built; a study
replaces it with ``dataclasses.replace(LOOP, ...)``)."""


@dataclass
class WalkerConfig:
    """Walker timing and thresholds.

    Attributes
    ----------
    t_settle : float
        Double-support settling time before the weight shift, s.
    t_shift : float
        Duration of the CoM shift towards the first stance foot, s.
    t_unload : float
        Hold after the shift during which the first swing foot is unloaded, s.
    shift_offset : float
        Final CoM offset from the first stance foot towards the other foot, m.
    first_swing : int
        Swing side of the first step (+1: left foot swings first).
    stance_width : float
        Standing distance between the foot centres, m.
    com_height : float
        Standing CoM height, m (sets the pelvis height target).
    planner_period : float
        Planner call period in step time, s.
    apex : float
        Swing apex height, m.
    td_slope : float
        ``dz/dtau`` of the swing foot at touchdown, m per unit phase (see
        :class:`~footstep_opt.sim.swing.SwingTrajectory`); -0.15 is 0.3 m/s at T = 0.5 s;
        30 ms before touchdown the foot is then about 1 cm above the floor, so a late
        extension of ``T`` slows the descent instead of landing early.
    td_depth : float
        The swing target ends this far below the ground, m.
    late_descent_speed : float
        When ``tau > 1`` without touchdown the swing foot target descends at this speed, m/s.
    late_replan : float
        No planner call between the planned touchdown time ``T`` and ``T + late_replan``
        (s): a touchdown a few ms late must not meet a call that pushes ``T`` out (the MPC
        keeps ``T >= t + 40 ms``); a foot still in the air after that is re-planned.
    swing_follow : float
        The swing foot's desired horizontal velocity at lift-off is ``swing_follow`` times
        the CoM velocity (dimensionless; 0: the quintic starts at rest in the world). At
        rest, the foot left behind by a fast body stretches the trailing leg to its
        straight-knee limit; the QP, which does not know the limit, then lifts the pelvis.
    long_step, long_step_drop, long_step_drop_max, long_step_tc : float
        Pelvis lowering on long steps: while the current plan's forward step
        ``|u_x| = |touchdown_x - stance_x|`` exceeds ``long_step`` (m), the pelvis height
        target is lowered by ``long_step_drop * (|u_x| - long_step)`` (dimensionless factor),
        at most ``long_step_drop_max`` (m), through a first-order filter of time constant
        ``long_step_tc`` (s). More knee bend keeps the trailing swing leg away from full
        extension at lift-off (there the foot can only be lifted by raising the pelvis, and
        the stance knee then straightens before touchdown). 0 disables it.
    plan_lock : float
        Plan lock, s: no planner call when the step time is within ``plan_lock`` of the
        latest planned touchdown time (``t > T - plan_lock``); the swing foot keeps the
        last target and duration. Late re-plans (target moving ~0.1 m, T shortened in
        the last 100 ms) cannot be followed by the swing foot. 0 disables the lock.
    swing_xy_end : float
        Phase at which the swing foot's horizontal reference reaches the touchdown target
        (:class:`~footstep_opt.sim.swing.SwingTrajectory`'s ``xy_end``; 1: at the planned
        touchdown, the paper's swing).
    max_step_time : float
        A step longer than this is a failure, s.
    fall_height : float
        Pelvis height above the walking surface (``DigitModel.ground_z``) below which the
        robot has fallen, m.
    fall_tilt : float
        Pelvis tilt (angle between its z axis and the vertical) beyond which the robot has
        fallen, rad.
    log_every : int
        Log one sample every ``log_every`` ticks.
    ankle_strategy : bool
        Use the stance ankle when stepping cannot keep the DCM near the planner's target
        (:func:`footstep_opt.alip.ankle_cop_offset`): the stance foot's centre of pressure
        is moved by up to ``cop_limit`` from the sole centre. False: zero stance-ankle
        torque (the ALIP assumption, the paper's underactuated ankle).
    stance_load : float
        Lower bound on the stance foot's normal force in single support, as a fraction of
        the robot's weight (0: only ``f_z >= 0``). Keeps the whole-body QP from trading the
        stance contact for the swing task on fast long steps.
    ankle_band : (float, float)
        Dead band (x, y) of the ankle strategy on the predicted touchdown DCM error, m.
    cop_limit : (float, float)
        Largest CoP offset (x, y) from the sole centre, m (the sole half sizes are 0.1175 x
        0.04 m; the WBC's support polygon is 0.9 of that).
    """

    t_settle: float = 0.3
    t_shift: float = 1.5
    t_unload: float = 0.3
    shift_offset: float = 0.03
    first_swing: int = 1
    stance_width: float = 0.28
    com_height: float = 0.9
    planner_period: float = 0.04
    apex: float = 0.1
    td_slope: float = -0.15
    td_depth: float = 0.0
    late_descent_speed: float = 0.3
    late_replan: float = 0.02
    plan_lock: float = 0.08
    swing_xy_end: float = 1.0
    max_step_time: float = 1.5
    fall_height: float = 0.55
    fall_tilt: float = 0.6
    log_every: int = 10
    swing_follow: float = 0.0
    long_step: float = 0.45
    long_step_drop: float = 0.0
    long_step_drop_max: float = 0.05
    long_step_tc: float = 0.1
    ankle_strategy: bool = False
    stance_load: float = 0.0
    ankle_band: tuple[float, float] = ANKLE_BAND
    cop_limit: tuple[float, float] = COP_LIMIT


@dataclass
class WBCGains:
    """Task gains (Kp in 1/s^2, Kd in 1/s) and weights (dimensionless)."""

    torso_kp: float = 400.0
    torso_kd: float = 40.0
    torso_w: np.ndarray = field(default_factory=lambda: np.array([100.0, 100.0, 30.0]))
    height_kp: float = 400.0
    height_kd: float = 40.0
    height_w: float = 100.0
    com_kp: float = 100.0
    com_kd: float = 20.0
    com_w: float = 100.0
    swing_kp: float = 1000.0
    swing_kd: float = 60.0
    swing_w: np.ndarray = field(
        default_factory=lambda: np.array([100.0, 100.0, 100.0, 30.0, 30.0, 30.0])
    )
    swing_rot_kp: float = 400.0
    swing_rot_kd: float = 40.0
    swing_frame: str = "world"
    """Frame of the swing-foot position task: ``"world"`` (the foot's world acceleration)
    or ``"pelvis"`` (the foot's acceleration relative to the pelvis origin, world axes:
    the pelvis's own translational acceleration does not count towards the task, so the QP
    cannot move the body to move the foot; the feedforward subtracts the previous tick's
    planned pelvis acceleration). The feedback error is the same in both (world error)."""
    angmom_w: float = 0.0
    """Weight of the centroidal angular-momentum task on the x and y axes (0: off, the
    controller's default; the MuJoCo loop sets :attr:`LoopSettings.angmom_weight`). The task
    asks for ``k_dot = -angmom_kd k`` (``k``: the robot's angular momentum about its CoM,
    ``mj_angmomMat``, kg m^2/s; ``k_dot`` from the matrix's change over the last tick), so
    the QP damps the momentum that the ALIP leaves out, against the other tasks."""
    angmom_kd: float = 10.0
    """Damping rate of the angular-momentum task, 1/s (0.1 s time constant; set a priori,
    not tuned; the MuJoCo loop runs the task at :attr:`LoopSettings.angmom_weight`)."""
    posture_kp: float = 50.0
    posture_kd: float = 10.0
    posture_w: float = 0.05
    arm_kp: float = 100.0
    arm_kd: float = 20.0
    arm_w: float = 1.0
    """Posture task of actuated arms (``DigitModel.arm_dofs``; none with fixed arms): the
    arms held at their nominal pose, 20 times the legs' posture weight so that they stay
    there unless a task (the angular-momentum task) asks for them. Set a priori."""
    reg_qdd: float = 1e-4
    reg_f: float = 1e-6


SETTINGS_BEFORE_RECORDS: dict[str, float | str] = {
    "loop_swing_frame": "world",
    "loop_swing_xy_end": 1.0,
    "loop_angmom_weight": 0.0,
    "loop_arms": "fixed",
}
"""Loop settings added after the first model files: a file without the record was
calibrated before the option existed, so at the value that reproduces the loop as it was."""


def loop_settings() -> dict[str, float | str]:
    """The controller settings of the MuJoCo loop (:data:`LOOP`) that its calibrated model
    depends on.

    ``footstep-opt calibrate`` writes them into the model file's ``[fit]`` (``loop_*``
    keys); :func:`settings_mismatch` compares a model file with the running loop.
    """
    s = LOOP
    return {
        "loop_com_height_m": float(s.com_height),
        "loop_swing_follow": float(s.swing_follow),
        "loop_height_weight": float(s.height_weight),
        "loop_stance_load": float(s.stance_load),
        "loop_swing_frame": str(s.swing_frame),
        "loop_swing_xy_end": float(s.swing_xy_end),
        "loop_angmom_weight": float(s.angmom_weight),
        "loop_arms": str(s.arms),
    }


def settings_mismatch(model: Any) -> list[str]:
    """The loop settings that differ from those ``model`` was calibrated at.

    ``model``: a :class:`~footstep_opt.sim.calibration.LoopModel`. A record missing from the
    file counts as :data:`SETTINGS_BEFORE_RECORDS`' value, or, for the first four, is not
    checked (a file written before any record existed gives an empty list for them).
    """
    fit = getattr(model, "fit", {}) or {}
    out = []
    for k, v in loop_settings().items():
        was = fit.get(k, SETTINGS_BEFORE_RECORDS.get(k))
        if was is None:
            continue
        if isinstance(v, str) or isinstance(was, str):
            same = str(was) == str(v)
        else:
            same = math.isclose(float(was), v, rel_tol=1e-9, abs_tol=1e-12)
        if not same:
            out.append(f"{k} = {was} in the model file, {v} in the loop")
    return out
