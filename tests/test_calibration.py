"""The MuJoCo loop's calibrated model: file, fit, and the shipped file against a re-run."""

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from footstep_opt.alip import GRAVITY
from footstep_opt.cli import main
from footstep_opt.sim.calibration import (
    MASS,
    PHASE_GRID,
    LoopModel,
    ModelFileError,
    StepSample,
    fit_step_model,
    load_model,
    residuals,
    write_model,
)


def synthetic(model: LoopModel, n: int, seed: int = 0) -> list[StepSample]:
    """Steps whose every planner call obeys ``model`` exactly (random states)."""
    rng = np.random.default_rng(seed)
    k = 1.0 / (MASS * np.sqrt(GRAVITY * np.asarray(model.dcm_height)))
    out = []
    for i in range(n):
        side = 1 if i % 2 else -1
        T = rng.uniform(0.4, 0.6)
        t = np.arange(0.0, T - 0.08 + 1e-9, 0.04)
        u = np.array([rng.uniform(0.1, 0.45), side * 0.28 + rng.uniform(-0.05, 0.05)])
        z_next = rng.normal([0.07, -side * 0.05], 0.02)
        L_next = rng.normal(0, 10, 2)
        c_next = z_next - k * L_next
        z_t = np.array(
            [
                np.exp(-model.lam * (T - tt))
                * (z_next + (1 - model.u_gain(tt / T)) * u - model.offset(tt / T, side))
                for tt in t
            ]
        )
        L = rng.normal(0, 10, (len(t), 2))
        out.append(StepSample(t, z_t - k * L, L, c_next, L_next, T, u, side))
    return out


TRUE = LoopModel(
    alip_height=0.86,
    dcm_height=(0.88, 0.99),
    offset_phase=PHASE_GRID,
    offset_x=tuple(0.01 * math.sin(4 * t) for t in PHASE_GRID),
    offset_y=tuple(-0.015 * t for t in PHASE_GRID),
    gain_x=tuple(-0.1 * t for t in PHASE_GRID),
    gain_y=tuple(0.05 * math.sin(5 * t) for t in PHASE_GRID),
)


def test_fit_recovers_a_known_model():
    samples = synthetic(TRUE, 40)
    assert np.max(np.abs(residuals(samples, TRUE, starts_only=False))) < 1e-12
    m, stats = fit_step_model(samples)
    assert m.alip_height == pytest.approx(TRUE.alip_height, abs=1e-4)
    assert m.dcm_height == pytest.approx(TRUE.dcm_height, abs=1e-4)
    used = [j for j, p in enumerate(PHASE_GRID) if p <= 0.8]  # calls up to T - 80 ms
    assert np.allclose(np.array(m.offset_x)[used], np.array(TRUE.offset_x)[used], atol=1e-6)
    assert np.allclose(np.array(m.offset_y)[used], np.array(TRUE.offset_y)[used], atol=1e-6)
    assert np.allclose(np.array(m.gain_x)[used], np.array(TRUE.gain_x)[used], atol=1e-5)
    assert np.allclose(np.array(m.gain_y)[used], np.array(TRUE.gain_y)[used], atol=1e-5)
    assert max(stats["residual_rms_m"]) < 1e-6
    assert m.offset(0.0, 1)[0] == 0.0  # the step-to-step map is the ALIP's


