"""Monte Carlo robustness: an experiment file rerun over plants drawn around the nominal one.

Rollout ``r`` of a run with seed ``S`` draws its plant with ``SeedSequence([S, r])`` (each
parameter whose unit is in ``vary`` scaled by U(1 − spread, 1 + spread)) and uses the same
seed for its measurement noise, while every design keeps the nominal plant. A rollout's
outcome therefore depends only on ``(S, r)``: chunk sizes, thread counts and Dask workers do
not change it, an interrupted run keeps its finished chunks, and any sample is replayed
exactly (:meth:`MonteCarloResult.replay`).
"""

from __future__ import annotations

import json
import time
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError, SimulationError
from pendulab.experiment import runner
from pendulab.io.outputs import atomic_write, recorded_interrupt
from pendulab.params import parameter_rows
from pendulab.sim import simulate
from pendulab.sim.batch import COLUMNS, LOCK_STEP_FROM, BatchMetric, run_prepared
from pendulab.sim.loop import memory_bytes, prepare
from pendulab.sim.result import to_json

INERTIAL = ("kg", "kg m^2")


def draw_seed(seed: int, index: int) -> int:
    """The seed of rollout ``index`` in a run seeded ``seed`` (plant draw and noise)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0] % (2**63))


@dataclass
class MonteCarloSpec:
    """What to vary and what counts as success; ``channel`` defaults to the last position."""

    n: int
    seed: int = 0
    spread: float = 0.2
    vary: tuple[str, ...] = INERTIAL
    channel: str | None = None
    threshold: float = float(np.deg2rad(2.0))
    settle_from: float | None = None  # default: the second half of the run
    band: float = float(np.deg2rad(1.0))
    worst: int = 3
    chunk: int = 250
    bound_channel: str | None = None  # a state limit (a rail, a cable): success needs |x| <= bound throughout
    bound: float = float("inf")

    def metric(self, setup) -> BatchMetric:
        channel = self.channel or setup.plant.output_names[-1]
        settle = self.settle_from if self.settle_from is not None else setup.loop["duration"] / 2
        bounded = self.bound_channel or (setup.plant.output_names[0] if np.isfinite(self.bound) else None)
        return BatchMetric(channel, self.threshold, settle, self.band, bounded, self.bound)


def spec_from_config(cfg: dict, **overrides) -> MonteCarloSpec:
    """Spec from the experiment's ``[montecarlo]`` table, with CLI overrides (None = keep); the state limit of
    ``[expect]`` (``bound_channel``, ``bound_below``: a rail, a cable) fails a rollout that leaves it."""
    mc = dict(cfg.get("montecarlo", {}))
    expect = cfg.get("expect", {})
    vals = {
        "n": mc.get("n", 100), "seed": mc.get("seed", 0), "spread": mc.get("spread", 0.2),
        "vary": tuple(mc.get("vary", INERTIAL)), "channel": mc.get("channel"),
        "threshold": float(np.deg2rad(mc.get("threshold_deg", 2.0))), "settle_from": mc.get("settle_from"),
        "band": float(np.deg2rad(mc.get("band_deg", 1.0))), "worst": mc.get("worst", 3), "chunk": mc.get("chunk", 250),
        "bound_channel": expect.get("bound_channel"), "bound": float(expect.get("bound_below", np.inf)),
    }
    vals.update({k: v for k, v in overrides.items() if v is not None})
    for name, least in (("n", 1), ("seed", 0), ("worst", 0), ("chunk", 1)):
        v = vals[name]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
            raise ConfigError(f"montecarlo {name} = {v!r} (--{name} or [montecarlo] {name}): must be a whole number "
                              f">= {least}")
    need, have = 8.0 * vals["n"] * (len(COLUMNS) + 3), memory_bytes()  # a row per sample, its index and seeds
    if need > have / 2:
        raise ConfigError(f"montecarlo n = {vals['n']!r} (--n or [montecarlo] n): its samples would need "
                          f"{need / 2**30:.3g} GiB, this machine has {have / 2**30:.3g} GiB; run fewer")
    if not 0 <= vals["spread"] < 1:
        raise ConfigError(f"montecarlo spread = {vals['spread']!r} (--spread or [montecarlo] spread): must be in [0, 1)")
    for name in ("threshold", "band"):
        if not vals[name] > 0:
            raise ConfigError(f"montecarlo {name}_deg = {np.rad2deg(vals[name])!r}: must be > 0 degrees")
    return MonteCarloSpec(**vals)


def drawn_parameters(params, spec: MonteCarloSpec, index: int, seed: int | None = None):
    """The parameter set of rollout ``index``: ``params`` perturbed with the rollout's seed (``seed``, when the
    caller has it already)."""
    return params.perturbed(spec.spread, draw_seed(spec.seed, index) if seed is None else seed, units=spec.vary)


def drawn_plants(setup, spec: MonteCarloSpec, indices) -> tuple[np.ndarray, np.ndarray, dict]:
    """Parameter vectors, seeds and the varied values (name -> one per rollout) of the rollouts ``indices``."""
    base = setup.sim_plant
    present = set(base.params.units.values())
    unknown = [u for u in spec.vary if u not in present]
    if unknown and (tuple(spec.vary) != INERTIAL or len(unknown) == len(spec.vary)):
        raise ConfigError(f"montecarlo vary = {list(spec.vary)!r}: no parameter of {base.params.name!r} has the unit"
                          f"{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; its units are "
                          f"{', '.join(map(repr, sorted(present)))}")
    seeds = np.array([draw_seed(spec.seed, r) for r in indices], dtype=np.int64)
    draws = [drawn_parameters(base.params, spec, r, int(s)) for r, s in zip(indices, seeds)]
    P = parameter_rows(base.model, draws)
    names = [k for k in base.params.values if base.params.units.get(k) in spec.vary]
    return P, seeds, {k: np.array([d.values[k] for d in draws]) for k in names}


_PREPARED: dict = {}  # run token -> (setup, prepared loop): one run's experiment, built and designed once


def prepared(config: dict, run: str):
    """``(setup, loop)`` of the experiment of run ``run``, built, designed and prepared once per process (and per
    Dask worker) however many chunks the run has; a new run builds afresh (its files may have changed)."""
    if run not in _PREPARED:
        setup = runner.build(config)
        _PREPARED.clear()  # one run at a time
        _PREPARED[run] = (setup, prepare(setup.sim_plant, **setup.loop))
    return _PREPARED[run]


def new_run() -> str:
    """A token naming one run (of :func:`run` or of a tuning) across its chunks."""
    return uuid.uuid4().hex


def run_chunk(config: dict, spec: MonteCarloSpec, indices, gains=None, params=None, seeds=None,
              run: str | None = None) -> np.ndarray:
    """Rows (``COLUMNS``) of the rollouts ``indices``; a pure function of its arguments (Dask task). ``params``,
    ``seeds``: the rollouts' drawn parameter vectors and seeds, when the caller has drawn them already; ``run``:
    the token of the run the chunk belongs to (chunks of one run share one build; None: build for this chunk)."""
    setup, loop = prepared(config, run or new_run())
    if params is None:
        params, seeds, _ = drawn_plants(setup, spec, indices)
    X0 = np.tile(setup.x0, (len(indices), 1))
    G = None if gains is None else np.broadcast_to(gains, (len(indices), *np.shape(gains)))
    return run_prepared(loop, setup.sim_plant, X0, metric=spec.metric(setup), params=params, seeds=seeds,
                        gains=G, lock_step=spec.n >= LOCK_STEP_FROM).values  # one kernel for every chunk of a run


@dataclass
class MonteCarloResult:
    """Per-sample rows, the spec, and whether the run was interrupted."""

    config: dict
    spec: MonteCarloSpec
    index: np.ndarray
    values: np.ndarray
    seconds: float
    interrupted: bool = False
    workers: str = "local"
    varied: dict = field(default_factory=dict)  # parameter name -> drawn values
    run: str = field(default_factory=lambda: new_run())  # the run's token: replays reuse its build

    def column(self, name: str) -> np.ndarray:
        return self.values[:, COLUMNS.index(name)]

    def summary(self) -> dict:
        ok = self.column("success") > 0.5
        stats = {}
        for name in ("settling_time", "itae", "peak_input", "final_deviation"):
            v = self.column(name)
            finite = v[np.isfinite(v)]
            stats[name] = ({"mean": float(finite.mean()), "std": float(finite.std()), "median": float(np.median(finite)),
                            "p05": float(np.percentile(finite, 5)), "p95": float(np.percentile(finite, 95)),
                            "max": float(finite.max()), "non_finite": int((~np.isfinite(v)).sum())}
                           if finite.size else {"non_finite": int(v.size)})
        return {
            "experiment": self.config.get("name"), "requested": self.spec.n, "completed": int(len(self.index)),
            "interrupted": self.interrupted, "seed": self.spec.seed, "spread": self.spec.spread,
            "vary_units": list(self.spec.vary), "channel": self.spec.channel, "threshold_rad": self.spec.threshold,
            "settle_from_s": self.spec.settle_from, "success_rate": float(ok.mean()) if ok.size else 0.0,
            "failures": int((~ok).sum()), "distributions": stats, "seconds": self.seconds, "workers": self.workers,
            "worst": self.worst_indices().tolist(),
        }

    def worst_indices(self) -> np.ndarray:
        """Failed samples first, then the largest ITAE."""
        if not len(self.index):
            return np.zeros(0, int)
        itae = np.nan_to_num(self.column("itae"), nan=np.inf)
        order = np.lexsort((-itae, self.column("success")))  # failures (success 0) first, then largest ITAE
        return self.index[order[: self.spec.worst]]

    def replay(self, index: int):
        """Full trajectory of sample ``index`` (identical to its batch rollout)."""
        setup, _ = prepared(self.config, self.run)
        plant = setup.sim_plant.model.plant(drawn_parameters(setup.sim_plant.params, self.spec, index))
        return simulate(plant, setup.x0, seed=draw_seed(self.spec.seed, index), **{**setup.loop, "name": f"sample {index}"})

    def save(self, out, replay_worst: bool = True, with_replay=None) -> list[Path]:
        """``samples.csv``, ``summary.json``, ``montecarlo.mat``, ``montecarlo.h5`` and, replayed, the worst
        cases in ``worst/RANK-sampleINDEX/`` (``with_replay(result, folder)`` may add files there, e.g.
        plots; it returns their paths)."""
        import h5py  # deferred: h5py loads only when a Monte Carlo run is saved
        from scipy.io import savemat  # deferred: SciPy submodules load on use

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        seeds = np.array([draw_seed(self.spec.seed, r) for r in self.index], dtype=np.int64)
        names = list(self.varied)
        floats = np.column_stack([*[self.varied[k] for k in names], self.values]) if len(self.index) \
            else np.zeros((0, len(names) + len(COLUMNS)))
        cols = np.empty((len(self.index), 2 + floats.shape[1]), dtype=object)  # exact integers, not doubles:
        cols[:, 0], cols[:, 1], cols[:, 2:] = self.index.tolist(), seeds.tolist(), floats  # a seed needs 63 bits
        header = ",".join(["index", "seed", *names, *COLUMNS])
        paths = [out / "samples.csv", out / "summary.json", out / "montecarlo.mat", out / "montecarlo.h5"]
        fmt = ["%d", "%d"] + ["%.10g"] * floats.shape[1]
        atomic_write(paths[0], lambda f: np.savetxt(f, cols, delimiter=",", header=header, comments="", fmt=fmt))
        summary = self.summary()
        atomic_write(paths[1], lambda f: f.write(to_json(summary).encode()))
        mat = {"index": self.index, "seed": seeds, "values": self.values, "columns": np.array(COLUMNS, dtype=object),
               **{f"param_{k}": v for k, v in self.varied.items()}}
        atomic_write(paths[2], lambda f: savemat(f, mat))

        def write_h5(f):
            with h5py.File(f, "w") as h:
                for k, v in mat.items():
                    h.create_dataset(k, data=np.asarray(v).astype("S") if k == "columns" else v)
                h.attrs["summary"] = json.dumps(summary, default=str)

        atomic_write(paths[3], write_h5)
        if replay_worst:
            for rank, idx in enumerate(self.worst_indices()):
                res = self.replay_or_partial(int(idx))
                folder = out / "worst" / f"{rank + 1:02d}-sample{int(idx)}"
                paths += res.save(folder)
                if with_replay is not None:
                    paths += with_replay(res, folder)
        return paths

    def replay_or_partial(self, index: int):
        """:meth:`replay`, or for a sample that failed, the samples it computed up to the failure."""
        try:
            return self.replay(index)
        except SimulationError as e:
            return e.partial


def run(config, spec: MonteCarloSpec, *, client=None, progress=None) -> MonteCarloResult:
    """Run ``spec.n`` samples in chunks, locally (all cores) or on a Dask ``client``.

    ``progress(done, total)`` is called as chunks finish. Ctrl-C stops after the chunks in
    flight and returns the finished samples with ``interrupted=True``.
    """
    cfg = config if isinstance(config, dict) else runner.load(config)
    token = new_run()
    setup, _ = prepared(cfg, token)
    if not hasattr(setup.sim_plant, "params") or setup.sim_plant.params is None:
        raise ConfigError("montecarlo needs a nonlinear system with a parameter set (model.name, model.parameter_set)")
    metric = spec.metric(setup)
    spec = replace(spec, channel=metric.channel, settle_from=metric.settle_from)
    chunks = [np.arange(a, min(a + spec.chunk, spec.n)) for a in range(0, spec.n, spec.chunk)]
    done: dict[int, np.ndarray] = {}
    drawn: dict[int, dict] = {}
    t0 = time.perf_counter()
    say = progress or (lambda d, t: None)
    with recorded_interrupt() as stopped:
        try:
            if client is None:
                for c in chunks:
                    if stopped():
                        break
                    P, seeds, drawn[int(c[0])] = drawn_plants(setup, spec, c)
                    done[int(c[0])] = run_chunk(cfg, spec, c, params=P, seeds=seeds, run=token)
                    say(sum(len(v) for v in done.values()), spec.n)
            else:
                from distributed import as_completed  # deferred: Dask loads only for --dask runs

                futures = {}
                for c in chunks:  # the workers get parameter arrays; each builds the loop once
                    P, seeds, drawn[int(c[0])] = drawn_plants(setup, spec, c)
                    futures[client.submit(run_chunk, cfg, spec, c, None, P, seeds, token, pure=True)] = int(c[0])
                for fut in as_completed(futures):
                    if stopped():
                        break
                    done[futures[fut]] = fut.result()
                    say(sum(len(v) for v in done.values()), spec.n)
        except KeyboardInterrupt:
            pass
        interrupted = stopped() or len(done) < len(chunks)
    starts = sorted(done)
    index = np.concatenate([np.arange(s, s + len(done[s])) for s in starts]) if starts else np.zeros(0, int)
    values = np.concatenate([done[s] for s in starts]) if starts else np.zeros((0, len(COLUMNS)))
    varied = {k: np.concatenate([drawn[s][k] for s in starts]) for k in drawn[starts[0]]} if starts else {}
    return MonteCarloResult(cfg, spec, index, values, time.perf_counter() - t0, interrupted,
                            "local" if client is None else str(getattr(client, "scheduler_info", lambda: {})().get("address", "dask")),
                            varied, token)


def connect(address: str, timeout: float = 5.0):
    """A Dask client: ``local:N`` starts a local cluster of N worker processes, ``tcp://HOST:PORT`` joins a
    running scheduler (refused when none answers within ``timeout`` s)."""
    from distributed import Client, LocalCluster  # deferred: Dask loads only for --dask runs

    if address.startswith("local:"):
        n = address.split(":", 1)[1]
        if not (n.isdigit() and int(n) >= 1):
            raise ConfigError(f"--dask = {address!r}: expected local:N with a whole number N >= 1 of workers")
        return Client(LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True, dashboard_address=None))
    scheme, _, rest = address.partition("://")
    host, _, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls") or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError(f"--dask = {address!r}: expected local:N (N local workers) or a scheduler address "
                          "tcp://HOST:PORT with a port from 1 to 65535")
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as e:
        raise ConfigError(f"--dask = {address!r}: no Dask scheduler answered there within {timeout:g} s; start one "
                          "with `dask scheduler` and give the address it prints, or run local:N workers") from e
