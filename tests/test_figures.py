"""Figures: every function writes PNG and PDF, from memory and from disk, for completed and
failed episodes, and draws what it claims (markers per touchdown at the touchdown
positions, axes covering the data, bar heights, rates, spans), read back from the figure."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from footstep_opt.alip import ALIPParams, nominal_dcm_x, nominal_dcm_y
from footstep_opt.analysis import figures as F
from footstep_opt.analysis.viability import viability_for_course, write_viability_csv
from footstep_opt.episode import EpisodeResult
from footstep_opt.rom import run_episode
from footstep_opt.terrain import Course, build_course, make_course, push_scenario
from footstep_opt.types import PlannerInput, StepPlan

P = ALIPParams()


class CapturePoint:
    """One-step capture-point rule with T = T_des (as in tests/test_rom.py)."""

    name = "capture-point"

    def __init__(self, offset: tuple[float, float] = (0.0, 0.0)):
        self.offset = np.asarray(offset, dtype=float)

    def reset(self, course: Course) -> None:
        self.course = course

    def plan(self, inp: PlannerInput) -> StepPlan:
        sig = P.sigma_des
        z0 = inp.xi * np.exp(-P.lam * inp.t)
        nxt = inp.step + 1
        tg = self.course.targets[nxt] if nxt < self.course.n_steps else None
        Ln, Wn = (tg.L, tg.W) if tg is not None else (0.0, 0.0)
        z_nom = np.array(
            [nominal_dcm_x(Ln, sig), nominal_dcm_y(-inp.swing_side, Wn, sig, P.step_width)]
        )
        u = sig * z0 - z_nom
        td = inp.stance_world + u
        if self.course.stone_index(inp.step) is not None:
            td = td + self.offset
        return StepPlan(td, P.T_des, u[None], np.array([P.T_des]), z_nom[None])


class OracleReplay:
    """Plays the viability oracle's plan: aims at its next initial DCM with its duration."""

    name = "oracle-replay"
    backend_name = "ipopt"
    horizon = 38

    def reset(self, course: Course) -> None:
        self.r = viability_for_course(course)
        self.cache: dict[int, StepPlan] = {}

    def plan(self, inp: PlannerInput) -> StepPlan:
        k = inp.step
        if k not in self.cache:
            z0 = inp.xi * np.exp(-P.lam * inp.t)
            T = round(self.r.T[k] * 1e3) / 1e3
            u = np.exp(P.lam * T) * z0 - self.r.z[k + 1]
            self.cache[k] = StepPlan(inp.stance_world + u, T, u[None], np.array([T]), u[None])
        return self.cache[k]


def _flat_push() -> Course:
    return build_course("push", np.full(24, 0.4), np.zeros(24), pushes=push_scenario(), flat=True)


@pytest.fixture(scope="module")
def episodes() -> dict[str, EpisodeResult]:
    c2 = make_course("II", seed=1)
    return {
        "flat": run_episode(make_course("flat"), CapturePoint()),
        "failed": run_episode(make_course("I", L=0.4, W=0.15), CapturePoint(offset=(0.0, 0.08))),
        "oracle": run_episode(c2, OracleReplay()),
        "cp_II": run_episode(c2, CapturePoint()),
        # the Table II pushes on continuous ground (the capture-point rule cannot hold the
        # stones under the lateral pushes; the figure is what is tested here)
        "push": run_episode(_flat_push(), CapturePoint()),
    }


@pytest.fixture()
def drawn(monkeypatch) -> list:
    """The figures the plot functions save (their artists stay readable after closing)."""
    figs: list = []
    real = F._save

    def save(fig, path):
        figs.append(fig)
        return real(fig, path)

    monkeypatch.setattr(F, "_save", save)
    return figs


def _points(ax, color: str, marker: str = "o") -> np.ndarray:
    """(x, y) of every ``marker`` point drawn in ``color`` on ``ax`` (legend stubs: none)."""
    from matplotlib.colors import to_rgba

    pts = [
        np.column_stack([ln.get_xdata(), ln.get_ydata()])
        for ln in ax.lines
        if ln.get_marker() == marker
        and to_rgba(ln.get_color()) == to_rgba(color)
        and len(ln.get_xdata())
    ]
    return np.vstack(pts) if pts else np.zeros((0, 2))


