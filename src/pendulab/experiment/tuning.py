"""Automatic Q/R tuning: diagonal LQR weights searched in log-space against a Monte Carlo ensemble.

The cost of weights ``(Q, R)`` is the mean (or a quantile) of the ITAE of the experiment's
metric channel over a fixed ensemble of drawn plants (common random numbers: the same draws
for every candidate), plus a penalty of 1000 per failed fraction. The actuator limits of the
experiment stay in force in every rollout, so a gain that needs more than the actuator gives
pays through saturation and failures. The search is SciPy's bounded Nelder–Mead from the
file's weights — deterministic for a given seed. Thesis B tuned the same weights by hand
against ITAE.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pendulab.control import lqr
from pendulab.errors import ConfigError, DesignError
from pendulab.experiment import montecarlo as mc, runner

FAILURE_PENALTY = 1000.0


@dataclass
class TuneResult:
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    cost: float
    initial_cost: float
    success_rate: float
    evaluations: int
    n: int  # ensemble size of every evaluation
    quantile: float | None  # None: the mean ITAE
    seed: int
    history: list = field(default_factory=list)  # (evaluation, cost, log10 weights...)

    def as_dict(self) -> dict:
        return {"Q_diag": np.diag(self.Q).tolist(), "R_diag": np.diag(self.R).tolist(), "K": self.K.tolist(),
                "cost": self.cost, "initial_cost": self.initial_cost, "success_rate": self.success_rate,
                "evaluations": self.evaluations, "n": self.n, "quantile": self.quantile, "seed": self.seed}


def tune(config, *, n: int | None = None, iterations: int | None = None, quantile: float | None = None,
         seed: int | None = None, client=None, progress=None) -> TuneResult:
    """Tune the diagonal Q/R of the experiment's LQR (``[tune]`` table gives defaults)."""
    from scipy.optimize import minimize  # deferred: SciPy submodules load on use

    cfg = config if isinstance(config, dict) else runner.load(config)
    if cfg.get("controller", {}).get("type") != "lqr":
        raise ConfigError("tune needs controller.type = 'lqr' in the experiment file")
    t = cfg.get("tune", {})
    n = t.get("n", 32) if n is None else n
    iterations = t.get("iterations", 60) if iterations is None else iterations
    for name, value, least in (("n", n, 1), ("iterations", iterations, 2)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise ConfigError(f"tune {name} = {value!r} (--{name} or [tune] {name}): must be a whole number >= {least}"
                              + (" (the file's weights and at least one candidate)" if name == "iterations" else ""))
    quantile = quantile if quantile is not None else t.get("quantile")
    if quantile is not None and not 0 < quantile <= 1:
        raise ConfigError(f"quantile = {quantile!r}: must be in (0, 1]")
    spec = mc.spec_from_config(cfg, n=n, seed=seed if seed is not None else t.get("seed"), spread=t.get("spread"))
    token = mc.new_run()  # every evaluation's chunks share one build and the same drawn plants
    setup, _ = mc.prepared(cfg, token)
    spec = replace(spec, channel=spec.metric(setup).channel, settle_from=spec.metric(setup).settle_from)
    lin = setup.design_model
    nx, nu = lin.nx, lin.nu
    q0 = np.log10(np.clip(np.diag(setup.controller.Q), 1e-12, None))
    r0 = np.log10(np.diag(setup.controller.R))
    qb = _log_bounds(t, "q_bounds", [-3.0, 6.0])
    rb = _log_bounds(t, "r_bounds", [-3.0, 3.0])
    bounds = [tuple(qb)] * nx + [tuple(rb)] * nu
    chunks = [np.arange(a, min(a + spec.chunk, n)) for a in range(0, n, spec.chunk)]
    history, best = [], {}
    drawn = [mc.drawn_plants(setup, spec, c)[:2] for c in chunks]

    def evaluate(theta):
        Q, R = np.diag(10.0 ** theta[:nx]), np.diag(10.0 ** theta[nx:])
        try:
            K = lqr(lin, Q, R).K
        except (DesignError, ValueError, np.linalg.LinAlgError):
            return float("inf"), 0.0, None
        if client is None:
            rows = np.concatenate([mc.run_chunk(cfg, spec, c, K, P, S, token) for c, (P, S) in zip(chunks, drawn)])
        else:
            rows = np.concatenate(client.gather([client.submit(mc.run_chunk, cfg, spec, c, K, P, S, token, pure=True)
                                                 for c, (P, S) in zip(chunks, drawn)]))
        ok = rows[:, 1] > 0.5
        itae = rows[:, 3]
        stat = np.quantile(itae, quantile) if quantile is not None else itae.mean()
        return float(stat + FAILURE_PENALTY * (1.0 - ok.mean())), float(ok.mean()), K

    def objective(theta):
        cost, rate, K = evaluate(theta)
        history.append((len(history) + 1, cost, *theta.tolist()))
        if K is not None and cost < best.get("cost", np.inf):
            best.update(cost=cost, rate=rate, K=K, theta=theta.copy())
        if progress:
            progress(len(history), iterations)
        return cost

    theta0 = np.clip(np.concatenate([q0, r0]), [b[0] for b in bounds], [b[1] for b in bounds])
    initial = objective(theta0)
    minimize(objective, theta0, method="Nelder-Mead", bounds=bounds,
             options={"maxfev": max(iterations - 1, 1), "xatol": 1e-3, "fatol": 1e-9})
    if "theta" not in best:
        raise DesignError("no candidate weights gave a valid LQR design")
    th = best["theta"]
    return TuneResult(np.diag(10.0 ** th[:nx]), np.diag(10.0 ** th[nx:]), best["K"], best["cost"], initial,
                      best["rate"], len(history), n, quantile, spec.seed, history)


def _log_bounds(table: dict, key: str, default: list) -> list:
    """``[low, high]`` of ``[tune] key`` (log10 of the weights): two finite numbers, low < high."""
    value = table.get(key, default)
    if (not isinstance(value, list) or len(value) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float))
                                                               or not np.isfinite(v) for v in value)
            or not value[0] < value[1]):
        raise ConfigError(f"tune.{key} = {value!r}: must be [low, high], two finite numbers (log10 of the weights) "
                          "with low < high")
    return [float(v) for v in value]
