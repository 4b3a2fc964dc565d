"""Trials: the seeded perturbation of an episode's initial state, its place in sweep keys
and rows, the aggregate's rate statistics and the ``--trial`` / ``--trials`` options."""

import csv
import math
from dataclasses import replace

import numpy as np
import pytest

from footstep_opt.analysis.figures import wilson_interval
from footstep_opt.cli import main
from footstep_opt.closed_loop import (
    MAX_TRIALS,
    MUJOCO_PELVIS_OFFSET_M,
    MUJOCO_PELVIS_VELOCITY_MPS,
    ROM_POSITION_OFFSET_M,
    ROM_VELOCITY_OFFSET_MPS,
    Perturbation,
)
from footstep_opt.experiments.spec import EpisodeSpec, SpecError, prepare, prepare_all, run_episode
from footstep_opt.experiments.sweep import (
    ROW_FIELDS,
    _row_key,
    aggregate,
    check_trials,
    expand,
    format_aggregate,
    run_sweep,
)


def _norm(v) -> float:
    return math.hypot(*v)


# --- the perturbation ------------------------------------------------------------------


def test_trial_0_is_no_perturbation_and_others_have_the_stated_magnitudes():
    assert Perturbation.from_trial("rom", 5, 0) is None
    assert Perturbation.from_trial("mujoco", 5, 0) is None
    for sim, a_p, a_v in (
        ("rom", ROM_POSITION_OFFSET_M, ROM_VELOCITY_OFFSET_MPS),
        ("mujoco", MUJOCO_PELVIS_OFFSET_M, MUJOCO_PELVIS_VELOCITY_MPS),
    ):
        ps = [Perturbation.from_trial(sim, 5, t) for t in range(1, 40)]
        for p in ps:
            assert _norm(p.position) == pytest.approx(a_p, rel=1e-12)
            assert _norm(p.velocity) == pytest.approx(a_v, rel=1e-12)
        # independent directions: spread over the circle, no two trials alike
        angles = np.array([math.atan2(p.position[1], p.position[0]) for p in ps])
        assert len({round(a, 9) for a in angles}) == len(ps)
        assert np.ptp(np.cos(angles)) > 1.5 and np.ptp(np.sin(angles)) > 1.5
    assert ROM_POSITION_OFFSET_M == 1e-3 and MUJOCO_PELVIS_VELOCITY_MPS == 5e-3


def test_perturbation_is_reproducible_and_depends_on_seed_and_trial():
    a = Perturbation.from_trial("rom", 7, 3)
    assert a == Perturbation.from_trial("rom", 7, 3)
    assert a != Perturbation.from_trial("rom", 7, 4)
    assert a != Perturbation.from_trial("rom", 8, 3)
    # the same directions in both loops, scaled to each loop's magnitudes
    m = Perturbation.from_trial("mujoco", 7, 3)
    assert np.allclose(np.array(m.position) / MUJOCO_PELVIS_OFFSET_M, np.array(a.position) / 1e-3)


@pytest.mark.parametrize("bad", [-1, MAX_TRIALS, 1.5, "1", True])
def test_bad_trial_numbers_are_refused(bad):
    with pytest.raises(ValueError, match="trial"):
        Perturbation.from_trial("rom", 0, bad)
    with pytest.raises(SpecError) as exc:
        prepare(EpisodeSpec(steps=2, trial=bad))
    assert exc.value.option == "--trial"


def test_rom_initial_state_moves_com_and_dcm_by_the_stated_magnitude():
    from footstep_opt.rom import ROMSimulator

    sim = ROMSimulator()
    course = prepare(EpisodeSpec(steps=2)).course
    s0 = sim.initial_state(course)
    assert np.array_equal(s0, sim.initial_state(course, None))
    p = Perturbation.from_trial("rom", 0, 1)
    s1 = sim.initial_state(course, p)
    assert np.allclose(s1[0:2] - s0[0:2], p.position, atol=1e-15)
    # velocity from the angular momentum: L_x = -m H v_y, L_y = m H v_x
    mh = sim.params.mass * sim.params.height
    assert np.allclose([s1[3] / mh, -s1[2] / mh], p.velocity, atol=1e-15)
    dz = sim.dcm(s1) - sim.dcm(s0)
    assert np.allclose(dz, np.array(p.position) + np.array(p.velocity) / sim.params.lam)


# --- closed loops -------------------------------------------------------------------------


