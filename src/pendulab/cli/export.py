"""``pendulab export``: the controller as C99 (``c``) and inside the board's firmware (``firmware``)."""

from __future__ import annotations

from pathlib import Path

import typer

from pendulab.cli.common import JsonOpt, OverwriteOpt, app, console, output_folder, print_json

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
    with output_folder(ctx, out, overwrite) as folder:
        code.write(folder.path)
        files = folder.commit(cfg, {"experiment": name, **{k: code.info[k] for k in (
            "flops_per_step", "state_bytes", "constant_bytes")}})
    if json_out:
        return print_json({**code.info, "files": [str(f) for f in files]})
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
    with output_folder(ctx, out, overwrite) as folder:
        firmware.write(fw, code, folder.path)
        files = folder.commit(setup.config, fw.as_dict())
    if json_out:
        return print_json({**fw.as_dict(), "files": [str(f) for f in files]})
    console.print(f"{setup.name}: firmware for {board} ({mode}), {fw.rate_hz} Hz; wrote {len(files)} files to {out}; "
                  f"`make -C {out}` builds it, `pendulab rig hil {config} --firmware {out} --duration 3 --out RUN` "
                  "runs it against the simulated plant", markup=False, highlight=False)
