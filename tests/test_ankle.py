"""Ankle strategy: the dead-beat CoP law, the WBC's CoP rows, and the push it makes recoverable."""

import math

import mujoco
import numpy as np
import pytest

from footstep_opt.alip import ALIPParams, ankle_cop_offset
from footstep_opt.experiments.spec import EpisodeSpec, course_for, run_spec
from footstep_opt.sim.model import DigitModel
from footstep_opt.sim.wbc import WBCCommand, WholeBodyController

BAND = np.array([0.03, 0.03])
LIMIT = np.array([0.06, 0.02])


def _end_dcm(xi: np.ndarray, d: np.ndarray, lam: float, t: float) -> np.ndarray:
    """Exact ALIP DCM after ``t`` s with the CoP held at ``d`` (stance frame, m)."""
    return d + (xi - d) * math.exp(lam * t)


def test_zero_inside_the_band() -> None:
    d = ankle_cop_offset(np.array([0.12, -0.05]), np.array([0.10, -0.04]), 0.3, 3.1, BAND, LIMIT)
    assert np.array_equal(d, np.zeros(2))


@pytest.mark.parametrize("err", [(-0.06, 0.0), (0.05, -0.035), (0.0, 0.04)])
def test_dead_beat_moves_the_touchdown_dcm_to_the_band_edge(err: tuple[float, float]) -> None:
    lam, T = ALIPParams().lam, 0.35
    xi = np.array([0.15, -0.06])  # current DCM, stance frame
    u = np.array([0.4, -0.28])  # planned step
    z_pred = _end_dcm(xi, np.zeros(2), lam, T) - u
    z_tgt = z_pred - np.asarray(err)
    d = ankle_cop_offset(z_pred, z_tgt, T, lam, BAND, np.array([1.0, 1.0]))
    z_new = _end_dcm(xi, d, lam, T) - u
    e = np.asarray(err)
    want = np.clip(e, -BAND, BAND)  # what is left of the error: the part inside the band
    np.testing.assert_allclose(z_new - z_tgt, want, atol=1e-12)
    # the offset pushes against the error: a DCM short of its target moves the CoP back
    out = np.abs(e) > BAND
    assert np.all(np.sign(d[out]) == np.sign(e[out]))


def test_offset_is_limited_and_off_at_touchdown() -> None:
    z_pred, z_tgt = np.array([-0.5, 0.3]), np.zeros(2)
    d = ankle_cop_offset(z_pred, z_tgt, 0.2, 3.1, BAND, LIMIT)
    np.testing.assert_allclose(d, [-LIMIT[0], LIMIT[1]])
    assert not np.any(ankle_cop_offset(z_pred, z_tgt, 1e-4, 3.1, BAND, LIMIT))


def test_wbc_puts_the_centre_of_pressure_where_commanded() -> None:
    dm = DigitModel()
    dm.reset_standing(com_height=0.85, stance_width=0.28)
    mujoco.mj_forward(dm.model, dm.data)
    wbc = WholeBodyController(dm, q_nominal=dm.data.qpos.copy())
    pelvis = dm.pelvis_body
    cmd = WBCCommand(
        contact=np.array([True, True]),
        zero_ankle=np.array([True, True]),
        pelvis_height=float(dm.data.qpos[2]),
        torso_R=np.eye(3),
        com_xy=dm.data.subtree_com[pelvis][:2].copy(),
        com_xy_vel=np.zeros(2),
    )
    wbc.compute(cmd)
    f_zero = wbc.contact_forces().copy()
    cmd.cop_active[0] = True
    cmd.cop[0] = (-0.04, 0.015)
    tau = wbc.compute(cmd)
    f = wbc.contact_forces()
    R = dm.data.site_xmat[dm.legs["left"].foot_site].reshape(3, 3)
    r = wbc.corners @ R.T  # corner offsets from the sole centre, world
    fz = f[0, :, 2]
    cop = (fz @ r[:, :2]) / fz.sum()
    np.testing.assert_allclose(cop, cmd.cop[0], atol=1e-3)
    assert fz.sum() > 0.2 * dm.mass * dm.g
    # the left ankle now carries torque; the right one stays at zero
    assert np.abs(tau[dm.legs["left"].act[4:6]]).max() > 1.0
    assert np.all(tau[dm.legs["right"].act[4:6]] == 0.0)
    # without the command the left CoP is back near the sole centre
    cmd.cop_active[0] = False
    wbc.compute(cmd)
    fz0 = f_zero[0, :, 2]
    assert np.linalg.norm((fz0 @ r[:, :2]) / fz0.sum()) < 0.015


