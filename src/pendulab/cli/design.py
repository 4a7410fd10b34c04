"""Commands of models and designs: ``models``, ``params``, ``linearize``, ``lqr``, ``schema``, ``experiments``."""

from __future__ import annotations

from typing import Optional

import numpy as np
import typer
from rich.table import Table

from pendulab.cli.common import AtOpt, JsonOpt, SetOpt, app, console, linear_model, print_json
from pendulab.errors import ConfigError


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
        return print_json(data)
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
        return print_json({"system": model, "parameter_set": set_name, "description": ps.description,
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

    _, lin = linear_model(model, set_name, at, deg, affine)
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
        return print_json(data)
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
    _, lin = linear_model(model, set_name, at, deg, False)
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
        return print_json(data)
    np.set_printoptions(precision=5, suppress=True, linewidth=120)
    console.print(f"K = {np.asarray(data['K'])}" + (f"  on {names}" if delay else ""), markup=False)
    console.print("closed-loop eigenvalues: " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in data["closed_loop_eigenvalues"]))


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
        return print_json(rows)
    t = Table(title="shipped experiments (pendulab simulate NAME; pendulab experiments --show NAME prints one)",
              caption=f"files in {folder}")
    t.add_column("name", no_wrap=True)
    t.add_column("description", overflow="fold")
    for r in rows:
        t.add_row(r["name"], r["description"])
    console.print(t)
