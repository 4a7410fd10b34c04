import numpy as np
import pytest

from pendulab.systems import compile_models, get_system


def pytest_configure(config):
    """Compile every shipped model once per session, on every core, before the tests (and the xdist
    workers) start: on a cold cache the five-bar family's derivations then run side by side instead
    of inside whichever test first uses a model. Warm, it only loads them."""
    if not hasattr(config, "workerinput") and not config.option.collectonly:
        compile_models()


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
