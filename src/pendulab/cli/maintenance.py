"""``pendulab bench`` and ``pendulab cache``."""

from __future__ import annotations

import typer
from rich.table import Table

from pendulab.cli.common import JsonOpt, app, console, err_console, print_json, status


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
        with status("benchmarking") as say:
            load = loading.run(max(repeat, 5), progress=say)
            derive = derivation.run((2, 4, 6) if quick else range(2, 9), progress=say)
            work = suite.run(repeat, w3_rollouts=1000 if quick else 10_000, baselines=not quick, progress=say,
                             w4_batch=100 if quick else 1000, w1_batch=1000 if quick else 10_000)
    except KeyboardInterrupt:
        err_console.print("bench interrupted: no measurement is reported (it writes nothing)")
        raise typer.Exit(130) from None
    data = {**load, "derivation": derive, "workloads": work}
    if json_out:
        return print_json(data)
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
        return print_json(data)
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
