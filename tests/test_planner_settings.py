"""``footstep_studies.planner_settings``: each study's first candidate is the shipped
planner, every candidate is a valid option, and bad input is one argparse error."""

from dataclasses import fields

import pytest

from footstep_opt.planner import PlannerOptions
from footstep_studies import planner_settings as ps


@pytest.mark.parametrize("study", ["reach", "tube"])
def test_first_candidate_is_the_shipped_planner(study: str) -> None:
    option, values = ps.STUDIES[study]
    default = {f.name: f.default for f in fields(PlannerOptions)}[option]
    assert values[0] == default
    assert len(set(values)) == len(values) > 1
    for v in values:
        PlannerOptions(**{option: v})  # every candidate is a valid option


def test_arguments_parse() -> None:
    out, only, seeds, study = ps.parse_args(["o.json", "1,2", "--study", "tube"])
    assert (out, only, study) == ("o.json", [1, 2], "tube")
    assert seeds == list(range(1000, 1020))


@pytest.mark.parametrize(
    "args",
    [
        ["o.json", "--pushed-seeds", "5:10"],
        ["o.json", "--study", "nope"],
        ["o.json", "3", "--study", "tube"],
        ["o.json", "a,b"],
    ],
)
def test_bad_arguments_are_one_error(args: list[str], capsys) -> None:
    with pytest.raises(SystemExit) as e:
        ps.parse_args(args)
    assert e.value.code == 2
    assert "error:" in capsys.readouterr().err
