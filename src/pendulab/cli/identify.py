"""``pendulab identify`` (``motor``, ``furuta``, ``friction``) and ``pendulab validate``: models from test data."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.table import Table

from pendulab.cli.common import (
    JsonOpt,
    OverwriteOpt,
    SetOpt,
    app,
    console,
    err_console,
    output_folder,
    print_json,
    status,
)
from pendulab.errors import ConfigError

identify_app = typer.Typer(help="Identification from test data.", no_args_is_help=True)
app.add_typer(identify_app, name="identify")


@identify_app.command("motor")
def identify_motor(
    locked_rotor: Optional[Path] = typer.Option(None, "--locked-rotor", help="CSV with voltage_V,current_A (default: F Table 3.2)."),
    static: Optional[Path] = typer.Option(None, "--static", help="CSV with voltage_V,torque_Nm[,angle_deg] (default: F Table 3.3)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write the data and both regressions to this PNG."),
    json_out: bool = JsonOpt,
):
    """DC-motor R and km/R from the locked-rotor and static-deflection tests (thesis F §3.2.1), by each
    regression: through the origin, affine, and the thesis's (current on voltage, R = 1/slope)."""
    from pendulab.identification.motor import METHODS, characterize  # deferred: CLI start-up
    from pendulab.io.records import read_columns  # deferred: CLI start-up

    c = characterize(read_columns(locked_rotor, ("voltage_V", "current_A")) if locked_rotor else None,
                     read_columns(static, ("voltage_V", "torque_Nm")) if static else None)
    fits = {"R_ohm": c.resistance, "km_over_R_Nm_per_V": c.torque_per_volt,
            "R_ohm_affine": c.resistance_affine, "km_over_R_affine": c.torque_per_volt_affine}
    data = {k: {"value": f.slope, "stderr": f.slope_stderr, "ci95": list(f.slope_ci95), "intercept": f.intercept,
                "r_squared": f.r_squared, "n": f.n} for k, f in fits.items()}
    data["methods"] = {m: {**c.estimates(m), "regression": text} for m, text in METHODS.items()}
    if static is None:
        data["derived"] = c.parameters()
    if plot:
        from pendulab.viz.plots import plot_motor  # deferred: CLI start-up

        plot_motor(c, plot)
    if json_out:
        return print_json(data)
    t = Table(title="motor characterization" + ("" if locked_rotor or static else " (thesis F Tables 3.2, 3.3)"))
    for col in ("fit", "value", "95 % CI", "intercept", "R²"):
        t.add_column(col)
    for k, f in fits.items():
        t.add_row(k, f"{f.slope:.5g}", f"[{f.slope_ci95[0]:.4g}, {f.slope_ci95[1]:.4g}]", f"{f.intercept:.4g}", f"{f.r_squared:.4f}")
    console.print(t)
    m = Table(title="by regression")
    for col in ("method", "R (ohm)", "95 % CI", "km/R (N m/V)", "95 % CI", "km (N m/A)"):
        m.add_column(col)
    for k, e in data["methods"].items():
        m.add_row(k, f"{e['R']:.5g}", "[{:.4g}, {:.4g}]".format(*e["R_ci95"]), f"{e['km_over_R']:.5g}",
                  "[{:.4g}, {:.4g}]".format(*e["km_over_R_ci95"]), f"{e['km']:.5g}")
    console.print(m)
    for k, e in data["methods"].items():
        console.print(f"{k}: {e['regression']}")
    if "derived" in data:
        console.print("derived: " + ", ".join(f"{k} = {v:.5g}" for k, v in data["derived"].items()))
    if plot:
        console.print(f"wrote {plot}")


def _record(log: Path, model: str, set_name, inputs, outputs, current):
    from pendulab.identification.logs import read_record  # deferred: CLI start-up
    from pendulab.systems import resolve  # deferred: CLI start-up

    plant = resolve(model, set_name)
    split = lambda v: tuple(c.strip() for c in v.split(",")) if v else None  # noqa: E731
    return plant, read_record(log, plant, split(inputs), split(outputs), current)


LogInputOpt = typer.Option(None, "--input", help="The log's input column(s), comma-separated (default: the model's).")
LogOutputsOpt = typer.Option(None, "--outputs", help="The log's measured position columns, comma-separated, in the "
                             "model's output order (default: <name>_meas, else <name>).")
CurrentOpt = typer.Option(None, "--current", help="The log's motor current column (A), compared with (V - ke dq)/R.")


