"""Motor characterization rig (SPEC §1 `pendulum`): the simulated static-deflection test obeys F eq. 3.1."""

import numpy as np
import pytest

from pendulab.analysis.linearize import linearize
from pendulab.identification.motor import characterize
from pendulab.sim import simulate
from pendulab.systems import resolve


@pytest.fixture(scope="module")
def rig():
    return resolve("pendulum", "unam2020-rig")


@pytest.mark.parametrize("volts", [0.5, 2.0, 3.6])
def test_static_deflection_reproduces_equation_3_1(rig, volts):
    v = rig.params.values
    # ramped like a bench test: a sudden step can throw the light-damped pendulum over the top
    r = simulate(rig, [0.0, 0.0], duration=40.0, u_ff=lambda t: volts * min(t / 10.0, 1.0), substeps=2)
    expected = np.arcsin(v["km"] / v["R"] * volts / v["mgl"])
    assert r.x[-1, 0] == pytest.approx(expected, abs=1e-3)


def test_rig_parameters_come_from_the_tables(rig):
    c = characterize()
    assert rig.params.values["mgl"] == pytest.approx(c.mgl)
    assert 0.05 < c.mgl < 0.06  # Table 3.3: tau_g / sin(phi) for every row


def test_rig_equilibria(rig):
    assert np.linalg.eigvals(linearize(rig, "hanging").A).real.max() < 0
    assert np.linalg.eigvals(linearize(rig, "upright").A).real.max() > 0