def test_model_file_round_trip_and_errors(tmp_path):
    kw = {**TRUE.__dict__, "fit": {"steps": 3}, "placement_margin": (0.0021, 0.0043)}
    p = write_model(tmp_path / "m.toml", LoopModel(**kw))
    m = load_model(p)
    assert m.alip_height == pytest.approx(TRUE.alip_height, abs=1e-6)
    assert m.offset(0.13, -1) == pytest.approx(TRUE.offset(0.13, -1), abs=1e-6)
    assert m.placement_margin == pytest.approx((0.0021, 0.0043), abs=1e-9)
    assert m.fit == {"steps": 3}
    bad = tmp_path / "bad.toml"
    for text, field in [
        ("[model]\ndcm_height_m = [0.9, 0.9]\n", "alip_height_m"),
        ("[model]\nalip_height_m = 0.9\ndcm_height_m = [0.9]\n", "dcm_height_m"),
        ("[model]\nalip_height_m = 0.9\ndcm_height_m = [0.9, 0.9]\noffset_phase = [0, 1]\n"
         "offset_x_m = [0.0]\n",
         "offset_"),
        ("[model]\nalip_height_m = 0.9\ndcm_height_m = [0.9, 0.9]\n"
         "placement_margin_m = [0.01, -0.001]\n",
         "placement_margin_m"),
        ("alip_height_m = 0.9\n", "[model]"),
        ("[model\n", "invalid TOML"),
    ]:  # fmt: skip
        bad.write_text(text)
        with pytest.raises(ModelFileError, match=field.replace("[", r"\[")):
            load_model(bad)


def test_a_model_without_margin_reads_as_zero(tmp_path):
    bad = tmp_path / "old.toml"
    bad.write_text("[model]\nalip_height_m = 0.9\ndcm_height_m = [0.9, 0.9]\n")
    assert load_model(bad).placement_margin == (0.0, 0.0)
    assert load_model(bad).residual_rms == (0.0, 0.0)  # no [fit] table: no tube


def test_residual_rms_is_the_fit_s():
    m = load_model()
    assert m.residual_rms == tuple(m.fit["residual_rms_m"])
    assert all(0 < r < 0.05 for r in m.residual_rms)
    for bad in ("x", [1.0], [float("nan"), 0.0], [-0.01, 0.0]):
        assert LoopModel(0.9, (0.9, 0.9), fit={"residual_rms_m": bad}).residual_rms == (0, 0)


def test_placement_margin_shrinks_the_stone_boxes_only():
    from footstep_opt.planner import MPCPlanner
    from footstep_opt.terrain import make_course
    from footstep_opt.types import PlannerInput

    course = make_course("II", 0)
    xi = np.array([0.08, 0.04])
    boxes = {}
    for margin in ((0.0, 0.0), (0.003, 0.005)):
        pl = MPCPlanner("ipopt", step_model=LoopModel(0.82, (0.9, 0.95), placement_margin=margin))
        pl.reset(course)
        s = course.approach_steps - 2  # two approach steps, then stones
        inst = pl.build_instance(PlannerInput(s, 0.0, course.targets[s - 1].center, xi, 1))
        boxes[margin] = 0.5 * (inst.u_max - inst.u_min)
    a, b = boxes[(0.0, 0.0)], boxes[(0.003, 0.005)]
    np.testing.assert_allclose(a[:2], b[:2])  # approach boxes: unchanged
    np.testing.assert_allclose(a[2:] - b[2:], np.tile([0.003, 0.005], (2, 1)), atol=1e-12)
    np.testing.assert_allclose(a[2:], np.tile([0.1, 0.05], (2, 1)), atol=1e-12)


def test_placement_margin_fit_is_the_stated_quantile():
    from footstep_opt.experiments.calibrate import TRACK_QUANTILE, placement_margin_fit

    rng = np.random.default_rng(3)
    e = rng.normal(0.0, [0.001, 0.002], (400, 2))
    m, stats = placement_margin_fit(e)
    assert m == pytest.approx(tuple(np.quantile(np.abs(e), TRACK_QUANTILE, axis=0)))
    assert stats["placement_steps"] == 400
    assert placement_margin_fit(np.zeros((0, 2)))[0] == (0.0, 0.0)