@app.command()
def validate(
    ctx: typer.Context,
    log: Path = typer.Argument(..., help="CSV log: t, the input and the measured angles (a trajectory.csv, a rig log)."),
    model: str = typer.Option(..., "--model", help="System id, e.g. furuta."),
    set_name: Optional[str] = SetOpt,
    inputs: Optional[str] = LogInputOpt,
    outputs: Optional[str] = LogOutputsOpt,
    current: Optional[str] = CurrentOpt,
    horizon: Optional[float] = typer.Option(None, "--horizon", help="Restart the replay every S seconds from the "
                                            "model's own observer's estimate (a prediction over S; default: one free "
                                            "replay, or predictions over 0.2 s when a free replay cannot follow the "
                                            "log)."),
    min_fit: float = typer.Option(70.0, "--min-fit", help="Fail (exit 1) when a channel's fit is below this, %."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for validation.json and validate.png."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Replay a log's input through the model from its initial state; fit per channel as MATLAB's compare."""
    from pendulab.identification.logs import (  # deferred: CLI start-up
        fits_by_horizon,
        observer_states,
        validate as replay_fit,
    )

    if not (np.isfinite(min_fit) and min_fit <= 100):
        raise ConfigError(f"--min-fit {min_fit}: must be a finite percentage <= 100")
    if horizon is not None and not (np.isfinite(horizon) and horizon > 0):
        raise ConfigError(f"--horizon {horizon}: must be a finite number of seconds > 0")
    folder = output_folder(ctx, out, overwrite) if out else contextlib.nullcontext()
    with folder as f:
        plant, record = _record(log, model, set_name, inputs, outputs, current)
        starts = observer_states(plant, record)  # the model's own estimate: once, for every horizon
        v = replay_fit(plant, record, horizon, estimate=True, auto=True, starts=starts)
        data = {**v.as_dict(min_fit), "fit_by_horizon_s": fits_by_horizon(plant, record, starts=starts)}
        if f is not None:
            from pendulab.io.outputs import atomic_write  # deferred: CLI start-up
            from pendulab.sim.result import to_json  # deferred: CLI start-up
            from pendulab.viz.plots import plot_validation  # deferred: CLI start-up

            atomic_write(f.path / "validation.json", lambda h: h.write(to_json(data).encode()))
            plot_validation(v, f.path / "validate.png")
            f.commit(None, {"log": str(log), "passed": data["passed"]})
    if json_out:
        print_json(data)
    else:
        t = Table(title=f"{log.name} against {v.model}" + (f", horizon {v.horizon:g} s" if v.horizon else ""))
        for c in ("channel", "fit %", "max |deviation|", "at s"):
            t.add_column(c)
        for name, d in data["channels"].items():
            t.add_row(name, f"{d['fit_percent']:.1f}", f"{d['max_deviation']:.4g}", f"{d['at_s']:.3f}")
        console.print(t)
    if v.why:
        err_console.print(f"validate: {v.why}", markup=False, highlight=False)
    if not data["passed"]:
        worst = min(data["channels"].items(), key=lambda kv: kv[1]["fit_percent"])
        err_console.print(f"validation failed: {worst[0]} fit {worst[1]['fit_percent']:.1f} % < {min_fit:g} %",
                          markup=False, highlight=False)
        raise typer.Exit(1)


@identify_app.command("furuta")
def identify_furuta(
    log: Path = typer.Argument(..., help="CSV log of the Furuta pendulum: t, V and the measured angles (and current)."),
    set_name: Optional[str] = SetOpt,
    fit: Optional[str] = typer.Option(None, "--fit", help="Parameters to fit, comma-separated (default: Jm, d1, d2, "
                                      "and ke with --current; d1 then stands for the arm's whole viscous friction)."),
    inputs: Optional[str] = LogInputOpt,
    outputs: Optional[str] = LogOutputsOpt,
    current: Optional[str] = CurrentOpt,
    horizon: float = typer.Option(0.25, "--horizon", help="Restart interval of the first, coarse fit, s."),
    strict: bool = typer.Option(False, "--strict", help="Exit 1 when the identification is doubtful (a warning)."),
    propose: Optional[Path] = typer.Option(None, "--propose", help="Also write an open-loop experiment (TOML) whose "
                                           "log would determine the fitted parameters: a PRBS from hanging."),
    json_out: bool = JsonOpt,
):
    """Fit the parameters thesis F had to assume (Jm, bm, d1, d2, ke) to a log: least squares on the model's
    replay, 95 % intervals, correlation; refuses parameters the log does not determine, and warns when the fit
    predicts the log worse than the set it started from, its residuals are correlated (the intervals are then
    widened) or the log lost samples (exit 1 with --strict). --propose FILE writes an excitation that would
    determine them (written first: a refusal keeps it)."""
    from pendulab.identification.logs import identify, propose_excitation  # deferred: CLI start-up
    from pendulab.io.outputs import atomic_write  # deferred: CLI start-up

    if not (np.isfinite(horizon) and horizon > 0):
        raise ConfigError(f"--horizon {horizon}: must be a finite number of seconds > 0")
    if propose is not None and (propose.exists() or propose.suffix != ".toml"):
        raise ConfigError(f"--propose {propose}: " + ("exists; remove it or give another name" if propose.exists()
                                                      else "must name a new .toml file"))
    plant, record = _record(log, "furuta", set_name, inputs, outputs, current)
    names = tuple(n.strip() for n in fit.split(",")) if fit else ("Jm", "d1", "d2") + (("ke",) if current else ())
    if propose is not None:
        import tomli_w  # deferred: only a proposal writes TOML

        cfg = propose_excitation(plant, names, max(8.0, float(record.t[-1] - record.t[0])), set_name)
        atomic_write(propose, lambda f: f.write(tomli_w.dumps(cfg).encode()))
        err_console.print(f"wrote {propose}: {cfg['description']}", markup=False, highlight=False)
    with status("identify furuta") as say:
        say(f"least squares of {', '.join(names)} on the replay of {log.name}")
        res = identify(plant, record, names, horizon)
    data = res.as_dict()
    for warning in res.warnings:
        err_console.print(f"warning: {warning}", markup=False, highlight=False)
    if json_out:
        print_json(data)
        if strict and res.warnings:
            raise typer.Exit(1)
        return
    t = Table(title=f"Furuta parameters from {log.name}")
    for c in ("parameter", "value", "± 95 %", "set's value"):
        t.add_column(c)
    for n, d in data["parameters"].items():
        t.add_row(n, f"{d['value']:.5g}", f"{d['ci95']:.2g}", f"{d['nominal']:.5g}")
    console.print(t)
    before, after = res.fit_before.fit, res.fit_after.fit
    console.print("fit %: " + ", ".join(f"{c} {b:.1f} -> {a:.1f}" for c, b, a in zip(res.fit_after.channels, before,
                                                                                     after)))
    for note in res.notes:
        console.print(f"note: {note}", markup=False, highlight=False)
    if strict and res.warnings:
        raise typer.Exit(1)


@identify_app.command("friction")
def identify_friction_cmd(
    log: Path = typer.Argument(..., help="CSV with t, the positions (or <name>_meas) and the inputs, e.g. a trajectory.csv."),
    model: str = typer.Option("coulomb-viscous", "--model", help="coulomb-viscous | dahl"),
    bounded: bool = typer.Option(False, "--bounded", help="Non-negative parameters."),
    system: str = typer.Option("fivebar", "--system", help="Model whose copy the observer runs."),
    set_name: Optional[str] = typer.Option("cicese2020", "--set", help="Parameter set of that model."),
    c1: str = typer.Option("100", "--C1", help="Observer gain C1 (diagonal: a number or diag(...))."),
    c2: str = typer.Option("2500", "--C2", help="Observer gain C2."),
    c3: str = typer.Option("diag(150, 60)", "--C3", help="Observer gain C3 (B §4.3)."),
    wc: float = typer.Option(80.0, "--wc", help="Uncertainty filter cut-off, rad/s."),
    smooth: float = typer.Option(400.0, "--smooth", help="Zero-phase pre-filter of the positions, rad/s (0: off)."),
    min_speed: float = typer.Option(0.05, "--min-speed", help="Coulomb fits ignore slower samples, rad/s."),
    t0: Optional[float] = typer.Option(None, "--from", help="Fit window start, s."),
    t1: Optional[float] = typer.Option(None, "--to", help="Fit window end, s."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write the fit against the estimate to this PNG."),
    strict: bool = typer.Option(False, "--strict", help="Exit 1 when a fit has a warning (bound, low R², ill-conditioned)."),
    json_out: bool = JsonOpt,
):
    """Friction per joint from a recorded run: sliding-mode observer inside, least squares (thesis B §4.3).

    A fit that should not be trusted is printed with its warnings (and listed under "warnings" in --json)."""
    from pendulab.estimation.model_observer import sliding_mode_observer, without_friction  # deferred: CLI start-up
    from pendulab.identification.friction import identify_from_log, read_log  # deferred: CLI start-up
    from pendulab.io.matrices import parse_matrix  # deferred: CLI start-up
    from pendulab.systems import resolve  # deferred: CLI start-up

    plant = resolve(system, set_name)
    copy = without_friction(plant)
    nq = len(plant.output_names)
    obs = sliding_mode_observer(copy, *(parse_matrix(v, nq, f"--{n}") for n, v in (("C1", c1), ("C2", c2), ("C3", c3))),
                                wc=wc)
    t, y, u = read_log(log, plant.output_names, plant.input_names)
    window = None if t0 is None and t1 is None else (t[0] if t0 is None else t0, t[-1] if t1 is None else t1)
    with status("identify friction") as say:
        say("sliding-mode observer over the record, then least squares")
        res = identify_from_log(obs, t, y, u, model, window=window, bounded=bounded, smooth=smooth,
                                min_speed=min_speed)
    if plot:
        from pendulab.viz.plots import plot_friction_fit  # deferred: CLI start-up

        plot_friction_fit(res, res.fits, plot)
    warned = [f"{j}: {w}" for j, f in res.fits.items() for w in f.warnings]
    if json_out:
        print_json(res.as_dict())
    else:
        tab = Table(title=f"{model} friction from {log.name}")
        for col in ("joint", "parameter", "value", "std. error", "NRMSE", "R²"):
            tab.add_column(col)
        for j, f in res.fits.items():
            for k, v in f.parameters.items():
                tab.add_row(j, k, f"{v:.5g}", f"{f.stderr[k]:.3g}", f"{f.nrmse:.3f}", f"{f.r_squared:.3f}")
        console.print(tab)
        for w in warned:
            console.print(f"warning: {w}", markup=False, highlight=False)
        if plot:
            console.print(f"wrote {plot}")
    if strict and warned:
        raise typer.Exit(1)
