"""Help texts and effective defaults of the ``footstep-opt`` options that their parsers
leave open: applied to every sub-command's parser by :func:`document` (so ``--help`` shows
them) and read by ``docs/gen_cli.py`` (the option tables of docs/cli.md)."""

from __future__ import annotations

import argparse

from footstep_opt import limits as L

#: Effective defaults of options whose parser default is None (resolved later).
EFFECTIVE: dict[tuple[str, str], str] = {
    ("solve", "--qp-solver"): "the backend's own",
    ("solve", "--time-limit"): "60",
    ("certify", "--local"): "ipopt, sqp-osqp, sqp-clarabel, sqp-daqp, sqp-osqp-rti",
    ("certify", "--relaxations"): "mccormick-osqp, mccormick-clarabel, mccormick-daqp",
    ("certify", "--episodes"): "random instances",
    ("certify", "--horizon"): "4 (paper generator); drawn in 2..8 (wide)",
    ("certify", "--z-bounds"): "hard (paper generator); drawn per instance (wide)",
    ("certify", "--stones"): "paper (paper generator); drawn per instance (wide)",
    ("run", "--L"): "the profile's (I: 0.4, flat: 0.3)",
    ("run", "--W"): "the profile's (I: 0.15, flat: 0)",
    ("run", "--qp-solver"): "the backend's own",
    ("run", "--steps"): "every stone",
    ("run", "--z-target"): "next (paper with --preset paper)",
    ("run", "--z-bounds"): "soft (hard with --preset paper)",
    ("run", "--stones"): "exact (paper with --preset paper)",
    ("run", "--preset"): "best",
    ("run", "--beta-base"): "0.5 (10 with --preset paper)",
    ("run", "--model"): "the shipped model",
    ("run", "--pushes"): "none",
    ("run", "--qp-weights"): "tuned",
    ("run", "--qp-target"): "the tuned selection's (gait)",
    ("sweep", "--trials"): "1 (trial 0 only)",
    ("sweep", "--shard"): "the whole sweep",
    ("compare", "--L"): "the profile's",
    ("compare", "--W"): "the profile's",
    ("compare", "--steps"): "every stone",
    ("compare", "--model"): "the shipped model",
    ("compare", "--qp-weights"): "tuned",
    ("compare", "--qp-target"): "the tuned selection's (gait)",
    ("compare", "--trials"): "1 (trial 0 only)",
    ("paper", "--trials"): "the config's `trials` (1)",
    ("paper", "--config"): "the packaged paper.toml",
    ("paper", "--workers"): "all cores",
    ("paper", "--model"): "the shipped model",
    ("calibrate", "--prior"): "the built-in prior",
    ("calibrate", "--beta-base"): "10",
    ("report", "--studies"): "the shipped studies.toml",
    ("compare-runs", "--out"): "stdout only",
    ("tune", "--grid-sigma"): "the full grid",
    ("tune", "--grid-position"): "the full grid",
    ("tune", "--grid-lateral"): "the full grid",
    ("tune", "--grid-target"): "the full grid",
    ("report", "--only"): "every study of the list",
}
for (_cmd, _opt), _val in list(EFFECTIVE.items()):
    if _cmd == "run":
        EFFECTIVE.setdefault(("sweep", _opt), _val)

#: Meanings of options that have no help text in their parser.
HELP: dict[str, str] = {
    "--instances": f"number of random problem instances, 1..{L.MAX_INSTANCES}",
    "--seed": f"random seed, 0..{L.MAX_SEED}",
    "--horizon": f"MPC horizon N (steps of preview), 1..{L.MAX_HORIZON}",
    "--scaling-instances": f"instances per N of the time-vs-N table, 1..{L.MAX_INSTANCES}",
    "--scip-time-limit": f"SCIP time limit per instance, s (at most {L.MAX_TIME_LIMIT_S:g})",
    "--gurobi-time-limit": f"Gurobi time limit per instance, s (at most {L.MAX_TIME_LIMIT_S:g})",
    "--sim": "closed loop: reduced-order ALIP (`rom`) or MuJoCo Digit (`mujoco`)",
    "--planner": "`mpc` (the N-step ALIP-MPC) or `qp` (the one-step ALIP-QP baseline)",
    "--backend": "MPC backend (see Backends)",
    "--workers": f"worker processes, 1..{L.MAX_WORKERS}",
    "--out": "output directory",
    "--seeds": f"seeds `A:B` (B exclusive) or a comma list; at most {L.MAX_SEEDS} seeds",
    "--profile": "course: I, II, III, IV, push, flat, field (a random stone field), a shipped "
    "profile name or FILE.toml",
    "--L": "constant step length (I, flat), m",
    "--W": "constant lateral offset (I, flat), m",
    "--steps": f"only the first K stones, 1..{L.MAX_STONES}",
    "--engine": "where episodes run: a local process pool or a Dask cluster",
    "--z-bounds": "the z bounds of the problem: `hard` constraints or `soft` (penalised)",
    "--stones": "paper: boxes on each u^k; exact: boxes on cumulative touchdowns",
}


class DefaultsFormatter(argparse.HelpFormatter):
    """argparse's formatter with every option's default at the end of its help: the
    effective one (:data:`EFFECTIVE`) when the parser's default is None, none for flags,
    required options and help texts that state their default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default is argparse.SUPPRESS or action.required or action.nargs == 0:
            return text
        if "default" in text.lower():
            return text
        eff = getattr(action, "effective_default", None)
        if eff is not None:
            return f"{text} (default: {eff.replace('%', '%%')})"
        if action.default is None or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def document(name: str, parser: argparse.ArgumentParser) -> None:
    """Fill in the help (:data:`HELP`) and effective defaults (:data:`EFFECTIVE`) of the
    sub-command ``name``'s options, and show the defaults in its ``--help``."""
    parser.formatter_class = DefaultsFormatter
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction) or not a.option_strings:
            continue
        first = a.option_strings[0]
        if not a.help:
            a.help = HELP.get(first, a.help)
        eff = EFFECTIVE.get((name, first))
        if eff is not None:
            a.effective_default = eff  # type: ignore[attr-defined]
