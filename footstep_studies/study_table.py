"""Paired comparison of tuning-study rows against a reference row.

The studies (:mod:`footstep_studies.controller_settings`, :mod:`footstep_studies.planner_settings`)
walk every candidate over the same tuning episodes, so two candidates are compared episode
by episode: the episodes one completes and the other does not (won / lost) decide, and the
exact two-sided sign test on them says whether the difference is more than the courses'
noise (``p``: the chance of a split at least as uneven if either is equally likely to win a
discordant episode). With 20 pushed seeds and five or so completed, a difference of one or
two episodes has p = 1.0 or 0.5: such a row ties with its reference.

Usage: ``python -m footstep_studies.study_table REF.json [OTHER.json ...] [--ref I]``
(result files of the studies; the reference is row ``I``, default 0, of the first file;
every row of every file is compared with it). Prints a markdown table: the won / lost
columns of the study tables in docs/decisions.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scipy.stats import binomtest

from footstep_studies.controller_settings import KEYS
from footstep_studies.planner_settings import STUDIES as PLANNER_STUDIES

SETTING_KEYS = (*KEYS, *(option for option, _ in PLANNER_STUDIES.values()))
"""Row fields that name a candidate's setting: the studies' loop and planner settings."""

BEFORE_THE_FIELD = {"swing_xy_end": 1.0, "angmom_w": 0.0, "arms": "fixed"}
"""Settings added to the studies' rows later: a row without the field was measured at this
value (the loop before the option existed)."""


def episode_key(e: dict) -> tuple:
    """What identifies a tuning episode across candidates."""
    return (e["profile"], e["seed"], e.get("L"), e.get("pushes"))


def paired(ref: dict, row: dict) -> dict:
    """``row`` against ``ref`` on their common episodes.

    Returns
    -------
    dict
        ``completed``, ``pushed_completed`` (of the common episodes), ``won`` and ``lost``
        (episode keys ``row`` completes and ``ref`` does not, and the reverse) and ``p``
        (exact two-sided sign test on won against lost; 1.0 without discordant episodes).

    Raises
    ------
    ValueError
        If the two rows walked different episode sets.
    """
    a = {episode_key(e): bool(e["completed"]) for e in ref["episodes_detail"]}
    b = {episode_key(e): bool(e["completed"]) for e in row["episodes_detail"]}
    if set(a) != set(b):
        raise ValueError(f"the rows walked different episodes ({len(set(a) ^ set(b))} not in both)")
    won = sorted((k for k in a if b[k] and not a[k]), key=str)
    lost = sorted((k for k in a if a[k] and not b[k]), key=str)
    n = len(won) + len(lost)
    return {
        "completed": sum(b.values()),
        "pushed_completed": sum(v for k, v in b.items() if k[3]),
        "episodes": len(b),
        "won": won,
        "lost": lost,
        "p": binomtest(len(won), n, 0.5).pvalue if n else 1.0,
    }


def setting_of(row: dict, ref: dict | None = None) -> str:
    """The row's settings that differ from ``ref`` (all of them without ``ref``)."""

    def value(r: dict, k: str):
        return r.get(k, BEFORE_THE_FIELD.get(k))

    keys = [k for k in SETTING_KEYS if k in row and (ref is None or value(ref, k) != row[k])]
    return ", ".join(f"{k} {row[k]}" for k in keys) or "as the reference"


def label(key: tuple) -> str:
    """Short name of an episode: ``flat L0.5``, ``II 1004``, ``II 1004 pushed``."""
    profile, seed, L, pushes = key
    name = f"{profile} L{L}" if L is not None else f"{profile} {seed}"
    return name + (" pushed" if pushes else "")


def table(files: list[Path], ref_index: int = 0) -> str:
    """The markdown table of every row of ``files`` against row ``ref_index`` of the first."""
    rows = []
    for f in files:
        doc = json.loads(Path(f).read_text())
        rows += [(f, r) for r in doc if "episodes_detail" in r]
    if not rows:
        raise ValueError("no study rows in the given files")
    if not 0 <= ref_index < len(json.loads(Path(files[0]).read_text())):
        raise ValueError(f"--ref {ref_index}: the first file has no such row")
    ref = json.loads(Path(files[0]).read_text())[ref_index]
    out = [
        f"reference: {setting_of(ref)} ({files[0]}, row {ref_index})",
        "",
        "| setting | completed | pushed completed | won | lost | sign-test p |",
        "|---|---|---|---|---|---|",
    ]
    for _f, r in rows:
        c = paired(ref, r)
        won = ", ".join(map(label, c["won"])) or "-"
        lost = ", ".join(map(label, c["lost"])) or "-"
        out.append(
            f"| {setting_of(r, ref)} | {c['completed']}/{c['episodes']} | {c['pushed_completed']} "
            f"| {won} | {lost} | {c['p']:.2f} |"
        )
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", type=Path, help="study result files (JSON)")
    ap.add_argument("--ref", type=int, default=0, help="reference row of the first file")
    a = ap.parse_args()
    missing = [str(f) for f in a.files if not f.is_file()]
    if missing:
        ap.error(f"no such file: {', '.join(missing)}")
    try:
        print(table(a.files, a.ref))
    except (ValueError, KeyError, json.JSONDecodeError) as e:
        ap.error(str(e))
