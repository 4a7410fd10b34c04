"""Commands that run an experiment: ``simulate``, ``demo``, ``animate``, ``reproduce``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.markup import escape
from rich.table import Table

from pendulab.cli.common import (
    JsonOpt,
    OverwriteOpt,
    app,
    console,
    err_console,
    output_folder,
    print_json,
    progress,
    status,
)
from pendulab.errors import ConfigError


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
    with output_folder(ctx, out, overwrite) as folder:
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
        print_json({**run.result.summary(), "checks": checks, "warnings": run.warnings,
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
def demo(ctx: typer.Context, out: Optional[Path] = typer.Option(None, "--out", help="Folder for the result files and plots "
                                            "(default out/demo, or out/demo-swingup); a previous demo there is replaced."),
         swing_up: bool = typer.Option(False, "--swing-up", help="From hanging at rest: swing up, then catch and balance."),
         json_out: bool = JsonOpt):
    """Main job: Furuta model → linearize at upright → LQR + observer → balance from 10° off upright."""
    from pendulab.demo import run_demo  # deferred: CLI start-up

    out = out or Path("out/demo-swingup" if swing_up else "out/demo")
    with output_folder(ctx, out, False, owner=True) as folder, status("demo") as say:
        report = run_demo(folder.path, progress=say, swing_up=swing_up)
        files = folder.commit(extra={"passed": report.run.passed})
    if json_out:
        print_json({"steps": dict(report.steps), "passed": report.run.passed, "files": [str(f) for f in files]})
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
    with status("animate") as say:
        say("frames from the model's kinematics")
        fr = frames(result_dir, fps=fps)
        if html:
            say(f"writing {html}")
            console.print(f"wrote {write_html(fr, html)}")
    for path in (p for p in (mp4, gif) if p):
        try:
            with progress(f"rendering {path}", len(fr.t)) as update:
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
    with output_folder(ctx, out, overwrite) as folder, status("reproduce") as say:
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