@pytest.mark.parametrize(
    "cmd",
    [
        ["run", "--sim", "mujoco"],
        ["sweep", "--sim", "mujoco", "--seeds", "0:1"],
        ["compare", "--sim", "mujoco", "--no-video"],
        ["paper", "--sim", "mujoco"],
    ],
)
def test_model_option_errors_are_one_line(cmd, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[model]\nalip_height_m = 'x'\n")
    assert main([*cmd, "--model", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --model:") and "alip_height_m" in err and "\n" not in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_shipped_model_is_calibrate_output():
    m = load_model()
    f = m.fit
    assert f["seed"] == 0 and f["steps"] >= 30
    # the planner's predictions the model makes are good to about a centimetre
    assert max(f["residual_rms_m"]) < 0.015 and max(f["planner_call_rms_m"]) < 0.015
    assert 0.6 < m.alip_height < 1.3
    # the placement margin: fitted from the pushed tracking walks, a few millimetres
    assert f["placement_steps"] >= 60 and 0.0 < max(m.placement_margin) < 0.02
    # ... at the loop's own controller settings (the model depends on the gait)
    from footstep_opt.sim.settings import SETTINGS_BEFORE_RECORDS, loop_settings, settings_mismatch

    assert set(loop_settings()) - set(SETTINGS_BEFORE_RECORDS) <= set(f)
    assert settings_mismatch(m) == []


def test_a_model_calibrated_at_other_loop_settings_warns(tmp_path, monkeypatch):
    import footstep_opt.sim.settings as settings
    from footstep_opt.experiments.spec import EpisodeSpec, loop_model

    path = write_model(tmp_path / "m.toml", load_model())
    spec = EpisodeSpec(sim="mujoco", profile="flat", model=str(path))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop_model(spec)  # the loop as calibrated: silent
    monkeypatch.setattr(settings, "LOOP", replace(settings.LOOP, height_weight=600.0))
    with pytest.warns(UserWarning, match="loop_height_weight"):
        loop_model(spec)
    # an option added after the file was written counts at the value it was written with:
    # a file without the arms' record was calibrated with fixed arms
    monkeypatch.setattr(settings, "LOOP", replace(settings.LOOP, height_weight=300.0))
    model = load_model()
    fit = {k: v for k, v in model.fit.items() if k != "loop_arms"}
    older = write_model(tmp_path / "older.toml", replace(model, fit=fit))
    spec = EpisodeSpec(sim="mujoco", profile="flat", model=str(older))
    monkeypatch.setattr(settings, "LOOP", replace(settings.LOOP, arms="actuated"))
    with pytest.warns(UserWarning, match="loop_arms = fixed in the model file, actuated"):
        loop_model(spec)
    monkeypatch.setattr(settings, "LOOP", replace(settings.LOOP, arms="fixed"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop_model(spec)  # the loop as calibrated again: silent
    # a file written before the records existed is not second-guessed on the first four,
    # and counts at the late options' first values (fixed arms, no momentum task)
    old = tmp_path / "old.toml"
    old.write_text("[model]\nalip_height_m = 0.9\ndcm_height_m = [0.9, 0.9]\n")
    monkeypatch.setattr(settings, "LOOP", replace(settings.LOOP, angmom_weight=0.0))
    assert settings.settings_mismatch(load_model(old)) == []
    monkeypatch.setattr(settings, "LOOP", replace(settings.LOOP, angmom_weight=0.3))
    assert settings.settings_mismatch(load_model(old)) == [
        "loop_angmom_weight = 0.0 in the model file, 0.3 in the loop"
    ]


@pytest.mark.closed_loop
@pytest.mark.slow
def test_a_short_recalibration_lands_on_the_shipped_model():
    """Another seed, one walk of 24 steps, one round from the shipped model: within the
    tolerances the shipped file states."""
    from footstep_opt.experiments.calibrate import calibrate, compare_models

    shipped = load_model()
    m, stats = calibrate(seed=7, steps=24, episodes=1, iterations=1, prior=shipped, track_walks=2)
    d = compare_models(m, shipped)
    f = shipped.fit
    assert d["alip_height_m"] <= f["tolerance_alip_height_m"], d
    assert d["dcm_height_m"] <= f["tolerance_dcm_height_m"], d
    assert d["offset_m"] <= f["tolerance_offset_m"], d
    assert d["placement_margin_m"] <= f["tolerance_placement_margin_m"], d
