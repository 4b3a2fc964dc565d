"""``footstep-opt compare-runs``: do two report or sweep folders (from two machines, two
stacks, two commits) agree, group by group?

Groups are matched by their key columns (``GROUP_KEYS`` of the aggregate, and the study
folder in a report folder). Two groups agree when

* **success**: their Wilson 95% intervals of completed k/K overlap;
* **RMSE**: both have no completed episode, or the medians differ by at most the larger
  of their interquartile ranges and :data:`RMSE_TOL_M` (so two single-episode groups must
  agree to 0.5 mm).

For each group the first differing episode is named: the first (in folder A's order)
whose spec has a different ``completed``, failure step or ``rmse_m`` (beyond
:data:`EPISODE_RMSE_TOL_M`) in folder B, or no row there. It is shown for information;
the verdict is the group's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from footstep_opt.experiments.report import group_key, group_stats, machine_line, rmse_by_group

RMSE_TOL_M = 5e-4
"""The smallest RMSE-median difference two groups may have and still agree, m."""
EPISODE_RMSE_TOL_M = 1e-9
"""Episodes with ``rmse_m`` closer than this are the same (rounding of the CSV text), m."""


class CompareError(ValueError):
    """A folder that is missing or holds no sweep."""


def _sweeps(folder: Path) -> dict[str, Path]:
    """``{study: sweep folder}``: the folder itself (study ``""``) when it is a sweep, else
    its sub-folders that are (a report folder)."""
    if not folder.is_dir():
        raise CompareError(f"{folder}: no such folder")
    if (folder / "aggregate.json").exists():
        return {"": folder}
    subs = {d.name: d for d in sorted(folder.iterdir()) if (d / "aggregate.json").exists()}
    if not subs:
        raise CompareError(f"{folder}: no aggregate.json in it or its sub-folders (not a sweep)")
    return subs


def _episode_key(row: dict[str, Any]) -> tuple:
    """The episode's spec and trial (empty, in files written before trials: trial 0)."""
    from footstep_opt.experiments.sweep import _row_key

    return _row_key(row)


def _failure_step(row: dict[str, Any]) -> Any:
    from footstep_opt.experiments.sweep import failure_step

    return failure_step(row)


def _rmse(row: dict[str, Any]) -> float | None:
    try:
        return float(row.get("rmse_m"))
    except (TypeError, ValueError):
        return None


def load(folder: str | Path) -> dict[str, Any]:
    """The groups, rows and provenance of a report or sweep folder."""
    from footstep_opt.experiments.sweep import GROUP_KEYS, read_rows

    groups: dict[tuple, dict[str, Any]] = {}
    rows: dict[tuple, dict[tuple, dict[str, Any]]] = {}
    prov = None
    for study, d in _sweeps(Path(folder)).items():
        doc = json.loads((d / "aggregate.json").read_text())
        prov = prov or doc.get("provenance")
        csv_rows = read_rows(d / "episodes.csv")
        rmses = rmse_by_group(csv_rows)
        for g in doc["groups"]:
            key = tuple(str(g[k]) for k in GROUP_KEYS)
            groups[(study, *key)] = {"group": g, "stats": group_stats(g, rmses.get(key))}
        for r in csv_rows:  # the last row of an episode wins, an error row never over a result
            per = rows.setdefault((study, *group_key(r)), {})
            k = _episode_key(r)
            if k not in per or not r.get("error") or per[k].get("error"):
                per[k] = r
    return {"groups": groups, "rows": rows, "provenance": prov}


def _differs(a: dict[str, Any], b: dict[str, Any] | None) -> str | None:
    if b is None:
        return "no row in B"
    out = []
    from footstep_opt.experiments.sweep import completed

    if completed(a) != completed(b):
        out.append(f"completed {completed(a)} / {completed(b)}")
    fa, fb = _failure_step(a), _failure_step(b)
    if fa != fb:
        out.append(f"failure step {fa} / {fb}")
    ra, rb = _rmse(a), _rmse(b)
    if (ra is None) != (rb is None) or (ra is not None and abs(ra - rb) > EPISODE_RMSE_TOL_M):
        out.append(f"rmse {_fmt(ra, '{:.5f}')} / {_fmt(rb, '{:.5f}')}")
    return ", ".join(out) or None


