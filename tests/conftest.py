import numpy as np
import pytest

from footstep_opt.experiments.instance_gen import random_instance


@pytest.fixture(scope="session")
def instances():
    """Twenty random walking instances (N = 4), the same in every test."""
    rng = np.random.default_rng(123)
    return [random_instance(rng, 4) for _ in range(20)]
