"""The paper's experiments (Section V) in one command: ``footstep-opt paper --out DIR``.

Reads an experiment config (default: the packaged ``experiments/paper.toml``: the six
Profile I cases, Profiles II-IV at seed 0 and the push test, each for ALIP-MPC and
ALIP-QP, in the paper's setting (zero stance-ankle torque), plus Profile III and the push
test with the MuJoCo walker's ankle strategy), runs every episode in parallel over the
machine's cores, and writes:

* ``runs/<experiment>_<planner>/``: ``summary.json`` and ``steps.csv`` of each episode;
* ``fig4_rmse``: step-position RMSE of the Profile I cases (Fig. 4);
* ``fig5_footprints_II``: footprints of both planners on Profile II (Fig. 5);
* ``fig6_timing_II``: step duration and initial DCM on Profile II (Fig. 6);
* ``fig7_footprints_III``, ``fig7_footprints_IV``: ALIP-MPC on Profiles III, IV (Fig. 7;
  also ``fig7_footprints_III_ankle``, Profile III with the ankle strategy);
* ``fig8_push``: velocity, duration and initial DCM under the pushes (Fig. 8; from the
  experiment marked ``figure = "fig8"``: the push test with the ankle strategy, since with
  zero ankle torque the -150 N push is not recoverable, see ``docs/results.md``);
* ``results.md`` / ``results.csv``: our outcome beside the paper's, per experiment;
* optionally ``videos/`` (MuJoCo, ``--videos``).

Trials: the courses that one episode judges (the Profile I cases and the push test) run
``trials`` trials each (config key ``trials``, default 1, or ``--trials``; an experiment may
set its own ``trials``): trial 0 is the episode itself (``runs/<experiment>_<planner>/``,
the figures and videos), trials ``t > 0`` start from a seeded perturbation of the initial
state (:class:`footstep_opt.closed_loop.Perturbation`; ``runs/<experiment>_<planner>_t<t>/``)
and the tables report the completed trials as k/K with a Wilson 95% interval.

Figures are PNG and PDF.
"""

from __future__ import annotations

import csv
import os
import sys
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from footstep_opt.closed_loop import MAX_TRIALS
from footstep_opt.episode import csv_cells
from footstep_opt.episode import fmt_optional as fo
from footstep_opt.experiments.spec import Episode, EpisodeSpec, prepare_all, run_episode

LABELS = {"mpc": "ALIP-MPC", "qp": "ALIP-QP"}

TRIAL_PROFILES = ("I", "push")
"""The profiles whose experiments run the config's ``trials`` (deterministic courses judged
by one episode); the others run trial 0 unless they set ``trials`` themselves."""


class ConfigError(ValueError):
    """A malformed experiment config (message names the field)."""


@dataclass(frozen=True)
class Experiment:
    name: str
    spec: EpisodeSpec
    figure: str
    paper: dict[str, str]
    trials: int = 1
    """Trials ``0 .. trials - 1`` of the episode (``spec`` is trial 0)."""


def default_config() -> Path:
    return Path(str(resources.files("footstep_opt") / "experiments" / "paper.toml"))


def load_config(
    path: str | Path | None, sim: str, model: str | None = None, trials: int | None = None
) -> list[Experiment]:
    """Experiments of a config file, one per (course, planner); ``model``: the MuJoCo
    loop's model file (None: the shipped one); ``trials``: overrides the config's
    top-level ``trials`` (the Profile I and push experiments' trials)."""
    path = Path(path) if path else default_config()
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML ({exc})") from None
    planners = data.get("planners", ["mpc", "qp"])
    backend = data.get("backend", "ipopt")
    if not isinstance(planners, list) or not set(planners) <= set(LABELS):
        raise ConfigError(f"{path}: 'planners' must be a list of 'mpc', 'qp'")
    qp_top = _qp_keys(data, str(path))
    top_trials = _trials_key(data, str(path)) if trials is None else trials
    out = []
    for i, e in enumerate(data.get("experiment", [])):
        if "name" not in e or "profile" not in e:
            raise ConfigError(f"{path}: experiment {i + 1} needs 'name' and 'profile'")
        ankle = e.get("ankle", False)
        if not isinstance(ankle, bool):
            raise ConfigError(f"{path}: experiment {e['name']!r}: 'ankle' must be true or false")
        where = f"{path}: experiment {e['name']!r}"
        qp = {**qp_top, **_qp_keys(e, where)}
        if "trials" in e:
            e_trials = _trials_key(e, where)
        else:
            judged_once = str(e["profile"]).upper() in {p.upper() for p in TRIAL_PROFILES}
            e_trials = top_trials if judged_once else 1
        e_planners = e.get("planners", planners)
        if not isinstance(e_planners, list) or not set(e_planners) <= set(LABELS):
            raise ConfigError(f"{where}: 'planners' must be a list of 'mpc', 'qp'")
        for pl in e_planners:
            spec = EpisodeSpec(
                sim=sim,
                profile=e["profile"],
                planner=pl,
                backend=backend,
                seed=int(e.get("seed", 0)),
                L=e.get("L"),
                W=e.get("W"),
                steps=e.get("steps"),
                ankle=ankle,
                model=model,
                **(qp if pl == "qp" else {}),
            )
            out.append(
                Experiment(e["name"], spec, e.get("figure", ""), dict(e.get("paper", {})), e_trials)
            )
    if not out:
        raise ConfigError(f"{path}: no [[experiment]] tables")
    return out


