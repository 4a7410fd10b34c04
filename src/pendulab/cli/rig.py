"""``pendulab rig``: the board's emulator (``emulate``), hardware in the loop (``hil``) and the host loop (``run``)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from pendulab.cli.common import INTERRUPTED, JsonOpt, OverwriteOpt, app, console, err_console, output_folder, print_json
from pendulab.errors import ConfigError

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
    from pendulab.rig import hil  # deferred: CLI start-up

    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration {duration}: must be a finite number of seconds > 0")
    setup = experiment.build(config)
    with output_folder(ctx, out, overwrite) as folder:
        try:
            outcome, link = hil.run(setup, firmware_dir, duration)
        except KeyboardInterrupt:
            err_console.print(f"rig hil interrupted: the firmware is stopped, nothing written to {out}", markup=False,
                              highlight=False)
            raise typer.Exit(INTERRUPTED) from None
        summary = hil.summary(setup, outcome, link, firmware_dir)
        files = _write_run(folder, setup, hil.rows_of(outcome, link), summary, firmware=str(firmware_dir))
    if json_out:
        print_json({**summary, "files": [str(f) for f in files]})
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
    from pendulab.io.outputs import stop_requested  # deferred: CLI start-up
    from pendulab.rig.host import run as run_host  # deferred: CLI start-up

    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration {duration}: must be a finite number of seconds > 0")
    if baud <= 0:
        raise ConfigError(f"--baud {baud}: must be > 0")
    if mode not in ("host", "board"):
        raise ConfigError(f"--mode {mode!r}: must be host or board")
    setup = experiment.build(config)
    with output_folder(ctx, out, overwrite) as folder:
        with stop_requested() as stopped:
            rows, summary = run_host(setup, port, duration, baud, stopped,
                                     say=lambda t: err_console.print(f"rig: {t}", markup=False, highlight=False),
                                     board=mode == "board")
        files = _write_run(folder, setup, rows, summary, ended=summary["ended"])
    if json_out:
        print_json({**summary, "files": [str(f) for f in files]})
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


def _write_run(folder, setup, rows, summary: dict, **meta) -> list:
    """A rig run's folder: ``rig_log.csv``, ``summary.json`` and its record (``meta`` added), committed whole."""
    from pendulab.io.outputs import atomic_write  # deferred: CLI start-up
    from pendulab.rig.host import write_log  # deferred: CLI start-up
    from pendulab.sim.result import to_json  # deferred: CLI start-up

    write_log(rows, setup, folder.path / "rig_log.csv")
    atomic_write(folder.path / "summary.json", lambda f: f.write(to_json(summary).encode()))
    return folder.commit(setup.config, {"experiment": setup.name, **meta})
