"""Command-line interface: thin over the library; parses, calls, prints.

Errors raised on purpose (:class:`pendulab.errors.PendulabError`) become one
line on stderr and exit code 2; failed experiment checks exit with code 1; an
interrupted command (Ctrl-C) exits with 130 after writing what it finished.
Progress and notices (compiling, long runs) go to stderr, never to stdout.
Every command that writes a folder follows :class:`pendulab.io.outputs.OutputFolder`.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from pendulab.errors import ConfigError, PendulabError, named

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                  help="pendulab: from equations to verified controllers for underactuated pendulums.")
console = Console()
err_console = Console(stderr=True)

JsonOpt = typer.Option(False, "--json", help="Print machine-readable JSON instead of tables.")
SetOpt = typer.Option(None, "--set", help="Parameter set: a shipped one (see `pendulab models`) or the path of your "
                      "own file (`pendulab params SYSTEM --toml` writes one to start from).")
AtOpt = typer.Option("upright", "--at", help="Operating point: a named equilibrium or x1,x2,... (rad).")
OverwriteOpt = typer.Option(False, "--overwrite", help="Replace the previous run in --out (its files are removed first).")
INTERRUPTED = 130  # exit status of a command stopped by Ctrl-C (128 + SIGINT)


def _output(ctx: typer.Context, out: Path, overwrite: bool, owner: bool = False):
    """The command's :class:`~pendulab.io.outputs.OutputFolder`, checked before any work is done; its
    manifest records the command's name and arguments."""
    from pendulab.io.outputs import OutputFolder  # deferred: CLI start-up

    return OutputFolder(out, ctx.info_name, ctx.params, overwrite=overwrite, owner=owner)


@contextmanager
def _progress(label: str, total: int):
    """``update(done, total)`` on stderr: a bar on a terminal, else a plain line per tenth of the work."""
    if err_console.is_terminal:
        from rich.progress import Progress  # deferred: CLI start-up

        with Progress(console=err_console, transient=True) as bar:
            task = bar.add_task(label, total=total)
            yield lambda done, of=total: bar.update(task, completed=done, total=of)
        return
    shown = [-1]

    def update(done, of=total):
        tenth = int(10 * done / max(of, 1))
        if tenth > shown[0]:
            shown[0] = tenth
            err_console.print(f"{label}: {done}/{of}", markup=False, highlight=False)

    yield update


@contextmanager
def _status(label: str):
    """``update(text)`` on stderr: a spinner on a terminal, else one plain line per step."""
    if err_console.is_terminal:
        with err_console.status(label) as status:
            yield status.update
        return
    yield lambda text: err_console.print(f"{label}: {text}", markup=False, highlight=False)


def _print_json(obj) -> None:
    from pendulab.sim.result import to_json  # deferred: CLI start-up

    typer.echo(to_json(obj))


def _parse_at(at: str, deg: bool, plant):
    if at in getattr(plant, "equilibria", {}) or not any(c.isdigit() for c in at):
        return at
    try:
        x = np.array([float(v) for v in at.split(",")])
    except ValueError as e:
        raise ConfigError(f"--at = {at!r}: expected a named equilibrium or comma-separated numbers") from e
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"--at = {at!r}: every value must be a finite number")
    if deg and x.size == plant.nx:
        x = np.where(plant.angular, np.deg2rad(x), x)
    return x


def _linear(model: str, set_name: Optional[str], at: str, deg: bool, affine: bool):
    from pendulab.analysis.linearize import linearize  # deferred: CLI start-up
    from pendulab.systems import resolve  # deferred: CLI start-up

    plant = resolve(model, set_name)
    with named("--at", at):
        return plant, linearize(plant, _parse_at(at, deg, plant), affine=affine)


@app.command()
def models(show: Optional[str] = typer.Option(None, "--show", help="Print the mechanism file of this shipped system "
                                               "(start your own: pendulab models --show cartpole > mine.toml)."),
           json_out: bool = JsonOpt):
    """List systems (with the mechanism file of those described by one), their variants and parameter sets, and
    the shipped linear models."""
    from pendulab.errors import unknown_key_error  # deferred: CLI start-up
    from pendulab.params import linear_model_names, load_linear_model  # deferred: CLI start-up
    from pendulab.systems import SYSTEMS  # deferred: CLI start-up

    if show is not None:
        files = [s.id for s in SYSTEMS.values() if s.file]
        if show not in files:
            raise unknown_key_error(ConfigError, "--show: system described by a mechanism file", show, files)
        return typer.echo(SYSTEMS[show].definition, nl=False)
    data = {
        "systems": [{"id": s.id, "title": s.title, "source": s.source, "variants": s.variants,
                     "parameter_sets": s.parameter_sets, "equilibria": list(s.equilibria),
                     "sign_conventions": s.sign_conventions, "file": s.file or None} for s in SYSTEMS.values()],
        "linear_models": [{"id": n, "source": load_linear_model(n).source} for n in linear_model_names()],
    }
    if json_out:
        return _print_json(data)
    t = Table(title="systems", show_lines=True)
    width = max(len(s["id"]) for s in data["systems"])
    t.add_column("id: title", min_width=width, ratio=1)
    for c in ("variants", "parameter sets", "equilibria"):  # the names a user types are never cut
        t.add_column(c, no_wrap=True)
    for s in data["systems"]:
        t.add_row(f"{s['id']}: {s['title']}" + (f"\n(file {s['file']})" if s["file"] else ""), "\n".join(s["variants"]),
                  "\n".join(f"{k} ({v})" for k, v in s["parameter_sets"].items()), "\n".join(s["equilibria"]))
    console.print(t)
    t = Table(title="linear models")
    t.add_column("id", no_wrap=True)
    t.add_column("source", overflow="fold")
    for lm in data["linear_models"]:
        t.add_row(lm["id"], lm["source"])
    console.print(t)