def _label(spec: EpisodeSpec) -> str:
    """``ALIP-MPC`` or ``ALIP-QP (<weights>)``."""
    if spec.planner == "qp":
        return f"{LABELS['qp']} ({spec.qp_weights or 'tuned'})"
    return LABELS[spec.planner]


def _trials_key(table: dict, where: str) -> int:
    """``trials`` of a config table (1 when absent): an integer in 1..MAX_TRIALS."""
    v = table.get("trials", 1)
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_TRIALS:
        raise ConfigError(f"{where}: 'trials' must be an integer in 1..{MAX_TRIALS}, got {v!r}")
    return v


def _qp_keys(table: dict, where: str) -> dict[str, str]:
    """``qp_weights`` / ``qp_target`` of a config table (top level or one experiment)."""
    out = {}
    for key, valid in (("qp_weights", ("tuned", "khadiv")), ("qp_target", ("stone", "gait"))):
        if key in table:
            if table[key] not in valid:
                raise ConfigError(f"{where}: '{key}' must be one of {', '.join(valid)}")
            out[key] = table[key]
    return out


def _run_one(
    job: tuple[Experiment, Episode, str, str | None],
) -> tuple[str, str, int, dict[str, Any]]:
    exp, episode, out_dir, video = job
    res = run_episode(episode, render=video)
    if video is not None:
        from footstep_opt.sim.video import wait_for_videos

        wait_for_videos()
    res.write(Path(out_dir) / "runs" / run_name(exp, episode.spec.trial))
    return exp.name, exp.spec.planner, episode.spec.trial, res.summary


def run_name(exp: Experiment, trial: int = 0) -> str:
    """The run directory's name of trial ``trial`` of ``exp`` under ``runs/``."""
    base = f"{exp.name}_{exp.spec.planner}"
    return base if trial == 0 else f"{base}_t{trial}"


def run_paper(
    out_dir: str | Path,
    sim: str = "mujoco",
    config: str | Path | None = None,
    workers: int | None = None,
    videos: bool = False,
    progress: bool = True,
    model: str | None = None,
    trials: int | None = None,
) -> list[dict[str, Any]]:
    """Run every experiment and write the figures and tables; returns the result rows.

    ``model``: the MuJoCo loop's model file (``footstep-opt calibrate``; None: shipped);
    ``trials``: the Profile I and push experiments' trials (None: the config's)."""
    from footstep_opt.analysis import figures

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    exps = load_config(config, sim, model, trials)
    # every episode is checked and built (course, model) before anything runs
    episodes = prepare_all([e.spec for e in exps])
    workers = workers or os.cpu_count() or 1
    jobs = []
    for e, episode in zip(exps, episodes, strict=True):
        video = None
        if videos and sim == "mujoco":
            (out / "videos").mkdir(exist_ok=True)
            video = str(out / "videos" / f"{e.name}_{e.spec.planner}.mp4")
        jobs.append((e, episode, str(out), video))
        for t in range(1, e.trials):  # the same course and model, a perturbed start
            jobs.append((e, replace(episode, spec=replace(episode.spec, trial=t)), str(out), None))
    summaries: dict[tuple[str, str, int], dict[str, Any]] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f"paper ({sim})", file=sys.stderr)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for fut in as_completed([pool.submit(_run_one, j) for j in jobs]):
            name, planner, trial, summary = fut.result()
            summaries[(name, planner, trial)] = summary
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    rows = _rows(exps, summaries)
    _write_tables(rows, out)
    courses = {(e.name, e.spec.planner): ep.course for e, ep in zip(exps, episodes, strict=True)}
    _figures(exps, courses, out, figures)
    return rows


