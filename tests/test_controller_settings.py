"""``footstep_studies.controller_settings``: every study holds the shipped loop as a row, and
bad input is one argparse error."""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import footstep_opt.sim.settings as settings
from footstep_studies import controller_settings as cs

ROOT = Path(__file__).resolve().parent.parent


def _shipped(cs) -> tuple:
    return tuple(cs.shipped_settings()[k] for k in cs.KEYS)


def test_shipped_settings_read_the_loop(monkeypatch) -> None:
    new = replace(settings.LOOP, swing_frame="pelvis", height_weight=123.0)
    monkeypatch.setattr(settings, "LOOP", new)
    got = cs.shipped_settings()
    assert got["swing_frame"] == "pelvis" and got["height_w"] == 123.0
    assert got["com_height"] == settings.LOOP.com_height
    assert set(got) == set(cs.KEYS)


@pytest.mark.parametrize(
    "study", ["gait", "arms", "height", "load", "swing", "frame", "arrival", "angmom"]
)
def test_every_study_has_the_shipped_loop_as_a_row(study: str) -> None:
    """A study holds the loop as shipped, once (its first row, except where the docs cite
    the rows by index and the selection came later: ``height``, whose first row is the
    weight shipped before it, and ``arms`` and ``angmom``, whose first rows are the fixed
    arms and no momentum task shipped before them); every other row differs
    from it in the one setting the study is about."""
    cands = cs.candidates(study)
    shipped = _shipped(cs)
    assert len(cs.KEYS) == len(shipped)
    assert all(len(c) == len(cs.KEYS) for c in cands)
    assert cands.count(shipped) == 1
    assert cands.index(shipped) == {"height": 1, "arms": 2, "angmom": 1}.get(study, 0)
    allowed = {"gait": {"com_height", "swing_follow"}, "arms": {"arms", "angmom_w"}}.get(study)
    for c in cands:
        if c == shipped:
            continue
        changed = {k for k, a, b in zip(cs.KEYS, c, shipped, strict=True) if a != b}
        if allowed is None:
            assert len(changed) == 1, changed
        else:
            assert changed and changed <= allowed, changed


@pytest.mark.parametrize(
    "args",
    [["--pushed-seeds", "5:10"], ["--pushed-seeds", "x"], ["--study", "nope"]],
)
def test_bad_arguments_are_one_error(tmp_path: Path, args: list[str]) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "footstep_studies.controller_settings",
            str(tmp_path / "out.json"),
            *args,
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PATH": "/usr/bin:/bin"},  # python -m from the root: no PYTHONPATH
        timeout=120,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert "error:" in r.stderr
    assert not (tmp_path / "out.json").exists()
