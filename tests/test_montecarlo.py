"""Batch rollouts and Monte Carlo: identical to single rollouts, independent of chunks, threads and Dask."""

import json

import numpy as np
import pytest

from pendulab import experiment
from pendulab.experiment import montecarlo as mc
from pendulab.sim import simulate
from pendulab.sim.batch import BatchMetric, simulate_batch
from pendulab.viz.plots import plot_montecarlo, plot_result


@pytest.fixture(scope="module")
def cfg():
    return experiment.load("furuta-montecarlo")


def test_batch_rollout_equals_single_rollout(cfg):
    setup = experiment.build(cfg)
    spec = mc.spec_from_config(cfg, n=6)
    P, seeds, _ = mc.drawn_plants(setup, spec, range(6))
    loop = {**setup.loop, "noise_std": 1e-3}
    res = simulate_batch(setup.sim_plant, np.tile(setup.x0, (6, 1)), metric=BatchMetric("q2", settle_from=2.5),
                         params=P, seeds=seeds, **loop)
    plant = setup.sim_plant.model.plant(setup.sim_plant.params.perturbed(spec.spread, int(seeds[4]), units=spec.vary))
    np.testing.assert_array_equal(plant.p, P[4])
    single = simulate(plant, setup.x0, seed=int(seeds[4]), **loop)
    m = single.metrics()["states"]["q2"]
    assert res.column("itae")[4] == pytest.approx(m["itae"], rel=1e-12)
    assert res.column("settling_time")[4] == pytest.approx(m["settling_time"])
    assert res.column("peak_input")[4] == pytest.approx(np.abs(single.u).max())
    assert res.column("failed_at")[4] == -1 and res.success[4]


def test_lanes_run_the_batches_that_repay_their_compile(cfg):
    """A batch of fewer than LOCK_STEP_FROM rollouts runs one rollout at a time (the same bits, no lanes to compile),
    unless asked; a Monte Carlo run decides once, by its size, for all its chunks."""
    from pendulab.sim.batch import LOCK_STEP_FROM, runs_in_lanes
    from pendulab.sim.loop import prepare

    setup = experiment.build(cfg)
    lp = prepare(setup.sim_plant, **setup.loop)
    assert lp.config.lock_step and LOCK_STEP_FROM == 64
    assert not runs_in_lanes(lp, 63) and runs_in_lanes(lp, 64) and runs_in_lanes(lp, 3, True)
    assert not runs_in_lanes(lp, 10_000, False)
    assert not runs_in_lanes(prepare(setup.sim_plant, **{**setup.loop, "integrator": "dopri5"}), 10_000)


def test_results_do_not_depend_on_chunking(cfg):
    a = mc.run(cfg, mc.spec_from_config(cfg, n=40, chunk=40))
    b = mc.run(cfg, mc.spec_from_config(cfg, n=40, chunk=7))
    np.testing.assert_array_equal(a.index, b.index)
    np.testing.assert_array_equal(a.values, b.values)
    assert a.summary()["success_rate"] == 1.0


def test_interrupt_keeps_finished_samples(cfg, tmp_path):
    def stop_after_first(done, total):
        if done >= 10:
            raise KeyboardInterrupt

    r = mc.run(cfg, mc.spec_from_config(cfg, n=40, chunk=10), progress=stop_after_first)
    assert r.interrupted and len(r.index) == 10
    full = mc.run(cfg, mc.spec_from_config(cfg, n=40, chunk=10))
    np.testing.assert_array_equal(r.values, full.values[:10])
    r.save(tmp_path, replay_worst=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["interrupted"] and s["completed"] == 10 and s["requested"] == 40


def test_files_and_worst_case_replay(cfg, tmp_path):
    import h5py
    from scipy.io import loadmat

    r = mc.run(cfg, mc.spec_from_config(cfg, n=20, worst=2))
    r.save(tmp_path, with_replay=plot_result)
    plot_montecarlo(r, tmp_path)
    rows = np.loadtxt(tmp_path / "samples.csv", delimiter=",", skiprows=1)
    assert rows.shape[0] == 20
    header = (tmp_path / "samples.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["index", "seed"] and "m1" in header and "itae" in header
    np.testing.assert_allclose(loadmat(tmp_path / "montecarlo.mat")["values"], r.values)
    with h5py.File(tmp_path / "montecarlo.h5") as h:
        np.testing.assert_allclose(h["values"][...], r.values)
    assert (tmp_path / "montecarlo.png").stat().st_size > 1000 and (tmp_path / "envelope.png").stat().st_size > 1000
    worst = sorted((tmp_path / "worst").iterdir())
    assert len(worst) == 2
    idx = int(worst[0].name.split("sample")[1])
    replay = r.replay(idx)
    assert replay.metrics()["states"]["q2"]["itae"] == pytest.approx(r.values[list(r.index).index(idx), 3], rel=1e-12)


@pytest.mark.slow
def test_dask_local_cluster_equals_local_run(cfg):
    client = mc.connect("local:2")
    try:
        d = mc.run(cfg, mc.spec_from_config(cfg, n=30, chunk=8), client=client)
    finally:
        client.close()
    local = mc.run(cfg, mc.spec_from_config(cfg, n=30, chunk=30))
    np.testing.assert_array_equal(d.index, local.index)
    np.testing.assert_array_equal(d.values, local.values)
    assert d.workers != "local"


def _batch_both_ways(plant, X0, P, seeds, **loop):
    """The same batch one rollout at a time and in lock-step lanes."""
    from pendulab.sim.loop import prepare

    assert prepare(plant, **loop).config.lock_step
    metric = BatchMetric("q2", threshold=np.deg2rad(2.0), settle_from=1.0, band=np.deg2rad(1.0), bound_channel="q1",
                         bound=50.0)
    return [simulate_batch(plant, X0, metric=metric, params=P, seeds=seeds, lock_step=lanes, **loop).values
            for lanes in (False, True)]


@pytest.mark.parametrize("with_observer", [pytest.param(False, marks=pytest.mark.slow), True])
def test_lock_step_lanes_equal_the_general_batch_kernel(cfg, with_observer):
    """Bit for bit, for a batch that is not a multiple of the lanes, with diverging rollouts among them."""
    import numba

    setup = experiment.build(cfg)
    spec = mc.spec_from_config(cfg, n=37)
    P, seeds, _ = mc.drawn_plants(setup, spec, range(37))
    X0 = np.tile(setup.x0, (37, 1))
    X0[5, 3] = 1e200  # overflows within the first period
    X0[11, 2] = np.inf  # fails at the first sample
    loop = dict(setup.loop, duration=1.5, noise_std=1e-3 if with_observer else 0.0)
    if not with_observer:
        loop.update(observer=None, encoder=None, xhat0=None)
    general, lanes = _batch_both_ways(setup.sim_plant, X0, P, seeds, **loop)
    np.testing.assert_array_equal(general, lanes)
    assert general[11, 0] == 0 and general[5, 0] > 0 and np.sum(general[:, 0] < 0) == 35
    numba.set_num_threads(1)
    try:
        _, one_thread = _batch_both_ways(setup.sim_plant, X0, P, seeds, **loop)
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    np.testing.assert_array_equal(one_thread, lanes)
