import numpy as np
import pytest

from pendulab.systems import get_system


@pytest.fixture(scope="session")
def furuta():
    """Furuta plant, thesis variant, parameter set unam2020."""
    return get_system("furuta").model("thesis").plant("unam2020")


@pytest.fixture(scope="session")
def furuta_full():
    return get_system("furuta").model("full").plant("unam2020-full")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_states(rng, n, nx=4, scale=(np.pi, np.pi, 5.0, 5.0)):
    return rng.uniform(-1, 1, size=(n, nx)) * np.asarray(scale)