def _check_footprints(ax, e: EpisodeResult) -> None:
    """One marker per touchdown at (y, x) of the touchdown, coloured by kind; the axes
    cover every touchdown, y to the left."""
    kinds = {
        "black": [r for r in e.steps if r.is_stone and not r.failed],
        "red": [r for r in e.steps if r.failed],
        "0.5": [r for r in e.steps if not r.is_stone],
    }
    for color, recs in kinds.items():
        got = _points(ax, color)
        want = np.array([[r.touchdown_y, r.touchdown_x] for r in recs]).reshape(-1, 2)
        assert len(got) == len(recs), (color, len(got), len(recs))
        np.testing.assert_allclose(got, want)
    xs = [r.touchdown_x for r in e.steps]
    ys = [r.touchdown_y for r in e.steps]
    lo, hi = sorted(ax.get_ylim())
    assert lo <= min(xs) and max(xs) <= hi
    xl = ax.get_xlim()
    assert xl[0] > xl[1]  # inverted: +y (left) is drawn on the left
    assert xl[1] <= min(ys) and max(ys) <= xl[0]


def _check(paths: list[Path]) -> None:
    assert sorted(p.suffix for p in paths) == [".pdf", ".png"]
    for p in paths:
        assert p.exists() and p.stat().st_size > 1000, p
    png = next(p for p in paths if p.suffix == ".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pdf = next(p for p in paths if p.suffix == ".pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-"


@pytest.mark.closed_loop
def test_episodes_are_what_the_figures_need(episodes: dict[str, EpisodeResult]) -> None:
    assert episodes["flat"].completed and episodes["oracle"].completed
    assert episodes["push"].completed
    f = episodes["failed"]
    assert not f.completed and f.summary["violations"] == 1 and f.stone_steps[-1].failed


@pytest.mark.closed_loop
def test_footprints_single_compare_and_failed(
    episodes: dict[str, EpisodeResult], tmp_path: Path, drawn: list
) -> None:
    _check(F.plot_footprints(episodes["flat"], tmp_path / "flat.png", title="flat"))
    (ax,) = drawn[-1].axes
    _check_footprints(ax, episodes["flat"])
    assert len(_points(ax, "black")) == 20 and len(_points(ax, "red")) == 0
    c2 = make_course("II", seed=1)
    _check(F.plot_footprints([episodes["oracle"], episodes["cp_II"]], tmp_path / "cmp", course=c2))
    axes = drawn[-1].axes
    assert len(axes) == 2
    for ax, e in zip(axes, [episodes["oracle"], episodes["cp_II"]], strict=True):
        _check_footprints(ax, e)
        # every stone of the course is drawn (green bound box), also after a failure
        from matplotlib.colors import to_rgba

        boxes = [
            p for p in ax.patches
            if to_rgba(p.get_edgecolor()) == to_rgba("tab:green")
            and p.get_linestyle() in ("-", "solid")
        ]  # fmt: skip
        assert len(boxes) == c2.n_stones
    _check(F.plot_footprints(episodes["failed"], tmp_path / "failed.pdf"))
    (ax,) = drawn[-1].axes
    _check_footprints(ax, episodes["failed"])
    assert len(_points(ax, "red")) == 1


@pytest.mark.closed_loop
def test_figures_from_disk(episodes: dict[str, EpisodeResult], tmp_path: Path) -> None:
    d_ok, d_bad = tmp_path / "ok", tmp_path / "bad"
    episodes["oracle"].write(d_ok)
    episodes["failed"].write(d_bad)
    back = F.load_episode(d_ok)
    assert len(back.stone_steps) == len(episodes["oracle"].stone_steps)
    a, b = back.stone_steps[3], episodes["oracle"].stone_steps[3]
    assert (a.touchdown_x, a.z0_y, a.actual_T) == (b.touchdown_x, b.z0_y, b.actual_T)
    assert [r.side for r in back.steps] == [r.side for r in episodes["oracle"].stone_steps]
    assert F.load_episode(d_bad).stone_steps[-1].failed
    _check(F.plot_footprints([d_ok, d_bad], tmp_path / "fp_disk"))
    _check(F.plot_timing([d_ok, d_bad], tmp_path / "timing_disk"))
    _check(F.plot_push(d_ok, tmp_path / "push_disk"))  # no trace: velocity panel says so
    _check(F.plot_rmse_bars([back, F.load_episode(d_bad)], tmp_path / "bars_disk"))


def _series(ax, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Data of the one line (or error-bar line) labelled ``label`` on ``ax``."""
    lines = [ln for ln in ax.lines if ln.get_label() == label]
    lines += [c.lines[0] for c in ax.containers if c.get_label() == label]
    (ln,) = lines
    return np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)


@pytest.mark.closed_loop
def test_timing_one_and_two(
    episodes: dict[str, EpisodeResult], tmp_path: Path, drawn: list
) -> None:
    e = episodes["oracle"]
    _check(F.plot_timing(e, tmp_path / "t1"))
    aT, ax_, ay = drawn[-1].axes
    k, T = _series(aT, "actual T")
    np.testing.assert_allclose(T, [r.actual_T for r in e.steps])
    np.testing.assert_allclose(k, [r.course_step - e.steps[0].course_step - 5 for r in e.steps])
    np.testing.assert_allclose(_series(ax_, "z0_x")[1], [r.z0_x for r in e.steps])
    np.testing.assert_allclose(_series(ay, "z0_y")[1], [r.z0_y for r in e.steps])
    _check(F.plot_timing([episodes["oracle"], episodes["cp_II"]], tmp_path / "t2"))
    assert len(drawn[-1].axes) == 6  # 3 rows x 2 episodes
    f = episodes["failed"]
    _check(F.plot_timing(f, tmp_path / "t3", include_approach=False))
    aT = drawn[-1].axes[0]
    k, T = _series(aT, "actual T")
    np.testing.assert_allclose(k, [r.stone for r in f.stone_steps])  # stones only
    # the failure is marked at its stone
    assert any(
        ln.get_color() == "red" and ln.get_xdata()[0] == f.summary["failure"]["step"]
        for ln in aT.lines
    )


@pytest.mark.closed_loop
def test_push(episodes: dict[str, EpisodeResult], tmp_path: Path, drawn: list) -> None:
    _check(F.plot_push(episodes["push"], tmp_path / "push", course=_flat_push()))
    spans = {p.get_label() for ax in drawn[-1].axes for p in ax.patches}
    assert {"push 1", "push 2", "push 3", "push 4"} <= spans  # one window per Table II push
    _check(F.plot_push(episodes["push"], tmp_path / "push_default"))  # Table II pushes
    _check(F.plot_push(episodes["failed"], tmp_path / "push_failed", push_steps=[1]))


@pytest.mark.closed_loop
def test_rmse_bars(episodes: dict[str, EpisodeResult], tmp_path: Path, drawn: list) -> None:
    rows = [
        {"case": "L=0.20 W=-0.15", "planner": "ALIP-MPC", "rmse_m": 0.004, "completed": True},
        {"case": "L=0.20 W=-0.15", "planner": "ALIP-QP", "rmse_m": 0.006, "completed": True},
        {"case": "L=0.55 W=+0.15", "planner": "ALIP-MPC", "rmse_m": 0.03, "completed": True},
        {
            "case": "L=0.55 W=+0.15",
            "planner": "ALIP-QP",
            "rmse_m": None,
            "completed": False,
            "failure_step": 3,
        },
    ]
    _check(F.plot_rmse_bars(rows, tmp_path / "bars"))
    (ax,) = drawn[-1].axes
    bars = [p for p in ax.patches if np.isfinite(p.get_x())]
    heights = sorted(round(p.get_height(), 9) for p in bars)
    assert heights == [0.0, 4.0, 6.0, 30.0]  # mm; the failed case is a hatched 0 bar
    assert [p.get_hatch() for p in bars if p.get_height() == 0.0] == ["///"]
    assert ax.get_ylim()[1] >= 30.0
    _check(F.plot_rmse_bars([episodes["oracle"], episodes["failed"]], tmp_path / "bars_ep"))


def test_success_vs_horizon(tmp_path: Path, drawn: list) -> None:
    groups = []
    for backend, rates in (("ipopt", (0.5, 0.7, 0.8, 0.8)), ("sqp-osqp", (0.4, 0.6, 0.7, 0.75))):
        for N, r in zip((1, 2, 4, 6), rates, strict=True):
            groups.append(
                {
                    "planner": "mpc",
                    "backend": backend,
                    "profile": "II",
                    "horizon": N,
                    "episodes": 50,
                    "success_rate": r,
                    "success_ci95": list(F.wilson_interval(r * 50, 50)),
                }
            )
    groups.append(
        {
            "planner": "qp",
            "backend": None,
            "profile": "II",
            "horizon": None,
            "episodes": 50,
            "success_rate": 0.2,
        }
    )
    _check(F.plot_success_vs_horizon(groups, tmp_path / "succ", oracle=0.94, oracle_n=50))
    ax = drawn[-1].axes[0]
    for backend, rates in (("ipopt", (0.5, 0.7, 0.8, 0.8)), ("sqp-osqp", (0.4, 0.6, 0.7, 0.75))):
        N, r = _series(ax, f"mpc/{backend}")
        np.testing.assert_allclose(N, [1, 2, 4, 6])
        np.testing.assert_allclose(r, rates)
    assert _series(ax, "oracle viable 94%")[1][0] == pytest.approx(0.94)
    # aggregate.json form and an oracle from viability.csv
    import json

    (tmp_path / "aggregate.json").write_text(json.dumps({"groups": groups}))
    res = [viability_for_course(make_course("II", seed=s)) for s in range(3)]
    for s, r in enumerate(res):
        r.seed = s
    write_viability_csv(res, tmp_path / "viability.csv")
    frac, n = F.oracle_fraction(tmp_path / "viability.csv")
    assert n == 3 and frac == 1.0
    _check(
        F.plot_success_vs_horizon(
            tmp_path / "aggregate.json", tmp_path / "succ2", oracle={"II": (frac, n)}
        )
    )


def test_wilson_interval() -> None:
    lo, hi = F.wilson_interval(40, 50)
    assert lo == pytest.approx(0.6696, abs=1e-3) and hi == pytest.approx(0.8876, abs=1e-3)
    assert F.wilson_interval(0, 10)[0] == 0.0 and F.wilson_interval(10, 10)[1] == 1.0


@pytest.mark.closed_loop
def test_tracking(episodes: dict[str, EpisodeResult], tmp_path: Path, drawn: list) -> None:
    _check(F.plot_tracking(episodes["failed"], tmp_path / "trk_f"))
    f = episodes["failed"]
    ex, ey, eT = (_series(ax, "actual - commanded")[1] for ax in drawn[-1].axes)
    np.testing.assert_allclose(ex, [1e3 * (r.touchdown_x - r.planned_x) for r in f.steps])
    np.testing.assert_allclose(ey, [1e3 * (r.touchdown_y - r.planned_y) for r in f.steps])
    np.testing.assert_allclose(eT, [1e3 * (r.actual_T - r.planned_T) for r in f.steps])
    _check(F.plot_tracking(episodes["flat"], tmp_path / "trk"))
    _check(F.plot_tracking(episodes["failed"], tmp_path / "trk_failed"))


@pytest.mark.closed_loop
def test_push_episode_from_disk_keeps_step_start_times(
    episodes: dict[str, EpisodeResult], tmp_path: Path
) -> None:
    """The push windows of Fig. 8 need each stone's start time, which trace.npz carries."""
    e = episodes["push"]
    assert e.trace is not None
    e.write(tmp_path / "p")
    back = F.load_episode(tmp_path / "p")
    want = [r.t_start for r in e.stone_steps]
    assert all(math.isfinite(t) for t in want)
    assert [r.t_start for r in back.stone_steps] == want
    assert "stone_t_start" not in back.trace
    _check(F.plot_push(back, tmp_path / "push_from_disk", course=_flat_push()))