def _rows(exps: list[Experiment], summaries) -> list[dict[str, Any]]:
    """One row per experiment: trial 0's outcome and figures, and the trials' k/K."""
    from footstep_opt.analysis.figures import wilson_interval

    rows = []
    for e in exps:
        s = summaries[(e.name, e.spec.planner, 0)]
        f = s.get("failure")
        k = sum(bool(summaries[(e.name, e.spec.planner, t)]["completed"]) for t in range(e.trials))
        lo, hi = wilson_interval(k, e.trials)
        rows.append(
            {
                "experiment": e.name,
                "planner": _label(e.spec),
                "completed": s["completed"],
                "stones": f"{s['steps_completed']}/{s['steps_total']}",
                "failure": f"step {f['step']}: {f['reason']}" if f else "",
                "rmse_m": s["rmse_m"],
                "max_err_m": s["max_err_m"],
                "solve_ms_median": s["solve_ms"]["median"],
                "realtime_factor": s["realtime_factor"],
                "paper": e.paper.get(e.spec.planner, ""),
                "trials": e.trials,
                "trials_completed": k,
                "success_ci95_lo": lo,
                "success_ci95_hi": hi,
            }
        )
    return rows


def _write_tables(rows: list[dict[str, Any]], out: Path) -> None:
    with (out / "results.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(map(csv_cells, rows))  # booleans 0/1, as every CSV of the project

    lines = [
        "| experiment | planner | ours | stones | RMSE (m) | max err (m) | solve median (ms) "
        "| paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ours = "completed" if r["completed"] else f"failed ({r['failure']})"
        if r["trials"] > 1:  # trial 0's outcome, then the rate over the trials
            ours += (
                f"; trials {r['trials_completed']}/{r['trials']} completed "
                f"[{r['success_ci95_lo']:.2f}, {r['success_ci95_hi']:.2f}]"
            )
        lines.append(
            f"| {r['experiment']} | {r['planner']} | {ours} | {r['stones']} | "
            f"{fo(r['rmse_m'])} | {fo(r['max_err_m'])} | "
            f"{fo(r['solve_ms_median'], '{:.2f}')} | {r['paper']} |"
        )
    if any(r["trials"] > 1 for r in rows):
        lines += [
            "",
            "Trials: k/K completed over trials 0..K-1 with the Wilson 95% interval; trial 0 is "
            "the episode of the other columns and the figures, trial t > 0 starts from a "
            "seeded perturbation of the initial state (docs/loops.md#trials).",
        ]
    (out / "results.md").write_text("\n".join(lines) + "\n")


def _ankle_note(e: Experiment) -> str:
    return ", with the ankle strategy" if e.spec.ankle else ""


def _figures(
    exps: list[Experiment], courses: dict[tuple[str, str], Any], out: Path, figures
) -> None:
    """The paper's figures from the runs in ``out``; ``courses``: each experiment's course
    by (name, planner)."""

    def load(name: str, planner: str):
        return figures.load_episode(out / "runs" / f"{name}_{planner}")

    by_fig: dict[str, list[Experiment]] = {}
    for e in exps:
        by_fig.setdefault(e.figure, []).append(e)
    if "fig4" in by_fig:
        rows = []
        for e in by_fig["fig4"]:
            s = load(e.name, e.spec.planner).summary
            rows.append(
                {
                    "case": f"L={e.spec.L:.2f} W={e.spec.W:+.2f}",
                    "planner": _label(e.spec),
                    "rmse_m": s["rmse_m"],
                    "completed": s["completed"],
                    "failure_step": (s["failure"] or {}).get("step"),
                }
            )
        figures.plot_rmse_bars(
            rows, out / "fig4_rmse", title="Profile I: step position RMSE (Fig. 4)"
        )
    for e_list, tag in ((by_fig.get("fig5", []), "fig5"),):
        names = list(dict.fromkeys(e.name for e in e_list))
        for name in names:
            es = [e for e in e_list if e.name == name]
            res = [load(name, e.spec.planner) for e in es]
            labels = [_label(e.spec) for e in es]
            course = courses[(es[0].name, es[0].spec.planner)]
            figures.plot_footprints(
                res,
                out / f"{tag}_footprints_{name}",
                course=course,
                labels=labels,
                title=f"Footprints, Profile {name} (Fig. 5)",
            )
            figures.plot_timing(
                res,
                out / f"fig6_timing_{name}",
                title=f"Step duration and initial DCM, Profile {name} (Fig. 6)",
            )
    for e in by_fig.get("fig7", []):
        if e.spec.planner != "mpc":
            continue
        figures.plot_footprints(
            [load(e.name, "mpc")],
            out / f"fig7_footprints_{e.name}",
            course=courses[(e.name, e.spec.planner)],
            labels=["ALIP-MPC"],
            title=f"ALIP-MPC on Profile {e.spec.profile}{_ankle_note(e)} (Fig. 7)",
        )
    for e in by_fig.get("fig8", []):
        if e.spec.planner != "mpc":
            continue
        figures.plot_push(
            load(e.name, "mpc"),
            out / "fig8_push",
            course=courses[(e.name, e.spec.planner)],
            title=f"ALIP-MPC under the Table II pushes{_ankle_note(e)} (Fig. 8)",
        )
