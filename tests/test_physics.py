"""Physics invariants: energy conservation without friction or input, dissipation with friction."""

import numpy as np
from scipy.integrate import solve_ivp

from pendulab.sim import simulate


def frictionless(plant):
    return plant.model.plant(plant.params.with_values(d1=0.0, d2=0.0, bm=0.0, ke=0.0))


def test_energy_drift_frictionless_unforced_adaptive(furuta):
    plant = frictionless(furuta)
    x0 = np.array([0.0, np.deg2rad(175.0), 0.5, 0.0])
    sol = solve_ivp(lambda t, x: plant.rhs(x, [0.0]), (0.0, 10.0), x0, method="DOP853",
                    rtol=1e-13, atol=1e-13, dense_output=False, t_eval=np.linspace(0, 10, 201))
    E = np.array([plant.energy(x) for x in sol.y.T])
    scale = np.abs(E).max()
    assert np.abs(E - E[0]).max() / scale < 1e-9


def test_energy_drift_compiled_rk4_kernel(furuta):
    plant = frictionless(furuta)
    x0 = np.array([0.0, np.deg2rad(175.0), 0.5, 0.0])
    r = simulate(plant, x0, duration=10.0, dt=1e-3, substeps=4)
    E = np.array([plant.energy(x) for x in r.x])
    assert np.abs(E - E[0]).max() / np.abs(E).max() < 1e-7


def test_friction_dissipates_energy(furuta):
    r = simulate(furuta, [0.0, np.deg2rad(175.0), 0.0, 0.0], duration=5.0, dt=1e-3, substeps=2)
    E = np.array([furuta.energy(x) for x in r.x])
    assert np.all(np.diff(E) <= 1e-9 * np.abs(E).max())  # up to the RK4 truncation error
    assert E[-1] < E[0]


def test_kernel_matches_tight_reference_integration(furuta):
    x0 = np.array([0.0, np.deg2rad(175.0), 0.0, 0.0])
    r = simulate(furuta, x0, duration=3.0, dt=1e-3, substeps=4)
    sol = solve_ivp(lambda t, x: furuta.rhs(x, [0.0]), (0.0, 3.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=r.t)
    err4 = np.abs(r.x - sol.y.T).max()
    err8 = np.abs(simulate(furuta, x0, duration=3.0, dt=1e-3, substeps=8).x - sol.y.T).max()
    assert err4 < 1e-5
    assert err4 / err8 > 10  # high-order convergence: halving the step divides the error by >= ~16
