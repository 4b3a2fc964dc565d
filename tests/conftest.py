import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance


@pytest.fixture(scope="session")
def instances():
    """Twenty random walking instances (N = 4), the same in every test."""
    rng = np.random.default_rng(123)
    return [random_instance(rng, 4) for _ in range(20)]


EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


@pytest.fixture(scope="session")
def load_experiment():
    """``load_experiment(name)``: the script ``experiments/NAME.py`` as a module (the
    scripts are not part of the package; they import each other as ``experiments.*``, so
    the repository root is on the path while one loads)."""

    def load(name: str):
        root = str(EXPERIMENTS.parent)
        sys.path.insert(0, root)
        try:
            spec = importlib.util.spec_from_file_location(name, EXPERIMENTS / f"{name}.py")
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
        finally:
            sys.path.remove(root)
        return mod

    return load


def pytest_terminal_summary(terminalreporter):
    """Print how many malformed inputs the property-based tests tried (issue 12)."""
    import sys

    for name, mod in list(sys.modules.items()):
        if name.endswith("test_hostile_input") and hasattr(mod, "COUNT"):
            c = mod.COUNT
            terminalreporter.write_line(
                f"hostile input: {sum(c.values())} malformed inputs tried ({c}); each got one "
                "'error: <where>: <what>' line and exit status 2"
            )
