"""The reactive recoverability oracle (footstep_opt.analysis.recovery) and ``recover``."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from footstep_opt.alip import COP_LIMIT, ALIPParams, nominal_dcm_x, nominal_dcm_y
from footstep_opt.analysis.recovery import (
    COMPLETED,
    LOST,
    NOT_RECOVERABLE,
    RECOVERABLE,
    UNRECOVERABLE,
    classify_episode,
    post_push_calls,
    recoverability,
)
from footstep_opt.cli import main
from footstep_opt.closed_loop import BOX_TOL
from footstep_opt.experiments.recover import RECOVER_COLUMNS, spec_from_row
from footstep_opt.experiments.spec import EpisodeSpec, planner_for, prepare, run_episode
from footstep_opt.rom import run_episode as run_rom
from footstep_opt.terrain import build_course
from footstep_opt.types import StepPlan

P = ALIPParams()
L = 0.4


def _stones(n: int = 10):
    """Constant stones (L = 0.4 m, W = 0) with no approach: step 0 swings left."""
    return build_course("constant", np.full(n, L), np.zeros(n), approach_steps=0)


def _nominal(course) -> np.ndarray:
    """The periodic gait's initial DCM of step 0 (its stance frame, m)."""
    s = P.sigma_des
    return np.array([nominal_dcm_x(L, s), nominal_dcm_y(1, 0.0, s, course.step_width)])


def _post_push(z: np.ndarray, force: tuple[float, float], t1: float, t2: float) -> np.ndarray:
    """The DCM at ``t2`` of a step started at ``z`` and pushed over ``[t1, t2]`` (exact)."""
    lam, m = P.lam, P.mass
    e = (math.exp(-lam * t1) - math.exp(-lam * t2)) / (lam * lam * m) * np.asarray(force)
    return math.exp(lam * t2) * (z + e)


def _rollout_ok(course, z, T, td, stance, t0=0.0) -> bool:
    """Re-check a plan with the step map alone: durations, boxes, the widened z bounds."""
    from footstep_opt.analysis.viability import _z_box

    lam = P.lam
    z = np.asarray(z, float) * math.exp(-lam * t0)
    p = np.asarray(stance, float)
    for i, (Ti, pi) in enumerate(zip(T, td, strict=True)):
        if not (P.T_min - 1e-9 <= Ti <= P.T_max + 1e-9) or Ti < t0 - 1e-9:
            return False
        tg = course.targets[i]
        if np.any(np.abs(pi - tg.center) > np.asarray(tg.half_size) + BOX_TOL + 1e-7):
            return False
        z = math.exp(lam * Ti) * z - (pi - p)
        p = pi
        factor = 3.0 if i + 1 < course.n_steps else 1.0
        lo, hi = _z_box(P, course.swing_side(i + 1), factor)
        if np.any(z < lo - 1e-7) or np.any(z > hi + 1e-7):
            return False
    return True


def test_the_periodic_gait_is_recoverable_and_its_plan_checks_out():
    course = _stones()
    z = _nominal(course)
    r = recoverability(course, 0, 0.0, course.initial_stance, z)
    assert r.verdict == RECOVERABLE and r.recoverable is True and r.certificate == "plan"
    assert r.steps == course.n_steps
    assert _rollout_ok(course, z, r.T, r.touchdowns, course.initial_stance)


def test_a_small_push_is_recoverable_mid_step():
    course = _stones()
    xi = _post_push(_nominal(course), (0.0, 40.0), 0.1, 0.2)
    r = recoverability(course, 0, 0.2, course.initial_stance, xi)
    assert r.verdict == RECOVERABLE
    assert r.T[0] >= 0.2 and _rollout_ok(course, xi, r.T, r.touchdowns, course.initial_stance, 0.2)


def test_the_push_tests_150_newton_push_is_certified_not_recoverable_for_a_point_foot():
    course = _stones()
    xi = _post_push(_nominal(course), (-150.0, 0.0), 0.1, 0.2)
    r = recoverability(course, 0, 0.2, course.initial_stance, xi)
    assert r.verdict == NOT_RECOVERABLE and r.recoverable is False
    assert r.certificate in ("interval", "relaxation") or r.certificate.startswith("branch")


