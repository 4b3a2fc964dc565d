"""Studies behind the documented decisions and results, run from the repository root as
``python -m footstep_studies.NAME`` (each module's docstring says what it measures, how to
run it and which docs page it feeds).

Settings and options (docs/decisions.md)
    :mod:`~footstep_studies.controller_settings` (the MuJoCo walker's settings),
    :mod:`~footstep_studies.planner_settings` (planner options on the robot, not kept),
    :mod:`~footstep_studies.planner_beta` and :mod:`~footstep_studies.plot_beta` (the step
    weight base), :mod:`~footstep_studies.ankle_band` (the ankle strategy's band and CoP
    limit), :mod:`~footstep_studies.study_table` (episode-by-episode comparison of study
    rows).
The ALIP-QP baseline (docs/baseline.md)
    :mod:`~footstep_studies.qp_candidates` (the tuning objective on hand-run candidates),
    :mod:`~footstep_studies.qp_failure_stats` (success and failing stone per variant).
Results (docs/results.md)
    ``rom_study.sh`` (the reduced-order study) with :mod:`~footstep_studies.plot_horizon`,
    ``mujoco_study.sh`` (every MuJoCo result; ``push_no150.toml``: the push test without its
    -150 N push), :mod:`~footstep_studies.residual_table`,
    :mod:`~footstep_studies.rom_reach_audit`, :mod:`~footstep_studies.field_footprints`
    (the footprint figure of a stone field), :mod:`~footstep_studies.kill_resume` (sweeps
    under crashes).
The loops (docs/loops.md)
    :mod:`~footstep_studies.loop_speed` (real-time factor against another code tree),
    :mod:`~footstep_studies.tick_profile` (where a tick goes),
    :mod:`~footstep_studies.wbc_qp_bench` (the whole-body QP's solvers on logged QPs),
    :mod:`~footstep_studies.arm_clearance` (the arms' contact pairs),
    :mod:`~footstep_studies.residual_floor` (the model residual),
    :mod:`~footstep_studies.trial_agreement` (do perturbed trials keep trial 0's outcome?).
Recoverability of pushes (docs/recovery.md)
    :mod:`~footstep_studies.push_recovery_tuning` (planner settings on the pushed tuning
    courses, judged by the recoverability oracle).
The command line (docs/cli.md, docs/outputs.md)
    :mod:`~footstep_studies.hostile_inputs` (generated hostile inputs: tracebacks, hangs,
    files lost), :mod:`~footstep_studies.horizon_limit` (failed planner calls against N:
    the horizon limit).
Reproducing (docs/reproducing.md)
    :mod:`~footstep_studies.same_episodes` (two sets of outputs: the same simulation?).
"""