@pytest.mark.closed_loop
def test_rom_push_test_needs_the_ankle() -> None:
    """The Table II pushes on the stones: lost with a point foot (the -150 N push cannot be
    recovered by stepping, docs/results.md), crossed with the ankle strategy."""
    base = EpisodeSpec(sim="rom", profile="push", planner="mpc", backend="sqp-clarabel")
    off = run_spec(base).summary
    on = run_spec(EpisodeSpec(**{**base.__dict__, "ankle": True})).summary
    assert not off["completed"]
    assert off["failure"]["step"] in (11, 12)
    assert on["completed"], on["failure"]
    assert on["options"] == "ankle"
    # with no CoP authority the ankle strategy is the point foot again
    none = run_spec(
        EpisodeSpec(**{**base.__dict__, "ankle": True}),
        ankle_options={"cop_limit": (0.0, 0.0)},
    ).summary
    assert not none["completed"]
    assert none["failure"]["step"] == off["failure"]["step"]


def test_unknown_ankle_option_is_an_error() -> None:
    with pytest.raises(ValueError, match="ankle_options"):
        run_spec(EpisodeSpec(sim="rom", profile="flat", steps=1), ankle_options={"gain": 2.0})


# The run after the pushes is decided by the rounding of the 1 kHz loop. Measured under the
# OpenBLAS kernels Prescott, Core2, Nehalem, Sandybridge and Haswell (also single-threaded,
# and with numpy's AVX2 loops off), and on a CPU with AVX-512: ipopt crossed all 13 stones
# and its exit under each; sqp-osqp crossed 12 under each (its DCM left the bounds at stone
# 13); sqp-osqp-rti crossed 13 and its exit (Haswell), 13 and lost the exit (Prescott, Core2;
# on the AVX-512 CPU it fell there), or 12 (Sandybridge, Nehalem: outside stone 13). So the
# claims are: every backend crosses at least one stone after the -150 N push (one stone of
# margin below the fewest crossed, 12), and ipopt, robust under every kernel, completes.
STONES_AFTER_THE_PUSH = 1


@pytest.mark.closed_loop
@pytest.mark.parametrize(
    ("backend", "completes"), [("ipopt", True), ("sqp-osqp", False), ("sqp-osqp-rti", False)]
)
def test_mujoco_digit_survives_the_backward_push_with_the_ankle(
    backend: str, completes: bool, monkeypatch
) -> None:
    """MuJoCo Digit, push test up to stone 13: the +150 N push at stone 5 and the -150 N push
    at stone 10 (which the point-foot ALIP cannot recover) are both survived, and the robot
    crosses at least ``STONES_AFTER_THE_PUSH`` stones after the second on every backend;
    IPOPT's MPC completes the course and its exit. On OSQP the SQP's post-push QPs stop at
    OSQP's iteration limit; their iterates must still be used (no solver failure). The
    whole-body QP never fails while the robot walks the stones; a run that falls on its exit
    steps, after the last stone (sqp-osqp-rti under some kernels), may meet infeasible QPs
    in that fall. (Without the model's ``placement_margin`` the +150 N push puts the plan on
    the lateral box edge and the foot lands 2.5 mm outside the stone, docs/loops.md.)"""
    spec = EpisodeSpec(
        sim="mujoco", profile="push", planner="mpc", backend=backend, steps=13, ankle=True
    )
    last_push = max(p.step for p in course_for(spec).pushes)  # stone number
    assert last_push == 10
    failed_at: list[float] = []  # episode times of the controller's safe commands, s
    safe = WholeBodyController.safe_command

    def recorded(self, cmd):
        failed_at.append(float(self.dm.data.time))
        return safe(self, cmd)

    monkeypatch.setattr(WholeBodyController, "safe_command", recorded)
    res = run_spec(spec)
    s = res.summary
    assert s["steps_completed"] >= last_push + STONES_AFTER_THE_PUSH, s["failure"]
    if completes:
        assert s["completed"] and s["steps_completed"] == 13, s["failure"]
        assert s["wbc_failures"] == 0
    on_stones = [r for r in res.steps if r.stone is not None and not r.failed]
    last_stone = on_stones[-1].t_start + on_stones[-1].actual_T  # its touchdown, s
    assert all(t > last_stone for t in failed_at), (failed_at, last_stone, s["failure"])
    assert s["solver_failures"] == 0
