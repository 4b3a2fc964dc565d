"""``constraints.txt`` (``python .ci/lock``) pins every requirement of ``pyproject.toml``,
within its stated range: a dependency added without re-locking fails here."""

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent


def _pins() -> dict[str, str]:
    out = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not an exact pin"
            out[canonicalize_name(name)] = version
    return out


def test_every_requirement_is_pinned_within_its_range() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        reqs += extra
    pins = _pins()
    own = canonicalize_name(project["name"])
    checked = 0
    for text in reqs:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        if name == own:  # footstep_opt[all] names the other extras
            continue
        assert name in pins, f"{req.name} is not in constraints.txt: run python .ci/lock"
        assert req.specifier.contains(pins[name], prereleases=True), (req, pins[name])
        checked += 1
    assert checked >= 15
    assert own not in pins
