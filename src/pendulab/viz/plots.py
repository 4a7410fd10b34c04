"""Time-response plots in one consistent style; angles in degrees as in the theses."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pendulab.identification.friction import dahl_force


def _pyplot():
    import matplotlib  # deferred: Matplotlib loads only when a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: Matplotlib loads only when a figure is drawn

    plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9})
    return plt


def _angle_scale(result, name: str) -> tuple[float, str]:
    """Degrees for the states the plant declares angles (``meta["angular_states"]``), deg/s for their rates."""
    if name not in result.meta.get("angular_states", ()):
        return 1.0, ""
    return 180.0 / np.pi, "deg" if result.state_names.index(name) < len(result.state_names) // 2 else "deg/s"


def plot_result(result, folder) -> list[Path]:
    """``states.png`` (with estimates), ``input.png`` (with limits), ``estimation_error.png``."""
    plt = _pyplot()
    folder = Path(folder)
    n = len(result.state_names)
    paths = []
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.7 * n + 0.6), sharex=True, squeeze=False)
    taps = [float(d["t"]) for d in (result.meta.get("experiment") or {}).get("disturbance", [])]
    for i, (ax, name) in enumerate(zip(axes[:, 0], result.state_names)):
        k, unit = _angle_scale(result, name)
        for tap in taps:  # impulsive disturbances
            ax.axvline(tap, color="tab:red", lw=0.8, ls="--", alpha=0.7)
        ax.plot(result.t, k * result.x[:, i], label=name, lw=1.2)
        if result.xhat is not None:
            ax.plot(result.t, k * result.xhat[:, i], "--", label=f"{name} estimate", lw=1.0)
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(result.meta.get("name", "simulation"))
    fig.tight_layout()
    paths.append(_save(fig, folder / "states.png"))

    fig, ax = plt.subplots(figsize=(7, 2.6))
    for j, name in enumerate(result.input_names):
        ax.plot(result.t, result.u[:, j], label=name, lw=1.0)
        for key in ("u_min", "u_max"):
            lim = result.meta.get(key, [None])[j]
            if lim is not None and np.isfinite(lim):
                ax.axhline(lim, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("input")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    paths.append(_save(fig, folder / "input.png"))

    if result.xhat is not None:
        fig, axes = plt.subplots(n, 1, figsize=(7, 1.5 * n + 0.6), sharex=True, squeeze=False)
        for i, (ax, name) in enumerate(zip(axes[:, 0], result.state_names)):
            k, unit = _angle_scale(result, name)
            ax.plot(result.t, k * (result.x[:, i] - result.xhat[:, i]), lw=1.0)
            ax.set_ylabel(f"e_{name} [{unit}]" if unit else f"e_{name}")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle("estimation error x - x_hat")
        fig.tight_layout()
        paths.append(_save(fig, folder / "estimation_error.png"))
    return paths


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt  # deferred: Matplotlib loads only when a figure is drawn

    fig.savefig(path)
    plt.close(fig)
    return path


def plot_montecarlo(mc, folder, envelope: int = 40) -> list[Path]:
    """``montecarlo.png``: histograms of ITAE, settling time and peak input, success rate in the title;
    ``envelope.png``: the channel over the first ``envelope`` samples, replayed (0: none)."""
    plt = _pyplot()
    folder = Path(folder)
    paths = []
    if envelope and len(mc.index):
        runs = [mc.replay_or_partial(int(i)) for i in mc.index[:envelope]]
        paths.append(plot_envelope(runs, mc.spec.channel or runs[0].output_names[-1], mc.spec.threshold,
                                   folder / "envelope.png"))
    fig, axes = plt.subplots(1, 3, figsize=(10, 3))
    for ax, (name, label) in zip(axes, (("itae", "ITAE [rad s²]"), ("settling_time", "settling time [s]"),
                                        ("peak_input", "peak |u|"))):
        v = mc.column(name)
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(40, max(5, v.size // 5)), color="tab:blue", alpha=0.8)
        ax.set_xlabel(label)
    axes[0].set_ylabel("samples")
    s = mc.summary()
    fig.suptitle(f"{s['experiment']}: {s['completed']} samples, ±{100 * s['spread']:.0f} %, "
                 f"success {100 * s['success_rate']:.1f} %")
    fig.tight_layout()
    return [_save(fig, folder / "montecarlo.png"), *paths]


def plot_tuning(res, path) -> Path:
    """``tune.png``: the objective of every trial and the best so far, then the objective against each tuned
    parameter (a failed or invalid trial at the search's penalty)."""
    plt = _pyplot()
    k = len(res.params)
    cols = min(k + 1, 4)
    rows = -(-(k + 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), squeeze=False)
    axes = axes.ravel()
    value = np.array([t.searched for t in res.trials])
    best = np.maximum.accumulate(value) if res.direction == "maximize" else np.minimum.accumulate(value)
    axes[0].plot(value, "o", ms=3, color="tab:blue", label="trial")
    axes[0].plot(best, "-", color="tab:red", label="best so far")
    axes[0].set_xlabel("trial")
    axes[0].set_ylabel(res.objective)
    axes[0].legend(fontsize=7)
    for ax, p in zip(axes[1:], res.params):
        ax.plot([t.values[p.name] for t in res.trials], value, "o", ms=3, color="tab:blue")
        ax.axvline(res.best.values[p.name], color="tab:red", lw=1)
        ax.set_xscale("log" if p.log else "linear")
        ax.set_xlabel(p.name)
    for ax in axes[k + 1:]:
        ax.set_visible(False)
    for ax in axes[: k + 1]:
        ax.grid(alpha=0.3)
    if res.direction == "minimize" and np.all(value > 0) and value.max() > 100 * value.min():
        for ax in axes[: k + 1]:
            ax.set_yscale("log")
    fig.suptitle(f"{res.best_config.get('name')}: {res.objective} over {res.n} plants, {res.sampler}", fontsize=10)
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_validation(v, path, label: str = "model") -> Path:
    """Each channel of a record against the model's replay (``pendulab validate``), with the fit in the title."""
    plt = _pyplot()
    n = len(v.channels)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n), sharex=True, squeeze=False)
    for ax, name, y, yh, fit in zip(axes[:, 0], v.channels, v.y.T, v.yhat.T, v.fit):
        ax.plot(v.t, y, lw=1, label="record")
        ax.plot(v.t, yh, "--", lw=1, label=label)
        ax.set_ylabel(name)
        ax.set_title(f"{name}: fit {fit:.1f} %", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return _save(fig, path)


def plot_sweep(sweep, folder) -> list[Path]:
    """``sweep.png``: success rate against the first swept key, one line per value of the others."""
    plt = _pyplot()
    rows = sweep.rows()
    if not rows:
        return []
    first, others = sweep.varies[0].label, [v.label for v in sweep.varies[1:]]
    fig, ax = plt.subplots(figsize=(6, 3.4))
    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append((r[first], 100 * r["success_rate"]))
    for key, pts in groups.items():
        label = ", ".join(f"{k} = {v}" for k, v in zip(others, key)) or None
        ax.plot(*zip(*pts), "o-", label=label)
    ax.set_xlabel(first)
    ax.set_ylabel("success [%]")
    ax.set_ylim(-5, 105)
    if others:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return [_save(fig, Path(folder) / "sweep.png")]


def plot_motor(c, path) -> Path:
    """Locked-rotor ``V(i)`` and static-deflection ``τ(V)`` data with both regressions (F Figs. 3.8, 3.9)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, (x, y, origin, affine, xl, yl) in zip(axes, (
            (c.locked_current, c.locked_voltage, c.resistance, c.resistance_affine, "current [A]", "voltage [V]"),
            (c.static_voltage, c.static_torque, c.torque_per_volt, c.torque_per_volt_affine, "voltage [V]",
             "m g l sin φ [N·m]"))):
        xs = np.linspace(0, x.max() * 1.05, 50)
        ax.plot(x, y, "o", ms=4, label="thesis F data")
        ax.plot(xs, origin.slope * xs, label=f"through origin: {origin.slope:.5g}")
        ax.plot(xs, affine.slope * xs + affine.intercept, "--",
                label=f"affine: {affine.slope:.5g} x + {affine.intercept:.3g}")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.legend(fontsize=7)
    axes[0].set_title("locked rotor: V = R i")
    axes[1].set_title("static deflection: τ = (km/R) V")
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_uncertainty(t, curves: dict, names, path, marks=()) -> Path:
    """Uncertainty curves per joint, ``{label: (n × joints)}`` (N·m; the induced γ and the estimate
    γ̂ of B Figs. 13, 16, or γ̂ in both filter orders, Figs. 34, 37); dotted lines at ``marks`` (s)."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.2 * len(names)), sharex=True, squeeze=False)
    for i, (ax, n) in enumerate(zip(axes[:, 0], names)):
        for label, values in curves.items():
            ax.plot(t, values[:, i], label=f"{label} {n}", alpha=0.85)
        for m in marks:
            ax.axvline(m, color="0.5", lw=0.8, ls=":")
        ax.set_ylabel("N·m")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_friction_fit(log, fits, path) -> Path:
    """Estimated friction γ̂ against the rate and the fitted law per joint (B Figs. 22, 23)."""
    plt = _pyplot()
    joints = list(fits)
    fig, axes = plt.subplots(1, len(joints), figsize=(4.2 * len(joints), 3.2), squeeze=False)
    k = log.in_window
    for i, (ax, j) in enumerate(zip(axes[0], joints)):
        f = fits[j]
        v = log.rates[:, i]
        ax.plot(v[k], log.gamma[k, i], ".", ms=1.5, alpha=0.4, label="γ̂ (zero-phase), fit window")
        if f.model == "coulomb-viscous":
            vs = np.linspace(v[k].min(), v[k].max(), 400)
            ax.plot(vs, f.parameters["fc"] * np.sign(vs) + f.parameters["fv"] * vs, "r",
                    label=f"fc = {f.parameters['fc']:.4g}, fv = {f.parameters['fv']:.4g}")
        else:
            ax.plot(v[k], dahl_force(log.t, v, f.parameters["sigma0"], f.parameters["fc"])[k], "r.", ms=1,
                    label=f"σ0 = {f.parameters['sigma0']:.4g}, fc = {f.parameters['fc']:.4g}")
        ax.set_xlabel(f"d{j} [rad/s]")
        ax.set_ylabel("friction [N·m]")
        ax.set_title(j)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_swingup(result, energy, E0: float, path) -> Path:
    """Pendulum energy against its upright level, the supervisor's mode, and the pendulum angle."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7, 5.4), sharex=True)
    axes[0].plot(result.t, energy, lw=1.0, label="pendulum energy E")
    axes[0].axhline(E0, color="k", ls=":", lw=0.8, label="E0 (upright)")
    axes[0].set_ylabel("E [J]")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[1].step(result.t, result.mode, where="post", lw=1.0)
    axes[1].set_yticks([0, 1], ["swing-up", "balance"])
    i = result.state_names.index(result.output_names[-1])
    axes[2].plot(result.t, np.rad2deg(result.deviation()[:, i]), lw=1.0)
    axes[2].axhspan(-2, 2, color="tab:green", alpha=0.15, label="±2°")
    axes[2].set_ylabel(f"{result.state_names[i]} − upright [deg]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=7, loc="upper right")
    fig.suptitle(result.meta.get("name", "swing-up"))
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_roa(roa, path) -> Path:
    """Fraction of sampled starts on each level set ``dᵀPd = ρ`` that the balancing loop caught."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.semilogx(roa.levels, 100 * roa.success, "o-", ms=3)
    ax.axvline(roa.rho, color="tab:red", ls="--", lw=1, label=f"estimate ρ = {roa.rho:.3g} ({roa.margin:g} × largest safe level)")
    ax.set_xlabel("level ρ of dᵀ P d")
    ax.set_ylabel("starts caught [%]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_poles(run, path) -> Path | None:
    """Closed-loop and observer-error eigenvalues of an experiment's designs in the s-plane
    (discrete designs mapped back by ln(z)/dt); None when the run has neither."""
    ctrl = getattr(run.controller, "balance", run.controller)  # a supervisor's balancing loop
    sets = []
    for label, item, ev in (("closed loop", ctrl, getattr(ctrl, "closed_loop_eigenvalues", None)),
                            ("observer error", run.observer, run.observer.error_eigenvalues()
                             if hasattr(run.observer, "error_eigenvalues") else None)):
        if ev is not None:
            ev = np.asarray(ev, complex)
            dt = getattr(item, "dt", None)
            sets.append((label, np.log(ev) / dt if dt else ev))
    if not sets:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for (label, ev), marker in zip(sets, ("x", "o")):
        ax.plot(ev.real, ev.imag, marker, ms=7, mfc="none", label=label)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_envelope(runs, channel: str, threshold: float, path) -> Path:
    """Monte Carlo envelope of ``channel`` (deviation, degrees for angles): every replayed sample,
    their median and min–max band, and the success threshold."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3))
    k, unit = _angle_scale(runs[0], channel)
    n = max(len(r.t) for r in runs)
    t = next(r.t for r in runs if len(r.t) == n)
    D = np.full((len(runs), n), np.nan)
    for i, r in enumerate(runs):
        D[i, : len(r.t)] = k * r.deviation()[:, r.state_names.index(channel)]
        ax.plot(r.t, D[i, : len(r.t)], color="0.7", lw=0.5)
    ax.fill_between(t, np.nanmin(D, 0), np.nanmax(D, 0), color="tab:blue", alpha=0.2, label="min–max")
    ax.plot(t, np.nanmedian(D, 0), color="tab:blue", lw=1.2, label="median")
    for sgn in (-1, 1):
        ax.axhline(sgn * k * threshold, color="tab:red", ls=":", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{channel} deviation [{unit}]" if unit else f"{channel} deviation")
    ax.set_title(f"{len(runs)} Monte Carlo samples")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return _save(fig, Path(path))
