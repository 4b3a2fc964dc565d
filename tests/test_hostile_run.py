"""A small version of ``python -m footstep_studies.hostile_inputs``: generated hostile
command lines, profile and instance files against output folders seeded with sentinel
files give no traceback, no hang, no refusal that is not one error line, and leave every
sentinel file as it was."""

from __future__ import annotations

from footstep_studies.hostile_inputs import FOREIGN, check, generate


def test_the_generator_covers_every_command_and_path_kind():
    cases = generate(400, seed=3)
    assert {c.kind for c in cases} >= {"run", "sweep", "solve", "viability", "bench", "plot"}
    assert {c.out_kind for c in cases} >= {"folder", "taken", "under-file", "read-only", "long"}
    assert any(c.foreign in FOREIGN for c in cases)
    assert any("p.toml" in c.files for c in cases) and any("i.json" in c.files for c in cases)


def test_hostile_inputs_lose_nothing_and_raise_nothing(tmp_path):
    doc = check(80, seed=11, out=tmp_path, subprocess_every=40)
    c = doc["counts"]
    assert c["inputs"] == 80 and c["subprocess_runs"] == 2
    assert c["tracebacks"] == 0, doc["examples"]
    assert c["hangs"] == 0, doc["examples"]
    assert c["files_lost_or_rewritten"] == 0, doc["examples"]
    assert c["bad_refusals"] == 0, doc["examples"]
    assert doc["exit_status"].get("2", 0) > 40  # most inputs are refused