def _rom_outcome(res):
    s = res.summary
    steps = [(r.touchdown_x, r.touchdown_y, r.actual_T, r.z0_x, r.z0_y) for r in res.steps]
    return s["completed"], s["failure"], s["rmse_m"], steps, res.trace["com"]


@pytest.mark.closed_loop
def test_rom_trial_0_is_bit_identical_and_trials_are_reproducible():
    from footstep_opt.rom import run_episode as rom_episode

    spec = EpisodeSpec(profile="II", steps=4, backend="sqp-osqp", seed=3)
    ep = prepare(spec)
    # the loop called as before trials existed (no perturbation argument)
    direct = rom_episode(ep.course, ep.planner(), spec.seed)
    t0 = run_episode(prepare(replace(spec, trial=0)))
    a, b = _rom_outcome(direct), _rom_outcome(t0)
    assert a[:4] == b[:4] and np.array_equal(a[4], b[4])
    assert t0.summary["trial"] == 0 and direct.summary["trial"] == 0
    t1 = run_episode(prepare(replace(spec, trial=1)))
    t1b = run_episode(prepare(replace(spec, trial=1)))
    c, d = _rom_outcome(t1), _rom_outcome(t1b)
    assert c[:4] == d[:4] and np.array_equal(c[4], d[4])
    assert t1.summary["trial"] == 1
    p = Perturbation.from_trial("rom", 3, 1)
    # the trace starts at the initial state: the CoM moved by exactly the offset
    assert np.allclose(c[4][0] - a[4][0], p.position, atol=1e-12)
    assert c[3] != a[3]  # and the episode differs from trial 0


def _mujoco_start(ticks=150, **kw):
    """qpos, qvel of the first ``ticks`` ticks of a MuJoCo episode (standing start)."""
    from footstep_opt.sim.loop import MujocoOptions, run_mujoco_episode

    ep = prepare(EpisodeSpec(sim="mujoco", profile="II", planner="qp", steps=1))
    qs, vs = [], []

    class Stop(Exception):
        pass

    def hook(w):
        qs.append(w.dm.data.qpos.copy())
        vs.append(w.dm.data.qvel.copy())
        if len(qs) >= ticks:
            raise Stop

    opts = MujocoOptions(alip=ep.params, dcm_height=ep.model.dcm_height)
    with pytest.raises(Stop):
        run_mujoco_episode(ep.course, ep.planner(), 0, options=opts, tick_hook=hook, **kw)
    return np.array(qs), np.array(vs)


@pytest.mark.closed_loop
def test_mujoco_trial_0_is_bit_identical_and_a_trial_moves_the_standing_robot():
    q_none, v_none = _mujoco_start()
    q0, v0 = _mujoco_start(perturbation=Perturbation.from_trial("mujoco", 0, 0))
    assert np.array_equal(q_none, q0) and np.array_equal(v_none, v0)
    p = Perturbation.from_trial("mujoco", 0, 2)
    q1, v1 = _mujoco_start(perturbation=p)
    q1b, _ = _mujoco_start(perturbation=p)
    assert np.array_equal(q1, q1b)  # reproducible
    # after one tick the pelvis is offset by the trial's position (plus v dt, 5 um) ...
    d = q1[0, 0:2] - q0[0, 0:2]
    assert _norm(d - np.array(p.position)) < 2e-5
    assert _norm(v1[0, 0:2] - v0[0, 0:2]) > 0.5 * MUJOCO_PELVIS_VELOCITY_MPS
    # ... and the controller keeps the standing robot where it was moved to
    assert 0.5e-3 < _norm(q1[-1, 0:2] - q0[-1, 0:2]) < 2e-3


# --- sweeps -------------------------------------------------------------------------------


def test_trial_0_keeps_the_resume_key_and_the_spec_columns():
    spec = EpisodeSpec(profile="II", steps=4, backend="sqp-osqp")
    key = spec.key()
    assert replace(spec, trial=0).key() == key
    assert all(k != "trial" for k, _ in key)
    assert replace(spec, trial=2).key() != key
    assert ("trial", "2") in replace(spec, trial=2).key()
    # a row written before trials existed (no trial column) is trial 0
    row = {f"spec_{k}": "" if v is None else str(v) for k, v in spec.__dict__.items()}
    old = {k: v for k, v in row.items() if k not in ("spec_trial", "spec_extra")}
    assert _row_key(old) == key
    assert _row_key({**old, "trial": "0"}) == key
    assert _row_key({**old, "trial": "2"}) == replace(spec, trial=2).key()
    assert "trial" in ROW_FIELDS and "spec_trial" not in ROW_FIELDS