def test_a_certificate_is_never_beaten_by_sampled_plans():
    """Random durations and touchdowns inside the decision set never cross a state the
    oracle certified as not recoverable (2,000 samples)."""
    course = _stones(4)
    xi = _post_push(_nominal(course), (-150.0, 0.0), 0.1, 0.2)
    assert recoverability(course, 0, 0.2, course.initial_stance, xi).verdict == NOT_RECOVERABLE
    rng = np.random.default_rng(5)
    n = course.n_steps
    centers = np.array([t.center for t in course.targets])
    half = np.array([t.half_size for t in course.targets])
    for _ in range(2000):
        T = rng.uniform(P.T_min, P.T_max, n)
        td = centers + rng.uniform(-1, 1, (n, 2)) * half
        assert not _rollout_ok(course, xi, T, td, course.initial_stance, 0.2)


def test_the_ankle_widens_the_recoverable_set():
    """A push between what the point foot and the ankle can take: the point foot is
    certified lost, the ankle's CoP (inside COP_LIMIT) recovers it."""
    course = _stones()
    found = None
    for f in np.arange(60.0, 200.0, 10.0):
        xi = _post_push(_nominal(course), (-f, 0.0), 0.1, 0.2)
        foot = recoverability(course, 0, 0.2, course.initial_stance, xi)
        ankle = recoverability(course, 0, 0.2, course.initial_stance, xi, cop_limit=COP_LIMIT)
        assert not (foot.recoverable is True and ankle.recoverable is False)  # a superset
        if foot.recoverable is False and ankle.recoverable is True:
            found = f
            break
    assert found is not None


def test_bad_states_are_refused_or_judged():
    course = _stones()
    with pytest.raises(ValueError, match="not a step"):
        recoverability(course, course.n_steps, 0.0, (0, 0), (0, 0))
    with pytest.raises(ValueError, match="step time"):
        recoverability(course, 0, -0.1, (0, 0), (0, 0))
    r = recoverability(course, 0, 0.1, (0, 0), (math.nan, 0.0))
    assert r.verdict == NOT_RECOVERABLE


class _BlindAfter:
    """The MPC until course step ``k``; from there each stone's centre at T_des, whatever
    the state (so it loses a pushed state that stepping could still save)."""

    def __init__(self, k: int):
        self.k = k
        self.mpc = planner_for(EpisodeSpec(sim="rom"))

    def reset(self, course):
        self.course = course
        self.mpc.reset(course)

    def plan(self, inp):
        if inp.step < self.k:
            return self.mpc.plan(inp)
        c = np.asarray(self.course.targets[inp.step].center, float)
        return StepPlan(c, P.T_des, np.zeros((1, 2)), np.array([P.T_des]), np.zeros((1, 2)))


@pytest.mark.closed_loop
def test_a_blind_planner_loses_a_recoverable_state_and_the_loss_is_found():
    from footstep_opt.terrain import Push

    course = build_course(
        "constant", np.full(12, L), np.zeros(12), pushes=[Push(3, (0.0, 60.0), 0.1, 0.2)]
    )
    res = run_rom(course, _BlindAfter(course.course_step(3)))
    assert not res.summary["completed"]
    rec = classify_episode(course, res.calls, res.summary)
    assert rec.pushes == 1 and rec.recoverable is True and rec.label == LOST
    assert rec.lost_at_step is not None and rec.lost_at_step >= 3
    # the call named is recoverable, the next one is not
    j = next(
        i
        for i, c in enumerate(res.calls)
        if course.failure_step(c[0]) == rec.lost_at_step and abs(c[1] - rec.lost_at_t) < 1e-9
    )
    c = res.calls[j]
    assert recoverability(course, c[0], c[1], c[2:4], c[4:6]).recoverable is True
    if j + 1 < len(res.calls):
        d = res.calls[j + 1]
        assert recoverability(course, d[0], d[1], d[2:4], d[4:6]).recoverable is not True


@pytest.mark.closed_loop
@pytest.mark.parametrize("seed", [0, 1, 4, 9])
def test_the_oracle_agrees_with_rom_episodes(seed):
    """A completed episode's post-push states are all recoverable; a certified loss is a
    failed episode."""
    ep = prepare(EpisodeSpec(sim="rom", profile="II", seed=seed, pushes="random:2:25:100"))
    res = run_episode(ep)
    idx = post_push_calls(ep.course, res.calls)
    assert idx and all(res.calls[j][1] >= 0.2 - 1e-9 for j in idx)
    rec = classify_episode(ep.course, res.calls, res.summary, ep.params)
    if res.summary["completed"]:
        assert rec.label == COMPLETED and rec.recoverable is True and rec.agrees
    if rec.recoverable is False:
        assert not res.summary["completed"] and rec.label == UNRECOVERABLE