def _describe(row: dict[str, Any]) -> str:
    from footstep_opt.episode import read_bool

    text = f"{row.get('profile')} seed {row.get('seed')}"
    if row.get("L_m") not in (None, "", "None"):
        text += f" L={row.get('L_m')} W={row.get('W_m')}"
    if read_bool(row.get("ankle")):
        text += " ankle on"
    if row.get("trial") not in (None, "", "0"):  # trial 0 is the episode itself
        text += f" trial {row.get('trial')}"
    return text


def first_difference(rows_a: dict[tuple, dict], rows_b: dict[tuple, dict]) -> str:
    """The first episode of A that differs in B (``"-"`` when none does)."""
    for k, a in rows_a.items():
        why = _differs(a, rows_b.get(k))
        if why:
            return f"{_describe(a)}: {why}"
    extra = [k for k in rows_b if k not in rows_a]
    if extra:
        return f"{_describe(rows_b[extra[0]])}: no row in A"
    return "-"


def _fmt(v: float | None, fmt: str = "{:.4f}") -> str:
    return "-" if v is None else fmt.format(v)


def _cell(st: dict[str, Any] | None) -> tuple[str, str]:
    if st is None:
        return "missing", "-"
    lo, hi = st["ci"]
    rmse = _fmt(st["rmse"]) + (f" (IQR {_fmt(st['iqr'])})" if st["iqr"] is not None else "")
    return f"{st['k']}/{st['n']} [{lo:.2f}, {hi:.2f}]", rmse


def agree(a: dict[str, Any] | None, b: dict[str, Any] | None) -> tuple[bool, bool]:
    """(success agrees, RMSE agrees) of two groups' :func:`group_stats` (module docstring)."""
    if a is None or b is None:
        return False, False
    ok_success = a["ci"][0] <= b["ci"][1] and b["ci"][0] <= a["ci"][1]
    if a["rmse"] is None or b["rmse"] is None:
        ok_rmse = a["rmse"] is None and b["rmse"] is None
    else:
        tol = max(a["iqr"] or 0.0, b["iqr"] or 0.0, RMSE_TOL_M)
        ok_rmse = abs(a["rmse"] - b["rmse"]) <= tol
    return ok_success, ok_rmse


def compare(dir_a: str | Path, dir_b: str | Path) -> tuple[bool, str]:
    """(every group agrees, the Markdown report) of two folders."""
    A, B = load(dir_a), load(dir_b)
    keys = list(A["groups"]) + [k for k in B["groups"] if k not in A["groups"]]
    lines = [
        f"A: `{dir_a}`. {machine_line(A['provenance'])}",
        "",
        f"B: `{dir_b}`. {machine_line(B['provenance'])}",
        "",
        "Success agrees when the Wilson 95% intervals overlap; RMSE when the medians differ "
        f"by at most the larger IQR (and at least {RMSE_TOL_M * 1e3:g} mm is allowed).",
        "",
        "| study | planner | backend | profile | N | options | A completed [95% CI] | "
        "B completed [95% CI] | A RMSE (m) | B RMSE (m) | success | RMSE | "
        "first differing episode |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    all_ok = True
    for key in keys:
        ga, gb = A["groups"].get(key), B["groups"].get(key)
        sa, sb = (ga or {}).get("stats"), (gb or {}).get("stats")
        ok_s, ok_r = agree(sa, sb)
        all_ok = all_ok and ok_s and ok_r
        (ca, ra), (cb, rb) = _cell(sa), _cell(sb)
        diff = first_difference(A["rows"].get(key, {}), B["rows"].get(key, {}))
        study = key[0] or "-"
        cells = [study, *key[1:], ca, cb, ra, rb]
        cells += ["agree" if ok_s else "**differ**", "agree" if ok_r else "**differ**", diff]
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    n_bad = sum(1 for line in lines if "**differ**" in line)
    lines += ["", "All groups agree." if all_ok else f"{n_bad} of {len(keys)} groups differ."]
    return all_ok, "\n".join(lines) + "\n"