def test_expand_runs_every_trial_and_trial_0_is_the_old_list():
    base = EpisodeSpec(steps=3)
    old = expand(base, [0, 1], planner=["mpc", "qp"], profile=["II"])
    new = expand(base, [0, 1], trials=3, planner=["mpc", "qp"], profile=["II"])
    assert len(new) == 3 * len(old)
    assert [s for s in new if s.trial == 0] == old
    cases = expand(base, [0], trials=2, profile=["I"])
    assert len(cases) == 12 and {s.trial for s in cases} == {0, 1}
    for bad in (0, -1, MAX_TRIALS + 1, 2.0):
        with pytest.raises(ValueError, match="trials"):
            check_trials(bad)


@pytest.mark.closed_loop
def test_sweep_with_trials_resumes_an_old_file(tmp_path):
    """An ``episodes.csv`` written before trials (no ``trial`` column): its rows are trial 0
    and are not run again; the new trials are."""
    specs = expand(EpisodeSpec(steps=4), [0], planner=["mpc"], backend=["sqp-osqp"])
    run_sweep(prepare_all(specs), tmp_path, progress=False)
    path = tmp_path / "episodes.csv"
    rows = list(csv.DictReader(path.open()))
    assert rows[0]["trial"] == "0"
    old_fields = [f for f in rows[0] if f != "trial"]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=old_fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    trials = expand(EpisodeSpec(steps=4), [0], trials=2, planner=["mpc"], backend=["sqp-osqp"])
    doc = run_sweep(prepare_all(trials), tmp_path, progress=False)
    rows = list(csv.DictReader(path.open()))
    assert sorted(r["trial"] for r in rows) == ["", "1"]  # trial 0 not run again
    (g,) = doc["groups"]
    assert g["episodes"] == 2 and g["trials"] == 2


def _row(completed, rmse=None, step=None, trial=0, seed=0):
    return {
        "planner": "mpc",
        "backend": "ipopt",
        "spec_profile": "II",
        "horizon": "4",
        "options": "default",
        "seed": str(seed),
        "trial": str(trial),
        "completed": str(completed),
        "rmse_m": "" if rmse is None else str(rmse),
        "failure": "" if step is None else f'{{"step": {step}, "reason": "x"}}',
        "solve_ms": '{"median": 1.0, "p99": 2.0, "max": 3.0}',
        "solver_failures": "0",
        "error": "",
    }