@app.command()
def params(model: str = typer.Argument(..., help="System id, e.g. furuta."), set_name: Optional[str] = SetOpt,
           json_out: bool = JsonOpt,
           toml: bool = typer.Option(False, "--toml", help="Print the set as a complete parameter file, which --set "
                                     "FILE accepts back unchanged (a start for your own rig's values).")):
    """Parameter values with units and sources."""
    from pendulab.params import as_toml, load_parameter_set  # deferred: CLI start-up
    from pendulab.systems import get_system  # deferred: CLI start-up

    system = get_system(model)
    if set_name is None and not system.parameter_sets:
        raise ConfigError(f"--set: {model} lists no parameter sets ([parameter_sets] of its file): give --set FILE")
    set_name = next(iter(system.parameter_sets)) if set_name is None else set_name
    ps = load_parameter_set(system, set_name)
    if toml:
        return typer.echo(as_toml(ps, system), nl=False)
    rows = [{"name": k, "value": v, "unit": ps.units[k], "description": system.spec(k).description,
             "source": ps.sources[k]} for k, v in ps.values.items()]
    if json_out:
        return _print_json({"system": model, "parameter_set": set_name, "description": ps.description,
                            "parameters": rows, "notes": ps.notes()})
    t = Table(title=f"{model} / {set_name}", caption=ps.description)
    for c in ("name", "value", "unit", "source"):
        t.add_column(c)
    for r in rows:
        t.add_row(r["name"], f"{r['value']:.6g}", r["unit"], r["source"])
    console.print(t)
    for note in ps.notes():
        console.print(f"note: {note}", markup=False, highlight=False)


@app.command()
def linearize(
    model: str = typer.Argument(..., help="System id or linear model name."),
    set_name: Optional[str] = SetOpt,
    at: str = AtOpt,
    deg: bool = typer.Option(False, "--deg", help="Angles in --at are degrees."),
    affine: bool = typer.Option(False, "--affine", help="Allow a non-equilibrium point (affine form, reports f0)."),
    json_out: bool = JsonOpt,
):
    """Linearize at an equilibrium (exact derivatives); controllability and observability."""
    from pendulab.analysis.lti import controllability, observability  # deferred: CLI start-up
    from pendulab.control.statefeedback import eig_pairs  # deferred: CLI start-up

    _, lin = _linear(model, set_name, at, deg, affine)
    ct, ob = controllability(lin.A, lin.B), observability(lin.A, lin.C)
    data = {
        "model": model, "state_names": list(lin.state_names), "input_names": list(lin.input_names),
        "x_eq": lin.x_eq.tolist(), "u_eq": lin.u_eq.tolist(), "A": lin.A.tolist(), "B": lin.B.tolist(),
        "C": lin.C.tolist(), "D": lin.D.tolist(), "eigenvalues": eig_pairs(lin.eigenvalues()),
        "controllable": ct.full, "controllability_rank": ct.rank, "controllability_condition": ct.condition,
        "observable": ob.full, "observability_rank": ob.rank, "observability_condition": ob.condition,
    }
    if lin.f0 is not None:
        data["f0"] = lin.f0.tolist()
    if json_out:
        return _print_json(data)
    console.print(f"[bold]{lin.name}[/]  states {list(lin.state_names)}  inputs {list(lin.input_names)}")
    np.set_printoptions(precision=5, suppress=True, linewidth=120)
    console.print(f"x_eq = {lin.x_eq}\nu_eq = {lin.u_eq}\nA =\n{lin.A}\nB =\n{lin.B}\nC =\n{lin.C}")
    console.print("eigenvalues: " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in data["eigenvalues"]))
    console.print(f"controllable: {ct.full} (rank {ct.rank}, cond {ct.condition:.3g}); "
                  f"observable: {ob.full} (rank {ob.rank}, cond {ob.condition:.3g})")


@app.command()
def lqr(
    model: str = typer.Argument(..., help="System id or linear model name."),
    set_name: Optional[str] = SetOpt,
    at: str = AtOpt,
    Q: str = typer.Option(..., "--Q", help="State weight: diag(a,b,...), s*diag(...), a scalar, or a file."),
    R: str = typer.Option("1", "--R", help="Input weight, same forms as --Q."),
    dt: Optional[float] = typer.Option(None, "--dt", help="Sample period (s): discrete LQR on the ZOH model, the "
                                       "continuous cost mapped to the sampled one (Van Loan)."),
    delay: int = typer.Option(0, "--delay-samples", help="Samples of input delay the discrete design accounts for "
                              "(K then acts on the state and the commands in flight)."),
    deg: bool = typer.Option(False, "--deg", help="Angles in --at are degrees."),
    json_out: bool = JsonOpt,
):
    """LQR gain, closed-loop eigenvalues and the closed-loop system u = u_eq + r - K (x - x_eq) (continuous, or
    discrete on the ZOH model with --dt, delay-aware with --delay-samples; --json gives its A, B, C, D for
    control.ss(A, B, C, D[, dt]))."""
    from pendulab.control import dlqr, lqr as design  # deferred: CLI start-up
    from pendulab.control.statefeedback import check_weights, delayed_model, discretize  # deferred: CLI start-up
    from pendulab.io.matrices import parse_matrix  # deferred: CLI start-up

    if delay and dt is None:
        raise ConfigError(f"--delay-samples {delay}: a delay in samples needs the sample period --dt")
    _, lin = _linear(model, set_name, at, deg, False)
    Qm, Rm = check_weights(parse_matrix(Q, lin.nx, "--Q"), parse_matrix(R, lin.nu, "--R"), lin.nx, lin.nu,
                           names=("--Q", "--R"))
    fb = design(lin, Qm, Rm) if dt is None else dlqr(lin, Qm, Rm, dt, delay)
    names = list(lin.state_names) + [f"{u}[k-{i}]" for i in range(1, delay + 1) for u in lin.input_names]
    if dt is None:
        cl = lin.closed_loop(fb)
        A, B, C = cl.A, cl.B, cl.C
    else:
        Ad, Bd = delayed_model(*discretize(lin.A, lin.B, dt), delay)
        A, B, C = Ad - Bd @ np.asarray(fb.as_dict()["K"]), Bd, np.hstack([lin.C, np.zeros((lin.C.shape[0], delay * lin.nu))])
    data = {"model": model, "state_names": names, "x_eq": lin.x_eq.tolist(),
            "Q": Qm.tolist(), "R": Rm.tolist(), **fb.as_dict(),
            "closed_loop": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": np.zeros((C.shape[0], lin.nu)).tolist(),
                            "dt": dt, "state_names": names,
                            "input_names": [f"r_{n}" for n in lin.input_names],
                            "output_names": [f"{n}_meas" for n in lin.output_names]}}
    if json_out:
        return _print_json(data)
    np.set_printoptions(precision=5, suppress=True, linewidth=120)
    console.print(f"K = {np.asarray(data['K'])}" + (f"  on {names}" if delay else ""), markup=False)
    console.print("closed-loop eigenvalues: " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in data["closed_loop_eigenvalues"]))


