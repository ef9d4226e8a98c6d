import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.model.placement import home_configuration


@pytest.fixture(scope="session")
def homes() -> np.ndarray:
    return np.array([home_configuration(a) for a in ARM_NAMES])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def cfg():
    return DEFAULT
