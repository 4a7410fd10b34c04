"""Batch rollouts: ensembles of plant parameters × initial states × gains, in one compiled call.

Every rollout runs the arithmetic of :func:`pendulab.sim.simulate`'s loop (same counter-based
noise), in chunks run side by side on a thread per core (the compiled chunk releases the GIL). Loops of open chains with a fixed-step
integrator, no joint friction and no continuous block state (a model-copy observer) advance
16 rollouts in lock-step, so that one SIMD call gives the sines of several (the generated
``lanes``); other loops run one rollout at a time. Rollouts are independent, so the results do not depend on the
number of threads or on how a batch is split into chunks; each is reproduced bit for bit by
``simulate`` with its parameters, gain and seed.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np

from pendulab.errors import ConfigError
from pendulab.mechanics.codegen import ensure_compiled
from pendulab.sim.kernels import LANES
from pendulab.sim.loop import loop_signature, prepare


@dataclass(frozen=True)
class BatchMetric:
    """What each rollout reports about state ``channel`` (deviation from the operating point).

    ``success``: |deviation| ≤ ``threshold`` for every t ≥ ``settle_from`` (and no failure,
    and ``|x[bound_channel]| ≤ bound`` throughout); settling time into ±``band``; ITAE
    ``∫ t |e| dt``. Deviations of wrapped states (supervised loops) are taken modulo 2π.
    """

    channel: str
    threshold: float = float(np.deg2rad(2.0))
    settle_from: float = 5.0
    band: float = float(np.deg2rad(1.0))
    bound_channel: str | None = None  # success also needs |x[bound_channel]| <= bound throughout
    bound: float = float("inf")


COLUMNS = ("failed_at", "success", "settling_time", "itae", "peak_input", "final_deviation", "peak_bound")


@dataclass
class BatchResult:
    """One row per rollout (``COLUMNS``), with the seeds that reproduce each rollout."""

    values: np.ndarray  # (R, len(COLUMNS))
    seeds: np.ndarray
    metric: BatchMetric

    def __len__(self) -> int:
        return self.values.shape[0]

    def column(self, name: str) -> np.ndarray:
        return self.values[:, COLUMNS.index(name)]

    @property
    def success(self) -> np.ndarray:
        return self.column("success") > 0.5


def _stack(value, default: np.ndarray, R: int, field: str) -> np.ndarray:
    if value is None:
        return np.ascontiguousarray(np.broadcast_to(default, (R, *default.shape)), dtype=float)
    arr = np.ascontiguousarray(value, dtype=float)
    if arr.shape != (R, *default.shape):
        raise ConfigError(f"{field} has shape {arr.shape}: need {(R, *default.shape)}")
    return arr


LOCK_STEP_FROM = 4 * LANES  # rollouts: below, the lanes' longer compile (docs/performance.md) outweighs their speed


def runs_in_lanes(lp, rollouts: int, lock_step: bool | None = None) -> bool:
    """Whether a batch of ``rollouts`` of the prepared loop ``lp`` runs in lock-step lanes (see :func:`simulate_batch`)."""
    return lp.config.lock_step and (rollouts >= LOCK_STEP_FROM if lock_step is None else bool(lock_step))


def simulate_batch(plant, x0s, *, metric: BatchMetric, params=None, gains=None, controller_params=None,
                   seeds=None, lock_step: bool | None = None, **loop) -> BatchResult:
    """Run ``len(x0s)`` rollouts of the loop described by ``loop`` (the keywords of ``simulate``).

    ``params`` (R × n_p) replaces the plant's parameter vector per rollout, ``gains``
    (R × n_u × n_x) the controller's gain, ``controller_params`` the model parameters of a
    partial-feedback-linearization controller, ``seeds`` the noise seeds (default 0..R−1).
    Where the loop allows them, lock-step lanes run batches of :data:`LOCK_STEP_FROM` rollouts or more;
    ``lock_step=True`` uses them for any batch, ``False`` runs one rollout at a time (the same results).
    """
    return run_prepared(prepare(plant, **loop), plant, x0s, metric=metric, params=params, gains=gains,
                        controller_params=controller_params, seeds=seeds, lock_step=lock_step)


simulate_batch.__signature__ = loop_signature(simulate_batch)


def run_prepared(lp, plant, x0s, *, metric: BatchMetric, params=None, gains=None, controller_params=None,
                 seeds=None, lock_step: bool | None = None) -> BatchResult:
    """:func:`simulate_batch` of a loop already prepared (``pendulab.sim.loop.prepare``): an ensemble run in
    chunks builds and designs its loop once, then runs only parameter arrays."""
    X0 = np.ascontiguousarray(np.atleast_2d(np.asarray(x0s, float)))
    R = X0.shape[0]
    if X0.shape[1] != plant.nx:
        raise ConfigError(f"initial states have {X0.shape[1]} columns: {plant.name} has {plant.nx} states")
    for ch in (metric.channel, metric.bound_channel or metric.channel):
        if ch not in plant.state_names:
            raise ConfigError(f"metric channel {ch!r}: must be one of {list(plant.state_names)}")
    P = _stack(params, np.asarray(plant.p, float), R, "params")
    K = _stack(gains, lp.K, R, "gains")
    PC = _stack(controller_params, lp.pc, R, "controller_params")
    S = np.arange(R, dtype=np.int64) if seeds is None else np.ascontiguousarray(seeds, dtype=np.int64)
    if S.shape != (R,):
        raise ConfigError(f"seeds has shape {S.shape}: need ({R},)")
    out = np.empty((R, len(COLUMNS)))
    code = lp.module
    lanes = runs_in_lanes(lp, R, lock_step)
    kernel = code.lanes_batch if lanes else code.batch
    names = plant.state_names
    score = (names.index(metric.channel), float(metric.band), float(metric.settle_from), float(metric.threshold),
             names.index(metric.bound_channel or metric.channel), float(metric.bound))
    args = (X0, P, K, PC, S, lp.dt, lp.substeps, lp.tol, lp.FR, lp.L, *lp.block_arguments(), score, out)
    threads = numba.get_num_threads()
    size = -(-R // (8 * threads))  # eight chunks per thread balance the load; each call costs ~0.1 ms
    size = -(-size // LANES) * LANES if lanes else size
    chunks = [(a, min(R, a + size)) for a in range(0, R, size)]
    ensure_compiled(kernel, (*args, *chunks[0]))
    if len(chunks) == 1:
        kernel(*args, *chunks[0])
    else:  # the kernel releases the GIL: the chunks run side by side
        with ThreadPoolExecutor(min(threads, len(chunks))) as pool:
            for done in [pool.submit(kernel, *args, *c) for c in chunks]:
                done.result()
    return BatchResult(out, S, metric)


def converges(plant, controller, *, duration: float = 4.0, tolerance_deg: float = 2.0, channel: str | None = None,
              **loop):
    """``X0 -> success per start``: the nonlinear closed loop of ``controller`` (``loop``: the
    keywords of ``simulate`` such as ``dt``, ``u_limits``, ``encoder``) run from each row of
    ``X0`` for ``duration`` s; a start converges when ``channel`` (default: the second state, the
    pendulum) stays within ``tolerance_deg`` of the reference over the last second. The
    ``converged`` argument of :func:`pendulab.analysis.roa.estimate_roa`."""
    metric = BatchMetric(channel or plant.state_names[1], threshold=float(np.deg2rad(tolerance_deg)),
                         settle_from=duration - 1.0, band=float(np.deg2rad(1.0)))

    def run(X0):
        return simulate_batch(plant, X0, metric=metric, duration=duration, controller=controller, **loop).success

    return run