def _summary_table(result, title: str) -> Table:
    m = result.metrics()
    t = Table(title=title)
    units = result.units
    lengths = any(units[n] in ("m", "m/s") for n in result.state_names)
    for c in ("state", "final", "max |dev|", "settling (±1°" + (", ±1 cm" if lengths else "") + ") s", "ITAE"):
        t.add_column(c)
    for name, s in m["states"].items():
        label = escape(f"{name} [{units[name]}]") if units[name] else name  # brackets are rich markup otherwise
        t.add_row(label, f"{s['final']:.5g}", f"{s['max_abs_deviation']:.4g}", f"{s['settling_time']:.3f}", f"{s['itae']:.4g}")
    for name, v in m["peak_input"].items():
        unit = f" {units[name]}" if units[name] else ""
        t.add_row(f"peak |{name}|", f"{v:.4g}{unit}", "", f"saturated {100 * m['saturation_fraction'][name]:.1f} %", "")
    return t


@app.command()
def simulate(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file, or the name of a shipped experiment."),
    out: Path = typer.Option(Path("out/simulation"), "--out", help="Folder for trajectory.csv, summary.json, result.mat, plots."),
    no_plots: bool = typer.Option(False, "--no-plots", help="Skip the PNG plots."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
    controller_from: Optional[Path] = typer.Option(
        None, "--controller-from", help="Run the controller exported there by `pendulab export c` (built as a shared "
        "library) in place of the experiment's observer, supervisor, controller and saturation."),
):
    """Run an experiment file; write the result files; exit 1 if a check in [expect] fails."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.errors import SimulationError  # deferred: CLI start-up
    from pendulab.viz.plots import plot_result  # deferred: CLI start-up

    cfg = experiment.load(config)
    setup = experiment.build(cfg)
    if controller_from is not None:
        from pendulab.export.sil import software_in_the_loop  # deferred: CLI start-up

        setup, _ = software_in_the_loop(setup, controller_from)
    with _output(ctx, out, overwrite) as folder:
        try:
            run = experiment.run_setup(setup)
        except SimulationError as e:  # keep what was computed: the samples before the failure
            if e.partial is None or not len(e.partial.t):
                raise
            e.partial.save(folder.path)
            if not no_plots:
                plot_result(e.partial, folder.path)
            folder.commit(cfg, {"experiment": cfg.get("name"), "stopped": str(e)})
            raise SimulationError(f"{e}; they are written to {out}") from e
        run.result.save(folder.path)
        if not no_plots:
            plot_result(run.result, folder.path)
        files = folder.commit(cfg, {"experiment": run.name, "passed": run.passed})
    checks = [{"name": c.name, "value": c.value, "limit": c.limit, "passed": c.passed} for c in run.checks]
    if json_out:
        _print_json({**run.result.summary(), "checks": checks, "warnings": run.warnings,
                     "files": [str(f) for f in files]})
    else:
        console.print(_summary_table(run.result, run.name))
        for w in run.warnings:
            console.print(f"warning: {w}", markup=False, highlight=False)
        for c in checks:
            console.print(f"check {c['name']}: {c['value']:.4g} <= {c['limit']:.4g}: {'pass' if c['passed'] else 'FAIL'}")
        console.print(f"wrote {len(files)} files to {out}")
    if not run.passed:
        raise typer.Exit(1)


@app.command()
def schema(
    kind: str = typer.Argument(..., help="experiment, parameters or mechanism."),
    model: Optional[str] = typer.Option(None, "--model", help="parameters: the system (or mechanism file) whose "
                                        "parameters the schema lists by name, with their units."),
    markdown: bool = typer.Option(False, "--markdown", help="The reference tables (as in docs/schema.md) instead."),
):
    """JSON Schema of a file format, for editors that check TOML against one (taplo, Even Better TOML): write it
    with `pendulab schema experiment > experiment.schema.json` and start a file with `#:schema ./experiment.schema.json`."""
    import json  # deferred: CLI start-up

    from pendulab.errors import unknown_key_error  # deferred: CLI start-up
    from pendulab.experiment.schema import FORMATS, file_format  # deferred: CLI start-up
    from pendulab.io.config import json_schema, markdown as tables  # deferred: CLI start-up

    if kind not in FORMATS:
        raise unknown_key_error(ConfigError, "schema", kind, FORMATS)
    if model is not None and kind != "parameters":
        raise ConfigError(f"--model = {model!r}: only the parameters schema depends on a system")
    title, declaration, doc = file_format(kind, model)
    if markdown:
        return typer.echo(tables(declaration), nl=False)
    typer.echo(json.dumps(json_schema(declaration, title, doc), indent=2, ensure_ascii=False))


@app.command()
def experiments(show: Optional[str] = typer.Option(None, "--show", help="Print the file of this shipped experiment "
                                                   "(start your own: pendulab experiments --show furuta-lqr > mine.toml)."),
                json_out: bool = JsonOpt):
    """List the shipped experiment files: name, path and description."""
    from importlib import resources  # deferred: CLI start-up

    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.errors import unknown_key_error  # deferred: CLI start-up

    names = experiment.shipped_experiments()
    folder = resources.files("pendulab.experiments")
    if show is not None:
        if show not in names:
            raise unknown_key_error(ConfigError, "--show: shipped experiment", show, names)
        return typer.echo(folder.joinpath(f"{show}.toml").read_text(), nl=False)
    rows = [{"name": n, "path": str(folder.joinpath(f"{n}.toml")), "description": experiment.load(n).get("description", "")}
            for n in names]
    if json_out:
        return _print_json(rows)
    t = Table(title="shipped experiments (pendulab simulate NAME; pendulab experiments --show NAME prints one)",
              caption=f"files in {folder}")
    t.add_column("name", no_wrap=True)
    t.add_column("description", overflow="fold")
    for r in rows:
        t.add_row(r["name"], r["description"])
    console.print(t)


@app.command()
def demo(ctx: typer.Context, out: Optional[Path] = typer.Option(None, "--out", help="Folder for the result files and plots "
                                            "(default out/demo, or out/demo-swingup); a previous demo there is replaced."),
         swing_up: bool = typer.Option(False, "--swing-up", help="From hanging at rest: swing up, then catch and balance."),
         json_out: bool = JsonOpt):
    """Main job: Furuta model → linearize at upright → LQR + observer → balance from 10° off upright."""
    from pendulab.demo import run_demo  # deferred: CLI start-up

    out = out or Path("out/demo-swingup" if swing_up else "out/demo")
    with _output(ctx, out, False, owner=True) as folder, _status("demo") as say:
        report = run_demo(folder.path, progress=say, swing_up=swing_up)
        files = folder.commit(extra={"passed": report.run.passed})
    if json_out:
        _print_json({"steps": dict(report.steps), "passed": report.run.passed, "files": [str(f) for f in files]})
    else:
        t = Table(title="pendulab demo: Furuta pendulum " + ("swing-up and catch" if swing_up else "balancing")
                  + " (thesis F, set unam2020)")
        t.add_column("step")
        t.add_column("result")
        for k, v in report.steps:
            t.add_row(k, v)
        console.print(t)
        console.print(f"wrote {len(files)} files to {out}: " + ", ".join(f.name for f in files))
    if not report.run.passed:
        raise typer.Exit(1)


@app.command()
def bench(
    repeat: int = typer.Option(5, "--repeat", min=1, help="Runs per median (>= 1)."),
    quick: bool = typer.Option(False, "--quick", help="Skip the slow baselines; W3 and the W1 batch with 1 000 "
                               "rollouts, the W4 batch with 100."),
    json_out: bool = JsonOpt,
):
    """Model load times and workloads W1-W4 against the hand-written kernel, student code, python-control, MuJoCo, Drake."""
    from pendulab.benchmarks import derivation, loading, suite  # deferred: CLI start-up

    try:
        with _status("benchmarking") as say:
            load = loading.run(max(repeat, 5), progress=say)
            derive = derivation.run((2, 4, 6) if quick else range(2, 9), progress=say)
            work = suite.run(repeat, w3_rollouts=1000 if quick else 10_000, baselines=not quick, progress=say,
                             w4_batch=100 if quick else 1000, w1_batch=1000 if quick else 10_000)
    except KeyboardInterrupt:
        err_console.print("bench interrupted: no measurement is reported (it writes nothing)")
        raise typer.Exit(130) from None
    data = {**load, "derivation": derive, "workloads": work}
    if json_out:
        return _print_json(data)
    t = Table(title=f"pendulab bench ({data['machine']['cores']} cores, Python {data['machine']['python']}; "
                    f"medians of {repeat}; of {work['repeat_millisecond_workloads']} for W1 and W2)")
    for c in ("measurement", "value", "target"):
        t.add_column(c)
    t.add_row("cold model load (derive + generate + compile)", f"{data['cold_load_s']:.2f} s", "")
    t.add_row("warm model load", f"{data['warm_load_s']:.3f} s", "< 1 s")
    t.add_row("cold process: load + first rollout", f"{data['cold_load_and_first_rollout_s']:.2f} s", "<= 10 s")
    t.add_row("warm process: load + first rollout", f"{data['warm_load_and_first_rollout_s']:.3f} s", "")
    t.add_row("new configuration of cached parts: process start to first rollout",
              f"{data['new_configuration_s']:.2f} s", "<= 3 s")
    t.add_row("pendulab animate --html --mp4, 5 s run (start to files)", f"{data['animate_mp4_5s_run_s']:.2f} s",
              "<= 20 s")
    for dof, cpu in derive["linearize_cold_cpu_s"].items():
        goal = derive["targets_cpu_s"].get(dof)
        t.add_row(f"pendulab linearize, {dof}-DOF chain on a cart, cold cache", f"{cpu:.1f} CPU-s",
                  f"<= {goal:g} CPU-s" if goal else "")
    for dof, cpu in derive["symbolic_linearize_cold_cpu_s"].items():
        t.add_row(f"the same, {dof} DOF, derived on the symbolic route", f"{cpu:.1f} CPU-s", "")
    for name, c in data["commands"].items():
        t.add_row(f"pendulab {name}, cold cache (start to result)", f"{c['cold_s']:.2f} s", f"<= {c['cold_target_s']:g} s")
        t.add_row(f"pendulab {name}, warm cache (start to result)", f"{c['warm_s']:.2f} s", f"<= {c['warm_target_s']:g} s")
    for label, r in data["rollout_10s_1kHz"].items():
        t.add_row(f"10 s rollout, {label}", f"{1e3 * r['median_s']:.2f} ms", "< 20 ms")
    sec, ratio = work["seconds"], work["ratios"]
    targets = {"W2_engine_bare": "<= 1.35 x limit", "W2_engine_full_loop": "<= 2 ms", "W3_engine": "<= 6 s",
               "W4_engine": "<= 15 ms"}
    for k, v in sec.items():
        t.add_row(k, f"{1e3 * v:.2f} ms" if v < 1 else f"{v:.2f} s", targets.get(k, ""))
    for k, v in ratio.items():
        goal = {"W2_bare_vs_limit": "<= 1.35 x", "W2_student_over_engine": ">= 1000 x", "W2_mujoco_over_engine": ">= 30 x",
                "W2_mechanism_file_vs_python_system": "~ 1 x", "W3_cli_vs_limit_kernel": "<= 1.3 x",
                "W3_engine_per_rollout_vs_single_limit_per_core": "<= 0.6 x"}
        t.add_row(k, f"{v:.2f} x" if v < 10 else f"{v:.0f} x", goal.get(k, ""))
    for k, v in work.items():  # how closely each peer reproduces pendulab (states in rad, rad/s; gap in m)
        if "deviation" in k or k.endswith(("_gap_m", "_relative_difference")):
            t.add_row(k, f"{v:.2g}", "")
    for k, v in work["skipped"].items():
        t.add_row(f"skipped: {k}", v, "")
    console.print(t)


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
    with _output(ctx, out, overwrite) as folder:
        client = mc.connect(dask) if dask else None
        try:
            with _progress("Monte Carlo", spec.n) as say:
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
        _print_json({**s, "files": [str(f) for f in files]})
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
    with _output(ctx, out, overwrite) as folder:
        client = mc.connect(dask) if dask else None
        try:
            cells = int(np.prod([len(v.values) for v in varies]))
            with _progress(f"Monte Carlo sweep ({cells} cells)", cells * spec.n) as say:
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
        _print_json({**result.summary(), "files": [str(f) for f in files]})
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
    with _output(ctx, out, overwrite) as folder:
        client = mc.connect(dask) if dask else None
        try:
            with _progress("tuning", trials or 0) as say:
                res = run_tune(cfg, params, objective=objective, trials=trials, n=n, seed=seed, sampler=sampler,
                               client=client, progress=say)
        finally:
            if client is not None:
                client.close()
        files = _write_tuning(res, folder.path)
        folder.commit(cfg, {"experiment": cfg.get("name"), "interrupted": res.interrupted})
    data = res.as_dict()
    if json_out:
        _print_json({"experiment": cfg.get("name"), **data, "files": [str(out / f.name) for f in files]})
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


@app.command()
def animate(
    result_dir: Path = typer.Argument(..., help="A folder written by `pendulab simulate --out` (trajectory.csv, summary.json)."),
    html: Optional[Path] = typer.Option(None, "--html", help="Self-contained HTML player (slider, play/pause)."),
    mp4: Optional[Path] = typer.Option(None, "--mp4", help="MP4 movie (ffmpeg from imageio-ffmpeg)."),
    gif: Optional[Path] = typer.Option(None, "--gif", help="GIF movie."),
    fps: float = typer.Option(30.0, "--fps", help="Frames per second."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace files that exist."),
):
    """3D animation of a saved run, drawn from the model's own kinematics."""
    from pendulab.viz.animation import frames, write_html, write_movie  # deferred: CLI start-up

    if not (html or mp4 or gif):
        raise ConfigError("animate: give at least one of --html, --mp4, --gif")
    for option, path in (("--html", html), ("--mp4", mp4), ("--gif", gif)):
        if path is not None and path.exists() and not (overwrite and path.is_file()):
            what = "is a folder: give a file name" if path.is_dir() else "exists; give --overwrite to replace it"
            raise ConfigError(f"{option} = {str(path)!r}: {what}")
    with _status("animate") as say:
        say("frames from the model's kinematics")
        fr = frames(result_dir, fps=fps)
        if html:
            say(f"writing {html}")
            console.print(f"wrote {write_html(fr, html)}")
    for path in (p for p in (mp4, gif) if p):
        try:
            with _progress(f"rendering {path}", len(fr.t)) as update:
                written = write_movie(fr, path, fps=fps, progress=update)
        except KeyboardInterrupt:
            err_console.print(f"animate interrupted: {path} not written (a file listed as written above is complete)")
            raise typer.Exit(130) from None
        console.print(f"wrote {written}")


@app.command()
def reproduce(
    ctx: typer.Context,
    case: str = typer.Argument(..., help="A thesis case (e.g. furuta-lqr, fivebar-observer-fast), 'all', or any "
                               "experiment (a shipped name such as cartpole-lqr, or a file): its report without a thesis."),
    out: Path = typer.Option(Path("out/reproduce"), "--out", help="Folder for DIR/CASE/index.html and report.md."),
    overwrite: bool = OverwriteOpt,
):
    """Run a thesis experiment (or any experiment) and write its reproduction report; exit 1 naming any failed check."""
    from pendulab import reproduce as rp  # deferred: CLI start-up

    cases = list(rp.CASES) if case == "all" else [case]
    with _output(ctx, out, overwrite) as folder, _status("reproduce") as say:
        reports = rp.run_all(folder.path, cases, progress=lambda i, c: say(f"[{i + 1}/{len(cases)}] {c}"))
        folder.commit(extra={"cases": cases, "passed": all(r.passed for r in reports)})
    t = Table(title=f"pendulab reproduce {case}")
    for col in ("case", "result", "report"):
        t.add_column(col)
    for r in reports:
        t.add_row(r.case, "pass" if r.passed else "FAIL", str(Path(out) / r.case / "index.html"))
    console.print(t)
    if len(reports) > 1:
        console.print(f"index: {Path(out) / 'index.html'}")
    failed = [(r.case, n) for r in reports for n, _, _, ok in r.checks if not ok]
    for c, n in failed:
        err_console.print(f"FAILED {c}: {n}", markup=False)
    if failed:
        raise typer.Exit(1)


export_app = typer.Typer(help="Export a designed controller for a board.", no_args_is_help=True)
app.add_typer(export_app, name="export")


@export_app.command("c")
def export_c(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file, or the name of a shipped experiment."),
    out: Path = typer.Option(..., "--out", help="Folder for controller.h, controller.c and README.md."),
    real: str = typer.Option("double", "--real", help="Default precision of the code: double or float "
                             "(-DPL_REAL_FLOAT selects float at build time either way)."),
    prefix: str = typer.Option("pl", "--prefix", help="Prefix of the C names (pl_controller_step, PL_NY, ...)."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Write the experiment's digital controller (observer, supervisor, controller, saturation) as plain C99."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.export import export_c as export  # deferred: CLI start-up

    cfg = experiment.load(config)
    code = export(cfg, prefix=prefix, real=real)
    name = code.info["experiment"]
    with _output(ctx, out, overwrite) as folder:
        code.write(folder.path)
        files = folder.commit(cfg, {"experiment": name, **{k: code.info[k] for k in (
            "flops_per_step", "state_bytes", "constant_bytes")}})
    if json_out:
        return _print_json({**code.info, "files": [str(f) for f in files]})
    i = code.info
    console.print(f"{name}: {', '.join(i['exported'])} at {1 / i['dt']:g} Hz; at most {i['flops_per_step']} flops "
                  f"per step, state {i['state_bytes'][real]} bytes, constants {i['constant_bytes'][real]} bytes "
                  f"({real})", markup=False, highlight=False)
    console.print(f"wrote {len(files)} files to {out}; `pendulab simulate {config} --controller-from {out}` runs them",
                  markup=False, highlight=False)


@export_app.command("firmware")
def export_firmware(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file, or the name of a shipped experiment."),
    board: str = typer.Option(..., "--board", help="The port: posix (this computer, over a pseudo-terminal), "
                              "qemu-mps2-an386 (an emulated Cortex-M4) or stm32f4 (an STM32F405/407 board)."),
    mode: str = typer.Option("on-board", "--mode", help="on-board (the controller runs on the board) or io (the "
                             "board is the host loop's I/O: it applies the host's commands)."),
    out: Path = typer.Option(..., "--out", help="Folder for the firmware's sources and Makefile."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Write the board's firmware: the experiment's controller (C99, float) in pendulab's board runtime (the
    protocol, the sample handler, the watchdog and safe stop) with the port's HAL and a Makefile; `make -C OUT`
    builds it with -Werror."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.export import firmware  # deferred: CLI start-up

    setup = experiment.build(config)
    fw, code = firmware.firmware_of(setup, board, mode)
    with _output(ctx, out, overwrite) as folder:
        firmware.write(fw, code, folder.path)
        files = folder.commit(setup.config, fw.as_dict())
    if json_out:
        return _print_json({**fw.as_dict(), "files": [str(f) for f in files]})
    console.print(f"{setup.name}: firmware for {board} ({mode}), {fw.rate_hz} Hz; wrote {len(files)} files to {out}; "
                  f"`make -C {out}` builds it, `pendulab rig hil {config} --firmware {out} --duration 3 --out RUN` "
                  "runs it against the simulated plant", markup=False, highlight=False)


rig_app = typer.Typer(help="The way onto a rig: the board's emulator and the host loop (docs/rig.md).",
                      no_args_is_help=True)
app.add_typer(rig_app, name="rig")


@rig_app.command("emulate")
def rig_emulate(
    config: str = typer.Argument(..., help="Experiment TOML file or shipped name: its plant, sensors, drive and link."),
    pty: bool = typer.Option(False, "--pty", help="Serve on a pseudo-terminal (the default)."),
    tcp: Optional[str] = typer.Option(None, "--tcp", help="Serve on a local TCP socket HOST:PORT instead."),
    seed: int = typer.Option(0, "--seed", help="Seed of the board's random draws (lost commands, missed counts, noise)."),
):
    """Run the experiment's digital twin as a board, in real time, speaking the protocol; the first line of stdout
    is the device to give `pendulab rig run --port`. Ends on the host's STOP, Ctrl-C or SIGTERM."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.io.outputs import stop_requested  # deferred: CLI start-up
    from pendulab.rig.board import Board, Pty, Tcp, serve  # deferred: CLI start-up
    from pendulab.sim.loop import check_seed  # deferred: CLI start-up

    if pty and tcp:
        raise ConfigError("--pty and --tcp: give one")
    board = Board(experiment.build(config), seed=check_seed(seed))
    link = Tcp(tcp) if tcp else Pty()
    try:
        typer.echo(f"device {link.device}")
        sys.stdout.flush()
        with stop_requested() as stopped:
            counts = serve(board, link, stopped, say=lambda t: err_console.print(f"emulator: {t}", markup=False,
                                                                                highlight=False))
    finally:
        link.close()
    err_console.print("emulator: " + ", ".join(f"{k} {v}" for k, v in counts.items()), markup=False, highlight=False)


@rig_app.command("hil")
def rig_hil(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file or shipped name: its plant, sensors and drive."),
    firmware_dir: Path = typer.Option(..., "--firmware", help="A folder `pendulab export firmware` wrote."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Length of the run, s (default: the "
                                             "experiment's)."),
    out: Path = typer.Option(Path("out/hil"), "--out", help="Folder for rig_log.csv, summary.json and run.json."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Hardware in the loop: the firmware (built with make) runs the controller, the experiment's plant runs
    here, in lock step: each sample's encoder counts go to the board, its output comes back, then the plant
    advances one period. The board first gets the experiment's parameters (gains, limits), so a firmware of
    another experiment with the same code runs this one's design. The same result as `simulate
    --controller-from` for the same C build; exit 1 when the run fails its checks."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.io.outputs import atomic_write  # deferred: CLI start-up
    from pendulab.rig import hil  # deferred: CLI start-up
    from pendulab.rig.host import write_log  # deferred: CLI start-up
    from pendulab.sim.result import to_json  # deferred: CLI start-up

    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration {duration}: must be a finite number of seconds > 0")
    setup = experiment.build(config)
    with _output(ctx, out, overwrite) as folder:
        try:
            outcome, link = hil.run(setup, firmware_dir, duration)
        except KeyboardInterrupt:
            err_console.print(f"rig hil interrupted: the firmware is stopped, nothing written to {out}", markup=False,
                              highlight=False)
            raise typer.Exit(INTERRUPTED) from None
        write_log(hil.rows_of(outcome, link), setup, folder.path / "rig_log.csv")
        summary = hil.summary(setup, outcome, link, firmware_dir)
        atomic_write(folder.path / "summary.json", lambda f: f.write(to_json(summary).encode()))
        files = folder.commit(setup.config, {"experiment": setup.name, "firmware": str(firmware_dir)})
    if json_out:
        _print_json({**summary, "files": [str(f) for f in files]})
    else:
        r = summary["reply_us"]
        console.print(f"{summary['samples']} samples in lock step with {summary['board']}: final deviation "
                      f"{summary['final_deviation']:.4g} rad, success {summary['success']}; reply median "
                      f"{r.get('median', float('nan')):.0f} µs; wrote {len(files)} files to {out}", markup=False,
                      highlight=False)
    failed = [c for c in summary["checks"] if not c["passed"]]
    if failed:
        err_console.print("rig hil: the run failed its check: " + "; ".join(
            f"{c['name']} {c['value']:.4g} > {c['limit']:.4g}" for c in failed), markup=False, highlight=False)
        raise typer.Exit(1)


@rig_app.command("run")
def rig_run(
    ctx: typer.Context,
    config: str = typer.Argument(..., help="Experiment TOML file or shipped name: its observer and controller run here."),
    port: str = typer.Option(..., "--port", help="The board's serial device, the emulator's /dev/pts/N, or "
                             "socket://HOST:PORT."),
    baud: int = typer.Option(115200, "--baud", help="Serial baud rate."),
    duration: float = typer.Option(..., "--duration", help="Length of the run, s."),
    out: Path = typer.Option(Path("out/rig"), "--out", help="Folder for rig_log.csv and summary.json."),
    mode: str = typer.Option("host", "--mode", help="host (the observer and controller run here) or board (they "
                             "run on the board, `export firmware --mode on-board`: the host sends the experiment's "
                             "parameters, starts, logs, stops)."),
    overwrite: bool = OverwriteOpt,
    json_out: bool = JsonOpt,
):
    """Run the experiment's observer and controller against a board: HELLO, one command per measurement, STOP;
    every sample logged. With --mode board the board runs them and the host logs its TELEMETRY. Ctrl-C, a lost
    link or a board fault send STOP and write the log (exit 130, 1, 1); a run that fails its check exits 1 too."""
    from pendulab import experiment  # deferred: CLI start-up
    from pendulab.io.outputs import atomic_write, stop_requested  # deferred: CLI start-up
    from pendulab.rig.host import run as run_host, write_log  # deferred: CLI start-up
    from pendulab.sim.result import to_json  # deferred: CLI start-up

    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration {duration}: must be a finite number of seconds > 0")
    if baud <= 0:
        raise ConfigError(f"--baud {baud}: must be > 0")
    if mode not in ("host", "board"):
        raise ConfigError(f"--mode {mode!r}: must be host or board")
    setup = experiment.build(config)
    with _output(ctx, out, overwrite) as folder:
        with stop_requested() as stopped:
            rows, summary = run_host(setup, port, duration, baud, stopped,
                                     say=lambda t: err_console.print(f"rig: {t}", markup=False, highlight=False),
                                     board=mode == "board")
        write_log(rows, setup, folder.path / "rig_log.csv")
        atomic_write(folder.path / "summary.json", lambda f: f.write(to_json(summary).encode()))
        files = folder.commit(setup.config, {"experiment": setup.name, "ended": summary["ended"]})
    if json_out:
        _print_json({**summary, "files": [str(f) for f in files]})
    else:
        c = summary["compute_us"]
        console.print(f"{summary['samples']} samples at {summary['rate_hz']} Hz: final deviation "
                      f"{summary['final_deviation']:.4g} rad, success {summary['success']}; compute median "
                      f"{c.get('median', float('nan')):.0f} µs, p99 {c.get('p99', float('nan')):.0f} µs; deadline misses "
                      f"{summary['deadline_misses']}, dropped measurements {summary['dropped_measurements']}, lost "
                      f"commands {summary['lost_commands']}; on time {100 * summary['on_time']:.1f} % at "
                      f"{summary['achieved_rate_hz']:.0f} Hz; "
                      f"wrote {len(files)} files to {out}", markup=False, highlight=False)
    if summary["ended"] != "completed":
        err_console.print(f"rig: {summary['ended']}; the log up to there is in {out}", markup=False, highlight=False)
        raise typer.Exit(INTERRUPTED if summary["ended"] == "interrupted" else 1)
    if not summary["success"]:  # as `simulate` does on a failed check
        failed = [f"final deviation {summary['final_deviation']:.4g} rad > {summary['final_deviation_limit']:.4g} rad"
                  if not summary["final_deviation"] <= summary["final_deviation_limit"] else "",
                  f"on time {100 * summary['on_time']:.1f} % < {100 * summary['on_time_limit']:.1f} % of the samples "
                  f"(achieved {summary['achieved_rate_hz']:.0f} Hz of {summary['rate_hz']} Hz)"
                  if summary["on_time"] < summary["on_time_limit"] else ""]
        err_console.print(f"rig: the run failed its check: {'; '.join(f for f in failed if f)}; the log is in {out}",
                          markup=False, highlight=False)
        raise typer.Exit(1)


cache_app = typer.Typer(help="The generated-code cache ($PENDULAB_CACHE_DIR, default ~/.cache/pendulab).",
                        no_args_is_help=True)
app.add_typer(cache_app, name="cache")


CACHED = ("models", "kernels", "loops")  # the cache's kinds of generated module: each in a folder of its own


def _cache_modules():
    from pendulab.mechanics.codegen import cache_root  # deferred: CLI start-up

    root = cache_root()
    return root, sorted(p for kind in CACHED for p in (root / kind).glob("*/*.py"))


@cache_app.command("info")
def cache_info(json_out: bool = JsonOpt):
    """Where the cache is, what it holds, and whether every cached file is intact."""
    from pendulab.mechanics.codegen import cache_problem  # deferred: CLI start-up

    root, modules = _cache_modules()
    size = sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) if root.is_dir() else 0
    problems = {str(m.parent): p for m in modules if (p := cache_problem(m))}
    data = {"root": str(root), "bytes": size, **{kind: sum(m.parent.parent.name == kind for m in modules) for kind in CACHED},
            "problems": problems}
    if json_out:
        return _print_json(data)
    console.print(f"{root}: {data['models']} models, {data['kernels']} kernel libraries, {data['loops']} loops, "
                  f"{size / 2**20:.1f} MiB")
    for folder, why in problems.items():
        console.print(f"damaged (rebuilt on next use): {why}", markup=False)
    if not problems:
        console.print("every cached file matches its checksum")


@cache_app.command("clear")
def cache_clear():
    """Remove every generated model, kernel library and loop and every built export (rebuilt, and compiled again, on
    next use)."""
    import shutil  # deferred: CLI start-up

    root, modules = _cache_modules()
    size = sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) if root.is_dir() else 0
    for kind in (*CACHED, "sil"):
        shutil.rmtree(root / kind, ignore_errors=True)
    console.print(f"removed {len(modules)} cached modules ({size / 2**20:.1f} MiB) from {root}")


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
        return _print_json(data)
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
    folder = _output(ctx, out, overwrite) if out else contextlib.nullcontext()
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
        _print_json(data)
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
    with _status("identify furuta") as say:
        say(f"least squares of {', '.join(names)} on the replay of {log.name}")
        res = identify(plant, record, names, horizon)
    data = res.as_dict()
    for warning in res.warnings:
        err_console.print(f"warning: {warning}", markup=False, highlight=False)
    if json_out:
        _print_json(data)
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
    with _status("identify friction") as say:
        say("sliding-mode observer over the record, then least squares")
        res = identify_from_log(obs, t, y, u, model, window=window, bounded=bounded, smooth=smooth,
                                min_speed=min_speed)
    if plot:
        from pendulab.viz.plots import plot_friction_fit  # deferred: CLI start-up

        plot_friction_fit(res, res.fits, plot)
    warned = [f"{j}: {w}" for j, f in res.fits.items() for w in f.warnings]
    if json_out:
        _print_json(res.as_dict())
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


class _Notices(logging.Handler):
    """pendulab's notices (compiling, a rebuilt cache) as ``pendulab: ...`` lines on the current stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"pendulab: {record.getMessage()}", file=sys.stderr, flush=True)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A Python warning as one line on stderr, without the source line it came from."""
    print(f"pendulab: warning: {message}", file=sys.stderr, flush=True)


def main() -> None:
    """Entry point: run the app; pendulab errors become one line and exit code 2 (Typer turns Ctrl-C into 130)."""
    log = logging.getLogger("pendulab")
    if not any(isinstance(h, _Notices) for h in log.handlers):
        log.addHandler(_Notices())
        log.setLevel(logging.INFO)
    warnings.showwarning = _show_warning
    previous = signal.signal(signal.SIGTERM, _terminated) if threading.current_thread() is threading.main_thread() \
        else None
    try:
        app()
    except PendulabError as e:
        err_console.print(f"error: {e}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _terminated(sig, frame):
    """SIGTERM stops a command as Ctrl-C does: what is finished is kept, no staging folder is left (exit 130)."""
    raise KeyboardInterrupt


if __name__ == "__main__":
    main()
