"""Commands over ensembles of drawn plants: ``montecarlo`` (and its sweeps) and ``tune``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.table import Table

from pendulab.cli.common import (
    INTERRUPTED,
    JsonOpt,
    OverwriteOpt,
    app,
    console,
    err_console,
    output_folder,
    print_json,
    progress,
)
from pendulab.errors import ConfigError


@app.command()
def montecarlo(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file (or shipped name); its [montecarlo] table sets defaults."),
    n: Optional[int] = typer.Option(None, "--n", help="Number of samples."),
    spread: Optional[float] = typer.Option(None, "--spread", help="Relative spread of the varied parameters (0.2 = ±20 %)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Run seed; sample r uses SeedSequence([seed, r])."),
    out: Path = typer.Option(Path("out/montecarlo"), "--out", help="Folder for samples.csv, summary.json, .mat, .h5, plots, worst cases."),
    dask: Optional[str] = typer.Option(None, "--dask", help="Dask scheduler tcp://HOST:PORT, or local:N to start N local workers."),
    no_plots: bool = typer.Option(False, "--no-plots", help="Skip the PNG plots (of the ensemble and of the worst cases)."),
    no_worst: bool = typer.Option(False, "--no-worst", help="Skip replaying the worst cases into worst/ (samples.csv "
                                  "keeps every sample's seed, so any one replays later)."),
    vary: Optional[list[str]] = typer.Option(None, "--vary", help="Sweep an experiment key, TABLE.KEY=A:B or =v1,v2,... "
                                             "(repeat for a grid): the ensemble runs at every value; sweep.csv."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Monte Carlo robustness over plants drawn around the nominal one; Ctrl-C writes the finished samples, exit 130."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.experiment import montecarlo as mc  # deferred: CLI start-up
    from pendulab.io.outputs import deferred_interrupt  # deferred: CLI start-up
    from pendulab.viz.plots import plot_montecarlo, plot_result  # deferred: CLI start-up

    cfg = experiment.load(config)
    spec = mc.spec_from_config(cfg, n=n, spread=spread, seed=seed)
    if vary:
        return _sweep(ctx, cfg, spec, vary, out, dask, no_plots, overwrite, json_out)
    with output_folder(ctx, out, overwrite) as folder:
        client = mc.connect(dask) if dask else None
        try:
            with progress("Monte Carlo", spec.n) as say:
                result = mc.run(cfg, spec, client=client, progress=say)
        finally:
            if client is not None:
                client.close()
        with deferred_interrupt():  # the finished samples are written whole, whatever arrives meanwhile
            result.save(folder.path, replay_worst=not no_worst, with_replay=None if no_plots else plot_result)
            if not no_plots:
                plot_montecarlo(result, folder.path)
            files = folder.commit(cfg, {"experiment": cfg.get("name"), "interrupted": result.interrupted})
    s = result.summary()
    if json_out:
        print_json({**s, "files": [str(f) for f in files]})
    else:
        t = Table(title=f"Monte Carlo: {s['experiment']} ({s['completed']}/{s['requested']} samples"
                        f"{', interrupted' if s['interrupted'] else ''}, {s['seconds']:.1f} s, {s['workers']})")
        for c in ("metric", "mean", "median", "p95", "max"):
            t.add_column(c)
        for name, d in s["distributions"].items():
            if "mean" in d:
                t.add_row(name, f"{d['mean']:.4g}", f"{d['median']:.4g}", f"{d['p95']:.4g}", f"{d['max']:.4g}")
        console.print(t)
        console.print(f"success rate {100 * s['success_rate']:.1f} % (|{s['channel']} - ref| <= "
                      f"{np.rad2deg(s['threshold_rad']):.2g} deg after {s['settle_from_s']:g} s); worst samples {s['worst']}")
        console.print(f"wrote {len(files)} files to {out}")
    if result.interrupted:
        err_console.print(f"interrupted: {s['completed']} of {s['requested']} samples finished, written to {out}",
                          markup=False, highlight=False)
        raise typer.Exit(INTERRUPTED)


def _sweep(ctx, cfg, spec, vary, out, dask, no_plots, overwrite, json_out):
    """``montecarlo --vary``: the ensemble at every cell of the grid (:mod:`pendulab.experiment.sweep`)."""
    from pendulab.experiment import montecarlo as mc, sweep  # deferred: CLI start-up
    from pendulab.io.outputs import deferred_interrupt  # deferred: CLI start-up
    from pendulab.viz.plots import plot_sweep  # deferred: CLI start-up

    varies = tuple(sweep.parse_vary(v) for v in vary)
    with output_folder(ctx, out, overwrite) as folder:
        client = mc.connect(dask) if dask else None
        try:
            cells = int(np.prod([len(v.values) for v in varies]))
            with progress(f"Monte Carlo sweep ({cells} cells)", cells * spec.n) as say:
                result = sweep.run(cfg, spec, varies, client=client, progress=say)
        finally:
            if client is not None:
                client.close()
        with deferred_interrupt():
            result.save(folder.path)
            if not no_plots:
                plot_sweep(result, folder.path)
            files = folder.commit(cfg, {"experiment": cfg.get("name"), "interrupted": result.interrupted})
    if json_out:
        print_json({**result.summary(), "files": [str(f) for f in files]})
    else:
        rows = result.rows()
        t = Table(title=f"Monte Carlo sweep: {cfg.get('name')} ({len(rows)} cells of {spec.n} samples)")
        for c in (*[v.label for v in varies], "success %", "failures", "ITAE median"):
            t.add_column(c)
        for r in rows:
            t.add_row(*[str(r[v.label]) for v in varies], f"{100 * r['success_rate']:.1f}", str(r["failures"]),
                      f"{r['itae_median']:.4g}")
        console.print(t)
        console.print(f"wrote {len(files)} files to {out}")
    if result.interrupted:
        err_console.print(f"interrupted: {len(result.cells)} cells written to {out}, the last with the samples it "
                          "finished", markup=False, highlight=False)
        raise typer.Exit(INTERRUPTED)


@app.command()
def tune(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file or shipped name; its [tune] table sets defaults."),
    param: Optional[list[str]] = typer.Option(None, "--param", help="A tuned number, TABLE.KEY=LOW:HIGH[:log] "
                                              "(e.g. swing_up.kE=10:1000:log, controller.Q[1]=1:1e4:log); repeat "
                                              "for more. None: the LQR's diagonal Q and R."),
    objective: Optional[str] = typer.Option(None, "--objective", help="success_rate (maximized), itae_mean, "
                                            "itae_q90 or catch_time_q90 (any _qNN); default itae_mean."),
    trials: Optional[int] = typer.Option(None, "--trials", "--iterations", help="Trials (ensemble evaluations); "
                                         "default [tune] iterations, 60."),
    n: Optional[int] = typer.Option(None, "--n", help="Ensemble size per trial."),
    quantile: Optional[float] = typer.Option(None, "--quantile", help="Objective: this ITAE quantile "
                                             "(--objective itae_qNN)."),
    sampler: str = typer.Option("tpe", "--sampler", help="Optuna's tpe or cmaes."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Ensemble and search seed."),
    out: Path = typer.Option(Path("out/tune"), "--out", help="Folder for tune.json, trials.csv, best.toml, "
                             "tune.png."),
    dask: Optional[str] = typer.Option(None, "--dask", help="Dask scheduler tcp://HOST:PORT, or local:N."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Tune experiment parameters against the Monte Carlo ensemble (Optuna): every trial rebuilds the experiment
    with its values and runs the same drawn plants. Ctrl-C stops after the trial in flight and writes the
    finished trials (exit 130)."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.experiment import montecarlo as mc  # deferred: CLI start-up
    from pendulab.experiment.tuning import Param, tune as run_tune  # deferred: CLI start-up

    if quantile is not None:
        if objective is not None:
            raise ConfigError("--quantile and --objective: give one (--quantile q is --objective itae_qNN)")
        if not (np.isfinite(quantile) and 0 < quantile <= 1):
            raise ConfigError(f"--quantile {quantile}: must be in (0, 1]")
        objective = f"itae_q{round(100 * quantile)}"
    params = [Param.parse(p) for p in param or []]
    cfg = experiment.load(config)
    with output_folder(ctx, out, overwrite) as folder:
        client = mc.connect(dask) if dask else None
        try:
            with progress("tuning", trials or 0) as say:
                res = run_tune(cfg, params, objective=objective, trials=trials, n=n, seed=seed, sampler=sampler,
                               client=client, progress=say)
        finally:
            if client is not None:
                client.close()
        files = _write_tuning(res, folder.path)
        folder.commit(cfg, {"experiment": cfg.get("name"), "interrupted": res.interrupted})
    data = res.as_dict()
    if json_out:
        print_json({"experiment": cfg.get("name"), **data, "files": [str(out / f.name) for f in files]})
    else:
        first = "" if res.initial is None else f"{res.initial.value:.5g} (the file's) -> "
        console.print(f"{res.objective} {first}{res.best.value:.5g} in {len(res.trials)} trials (success "
                      f"{100 * res.best.success_rate:.1f} %): " + ", ".join(f"{k} = {v:.5g}" for k, v in
                                                                            res.best.values.items()),
                      markup=False, highlight=False)
        console.print(f"wrote {', '.join(f.name for f in files)} to {out}", markup=False, highlight=False)
    if res.interrupted:
        err_console.print(f"interrupted: {len(res.trials)} trials finished, written to {out}", markup=False,
                          highlight=False)
        raise typer.Exit(INTERRUPTED)


def _write_tuning(res, folder: Path) -> list[Path]:
    """tune.json, trials.csv, best.toml and tune.png of a tuning (and history.csv, the Q/R tuning's log10 weights
    per evaluation, as earlier versions wrote it)."""
    import csv  # deferred: CLI start-up
    import io  # deferred: CLI start-up

    import tomli_w  # deferred: CLI start-up

    from pendulab.io.outputs import atomic_write  # deferred: CLI start-up
    from pendulab.sim.result import to_json  # deferred: CLI start-up
    from pendulab.viz.plots import plot_tuning  # deferred: CLI start-up

    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(res.columns())
    writer.writerows([f"{v:.10g}" if isinstance(v, float) else v for v in row] for row in res.rows())
    files = [folder / "tune.json", folder / "trials.csv", folder / "best.toml"]
    atomic_write(files[0], lambda f: f.write(to_json(res.as_dict()).encode()))
    atomic_write(files[1], lambda f: f.write(text.getvalue().encode()))
    atomic_write(files[2], lambda f: f.write(tomli_w.dumps(res.best_config).encode()))
    if all(p.table == "controller" and p.key in ("Q", "R") and p.index is not None for p in res.params):
        header = ["evaluation", "cost"] + [f"log10_{p.key}{p.index + 1}" for p in res.params]
        history = [[t.number + 1, t.searched, *(np.log10(t.values[p.name]) for p in res.params)] for t in res.trials]
        files.append(folder / "history.csv")
        atomic_write(files[-1], lambda f: np.savetxt(f, np.array(history), delimiter=",", header=",".join(header),
                                                     comments="", fmt="%.10g"))
    return files + [plot_tuning(res, folder / "tune.png")]