def test_aggregate_rate_statistics_on_hand_made_rows():
    rows = [_row(True, 0.01 * (i + 1), trial=i % 5, seed=i // 5) for i in range(7)]
    rows += [_row(False, 0.5, step=s, trial=t) for s, t in ((3, 2), (9, 3), (5, 4))]
    (g,) = aggregate(rows)["groups"]
    assert g["episodes"] == 10 and g["completed"] == 7 and g["trials"] == 5
    assert g["success_rate"] == 0.7
    # Wilson 95% for 7/10: (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    assert g["success_ci95"] == pytest.approx([0.3968, 0.8922], abs=1e-4)
    # RMSE over the completed episodes only: 0.01 .. 0.07
    assert g["rmse_median_m"] == pytest.approx(0.04)
    assert g["rmse_iqr_m"] == pytest.approx([0.025, 0.055])
    assert g["failure_steps"] == [3, 5, 9]
    assert g["failure_step"] == {"median": 5.0, "q25": 4.0, "q75": 7.0, "min": 3, "max": 9}
    for old in ("success_rate", "solve_ms_median", "solve_ms_p99", "solver_failures", "errors"):
        assert old in g
    table = format_aggregate({"groups": [g]})
    assert "7/10 [0.40, 0.89]" in table and "0.0400 (0.0250-0.0550)" in table
    assert "5 [3, 9]" in table
    (g,) = aggregate([_row(True, 0.02)])["groups"]
    assert g["failure_step"] is None and g["rmse_iqr_m"] == [0.02, 0.02]
    (g,) = aggregate([_row(False, step=4)])["groups"]
    assert g["rmse_median_m"] is None and g["rmse_iqr_m"] is None


# --- command line -------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["0", "-1", "1.5", "two", str(MAX_TRIALS + 1)])
@pytest.mark.parametrize("command", ["sweep", "paper", "compare"])
def test_bad_trials_is_a_user_error(command, bad, tmp_path, capsys):
    assert main([command, "--sim", "rom", "--trials", bad, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--trials" in err and "1..1000" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("bad", ["-1", "1000", "x"])
def test_bad_trial_is_a_user_error(bad, tmp_path, capsys):
    assert main(["run", "--trial", bad, "--out", str(tmp_path / "o")]) == 2
    assert "--trial" in capsys.readouterr().err


def test_compare_refuses_trial_with_trials(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(["compare", "--sim", "rom", "--trial", "2", "--trials", "3", "--out", str(out)]) == 2
    )
    assert "not with --trial" in capsys.readouterr().err


def test_paper_config_trials(tmp_path):
    from footstep_opt.experiments.paper import ConfigError, default_config, load_config

    exps = load_config(default_config(), "rom")
    assert all(e.trials == 1 for e in exps)  # the packaged config: today's single episodes
    exps = load_config(default_config(), "rom", trials=5)
    for e in exps:
        assert e.trials == (5 if e.spec.profile in ("I", "push") else 1), e.name
    cfg = tmp_path / "t.toml"
    cfg.write_text(
        "trials = 3\n[[experiment]]\nname = 'a'\nprofile = 'I'\nL = 0.2\nW = 0.15\n"
        "[[experiment]]\nname = 'b'\nprofile = 'II'\ntrials = 2\n"
        "[[experiment]]\nname = 'c'\nprofile = 'III'\n"
    )
    assert {e.name: e.trials for e in load_config(cfg, "rom")} == {"a": 3, "b": 2, "c": 1}
    for bad in ("0", "1001", "1.5", "'3'"):
        cfg.write_text(f"trials = {bad}\n[[experiment]]\nname = 'a'\nprofile = 'II'\n")
        with pytest.raises(ConfigError, match="trials"):
            load_config(cfg, "rom")


@pytest.mark.closed_loop
def test_paper_and_compare_report_trials_as_rates(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(
        'planners = ["qp"]\ntrials = 3\n'
        "[[experiment]]\nname = 'I'\nprofile = 'I'\nL = 0.2\nW = -0.15\nsteps = 2\n"
        "[[experiment]]\nname = 'II'\nprofile = 'II'\nsteps = 2\n"
    )
    out = tmp_path / "paper"
    assert (
        main(["paper", "--sim", "rom", "--config", str(cfg), "--workers", "1", "--out", str(out)])
        == 0
    )
    rows = {r["experiment"]: r for r in csv.DictReader((out / "results.csv").open())}
    assert rows["I"]["trials"] == "3" and rows["II"]["trials"] == "1"
    k = int(rows["I"]["trials_completed"])
    assert 0 <= k <= 3
    ci = [float(rows["I"]["success_ci95_lo"]), float(rows["I"]["success_ci95_hi"])]
    assert ci == pytest.approx(list(wilson_interval(k, 3)))
    assert f"trials {k}/3 completed" in (out / "results.md").read_text()
    assert {p.name for p in (out / "runs").iterdir()} == {"I_qp", "I_qp_t1", "I_qp_t2", "II_qp"}
    cmp = tmp_path / "cmp"
    args = ["compare", "--sim", "rom", "--profile", "II", "--steps", "2", "--backend", "sqp-osqp"]
    assert main([*args, "--trials", "2", "--out", str(cmp)]) == 0
    trials = list(csv.DictReader((cmp / "trials.csv").open()))
    assert [(r["planner"], r["trial"]) for r in trials] == [
        ("ALIP-MPC", "0"),
        ("ALIP-MPC", "1"),
        ("ALIP-QP", "0"),
        ("ALIP-QP", "1"),
    ]
    text = (cmp / "compare.md").read_text()
    assert "| ALIP-MPC | " in text and "/2 | [" in text
    # trial 0 of compare is the recorded episode: the same as compare without --trials
    assert main([*args, "--out", str(tmp_path / "cmp0")]) == 0
    for sub in ("mpc", "qp"):
        a = (cmp / sub / "steps.csv").read_text()
        assert a == (tmp_path / "cmp0" / sub / "steps.csv").read_text()


def test_report_reads_the_aggregate_iqr_as_its_width():
    from footstep_opt.experiments.report import group_stats

    rows = [_row(True, 0.01 * (i + 1)) for i in range(7)]
    (g,) = aggregate(rows)["groups"]
    st = group_stats(g)
    assert st["k"] == 7 and st["n"] == 7
    assert st["iqr"] == pytest.approx(0.055 - 0.025)
