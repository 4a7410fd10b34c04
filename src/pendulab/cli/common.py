"""The command line's shared pieces: the Typer app, the consoles, the common options, the output folder,
progress and JSON printing, and the operating-point parser."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console

from pendulab.errors import ConfigError, named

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


def output_folder(ctx: typer.Context, out: Path, overwrite: bool, owner: bool = False):
    """The command's :class:`~pendulab.io.outputs.OutputFolder`, checked before any work is done; its
    manifest records the command's name and arguments."""
    from pendulab.io.outputs import OutputFolder  # deferred: CLI start-up

    return OutputFolder(out, ctx.info_name, ctx.params, overwrite=overwrite, owner=owner)


@contextmanager
def progress(label: str, total: int):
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
def status(label: str):
    """``update(text)`` on stderr: a spinner on a terminal, else one plain line per step."""
    if err_console.is_terminal:
        with err_console.status(label) as status:
            yield status.update
        return
    yield lambda text: err_console.print(f"{label}: {text}", markup=False, highlight=False)


def print_json(obj) -> None:
    from pendulab.sim.result import to_json  # deferred: CLI start-up

    typer.echo(to_json(obj))


def parse_at(at: str, deg: bool, plant):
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


def linear_model(model: str, set_name: Optional[str], at: str, deg: bool, affine: bool):
    from pendulab.analysis.linearize import linearize  # deferred: CLI start-up
    from pendulab.systems import resolve  # deferred: CLI start-up

    plant = resolve(model, set_name)
    with named("--at", at):
        return plant, linearize(plant, parse_at(at, deg, plant), affine=affine)
