import numpy as np
import pytest

from pendulab import experiment
from pendulab.systems import get_system

MODEL_COPY = ("sliding-mode", "nonlinear-luenberger")


def shipped_experiment_params(select=lambda name: True) -> list:
    """The shipped experiments ``select`` accepts, those that compile a long loop of their own marked slow: a
    model-copy observer or partial feedback linearization on a closed chain with a pendulum (the compound and
    spherical five-bars: 5-12 s each on a cold cache), every run of the compound five-bar (the plain and the
    spherical one bracket it), the five-bar's friction identification (a model-copy observer over the
    friction components) and the Furuta swing-up. The main suite keeps a model-copy observer (fivebar-observer)
    and PFL on the Furuta pendulum and the spherical five-bar (tests/test_pfl.py)."""
    params = []
    for name in filter(select, experiment.shipped_experiments()):
        cfg = experiment.load(name)
        chain = cfg["model"]["name"] in ("fivebar-compound", "fivebar-spherical")
        long = cfg.get("observer", {}).get("type") in MODEL_COPY and (chain or "swing_up" in cfg) or (
            chain and cfg.get("controller", {}).get("type") == "pfl") or cfg["model"]["name"] == "fivebar-compound" or "identify" in cfg
        params.append(pytest.param(name, marks=pytest.mark.slow) if long else name)
    return params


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
