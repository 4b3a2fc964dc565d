import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance


@pytest.fixture(scope="session")
def instances():
    """Twenty random walking instances (N = 4), the same in every test."""
    rng = np.random.default_rng(123)
    return [random_instance(rng, 4) for _ in range(20)]


def pytest_terminal_summary(terminalreporter):
    """Print how many malformed inputs the property-based tests tried."""
    import sys

    for name, mod in list(sys.modules.items()):
        if name.endswith("test_hostile_input") and hasattr(mod, "COUNT"):
            c = mod.COUNT
            terminalreporter.write_line(
                f"hostile input: {sum(c.values())} malformed inputs tried ({c}); each got one "
                "'error: <where>: <what>' line and exit status 2"
            )