@pytest.mark.closed_loop
def test_the_ankle_episode_of_the_push_test_agrees():
    """The push test: the point foot is lost at its -150 N push (certified), the ankle
    strategy completes and the oracle with the ankle finds every post-push state
    recoverable."""
    for ankle in (False, True):
        ep = prepare(EpisodeSpec(sim="rom", profile="push", ankle=ankle))
        res = run_episode(ep)
        rec = classify_episode(
            ep.course, res.calls, res.summary, ep.params, cop_limit=COP_LIMIT if ankle else None
        )
        forces = [p.force for p in sorted(ep.course.pushes, key=lambda q: q.step)]
        if ankle:
            assert res.summary["completed"] and rec.recoverable is True
        else:
            assert not res.summary["completed"] and rec.label == UNRECOVERABLE
            lost = [f for f, r in zip(forces, rec.post_push, strict=False) if not r.recoverable]
            assert lost and min(f[0] for f in lost) <= -150.0  # the backward push


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.closed_loop
def test_recover_on_a_run_and_a_sweep_folder(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["--sim", "rom", "--profile", "II", "--seed", "4", "--pushes", "random:2:25:100"]
    assert main(["run", *args, "--out", str(run)]) == 0
    assert (run / "calls.csv").exists() and (run / "spec.json").exists()
    assert main(["recover", "--from", str(run), "--out", str(tmp_path / "r1")]) == 0
    rows = _read(tmp_path / "r1" / "recover.csv")
    assert list(rows[0])[: len(RECOVER_COLUMNS)] == list(RECOVER_COLUMNS)
    assert len(rows) == 1 and rows[0]["source"] == "calls.csv"
    summary = json.loads((run / "summary.json").read_text())
    assert rows[0]["completed"] == str(int(summary["completed"]))

    sweep = tmp_path / "sweep"
    sw = ["--sim", "rom", "--profile", "II", "--seeds", "3:5", "--pushes", "random:2:25:100"]
    assert main(["sweep", *sw, "--out", str(sweep)]) == 0
    assert len(list((sweep / "calls").glob("*.csv"))) == 2
    assert main(["recover", "--from", str(sweep), "--out", str(tmp_path / "r2")]) == 0
    stored = _read(tmp_path / "r2" / "recover.csv")
    shutil.rmtree(sweep / "calls")  # an older sweep: the episodes are run again
    assert main(["recover", "--from", str(sweep), "--out", str(tmp_path / "r3")]) == 0
    rerun = _read(tmp_path / "r3" / "recover.csv")
    keys = ("seed", "completed", "pushes", "recoverable", "lost_at_step", "label", "post_push")
    assert [[r[k] for k in keys] for r in stored] == [[r[k] for k in keys] for r in rerun]
    assert {r["source"] for r in stored} == {"calls.csv"}
    assert {r["source"] for r in rerun} == {"re-run"}
    doc = json.loads((tmp_path / "r2" / "recover.json").read_text())
    g = doc["groups"][0]
    assert g["episodes"] == 2 and g["pushed"] == 2
    assert g["recoverable"] + g["unrecoverable"] + g["unknown"] == g["pushed"]
    assert "provenance" in doc


def test_recover_errors_are_one_line(tmp_path, capsys):
    assert main(["recover", "--from", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "not a folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["recover", "--from", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "neither a run folder" in capsys.readouterr().err
    old = tmp_path / "old"
    old.mkdir()
    (old / "summary.json").write_text("{}")
    assert main(["recover", "--from", str(old), "--out", str(tmp_path / "o")]) == 2
    assert "spec.json" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["recover", "--from", str(old), "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["recover", "--from", str(old), "--out", str(tmp_path), "--workers", "0"]) == 2


def test_spec_from_row_reads_a_sweep_row_back():
    spec = EpisodeSpec(sim="rom", profile="III", seed=7, pushes="random:2:25:100", ankle=True)
    row = {f"spec_{k}": ("" if v is None else str(v)) for k, v in spec.__dict__.items()}
    row.pop("spec_extra")
    row["trial"] = "0"
    back = spec_from_row(row)
    assert back.key() == spec.key()
