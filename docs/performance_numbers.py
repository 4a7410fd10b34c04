"""Print the current-state table of docs/performance.md from the bench run recorded in docs/performance.json.

Record a run: ``.venv/bin/pendulab bench --json > docs/performance.json`` (about 15 minutes with the
``[bench]`` peers installed), then ``.venv/bin/python docs/performance_numbers.py``; ``tests/test_docs.py``
checks that docs/performance.md contains exactly this output for the recorded run.
"""

import json
from pathlib import Path

RUN = Path(__file__).with_name("performance.json")


def _t(s: float) -> str:
    return f"{1e3 * s:.3g} ms" if s < 1 else f"{s:.3g} s"


def _n(k: int) -> str:
    return f"{k:,}".replace(",", " ")


def _x(r: float) -> str:
    return f"{r:.2f}×" if r < 10 else f"{r:.0f}×"


def current_table(data: dict | None = None) -> str:
    """Every workload with its target, the recorded measurement and, where one runs the same, the peers."""
    d = data or json.loads(RUN.read_text())
    w, sec, r = d["workloads"], d["workloads"]["seconds"], d["workloads"]["ratios"]
    m = d["machine"]

    def peers(workload, names=("student", "python_control", "mujoco", "drake", "drake_discrete")):
        label = {"student": "student code", "python_control": "python-control", "mujoco": "MuJoCo",
                 "drake": "Drake", "drake_discrete": "Drake discrete"}
        cells = [f"{label[n]} {_x(r[k])}" for n in names if (k := f"{workload}_{n}_over_engine") in r]
        return "slower by: " + ", ".join(cells) if cells else ""

    rows = [f"Recorded by `pendulab bench --json` on {m['cores']} cores of an {m['cpu']} (Python {m['python']}, "
            f"Numba {m['numba']}, NumPy {m['numpy']}); medians; ratios are timed in the same run. The hand-written "
            f"limit kernel took {_t(sec['W2_limit_kernel'])} for W2 in this run, against 0.93-1.06 ms on "
            "the quiet 2-core Intel Xeon of the history below: compare ratios, whose two sides are timed in turn, "
            "rather than times across machines.", "",
            "| workload | measured | target | peers on the same workload |", "|---|---|---|---|",
            f"| W1: 10 s open-loop drop, RK4 at 1 ms | {_t(sec['W1_engine'])} | | {peers('W1')} |",
            "| W2 bare: 10 s LQR balance at 1 kHz, ±24 V; / the hand-written limit kernel | "
            f"{_t(sec['W2_engine_bare'])}; {_x(r['W2_bare_vs_limit'])} | ≤ 1.35× | |",
            "| W2 full loop: + Luenberger observer and 2000-pulse ×4 encoders | "
            f"{_t(sec['W2_engine_full_loop'])} | ≤ 2 ms | {peers('W2')} |",
            f"| W2 from a mechanism file / from the Python system | {_x(r['W2_mechanism_file_vs_python_system'])} | ≈ 1× | |",
            f"| W3: {_n(w['W3_rollouts'])} rollouts ±20 % on every core | {_t(sec['W3_engine'])}; per rollout / "
            f"(limit / cores) {_x(r['W3_engine_per_rollout_vs_single_limit_per_core'])} | ≤ 6 s; ≤ 0.6× | |",
            f"| W3 by `pendulab montecarlo`, start to files / limit kernel on every core | "
            f"{_x(r['W3_cli_vs_limit_kernel'])} | ≤ 1.3× | |",
            f"| W4: the W2 loop on fivebar-spherical | {_t(sec['W4_engine'])} | ≤ 15 ms | "
            + (f"MuJoCo's five-bar (open loop, soft equality): {_x(r['W4_open_loop_mujoco_rollout_over_engine'])} slower"
               if "W4_open_loop_mujoco_rollout_over_engine" in r else "") + " |",
            f"| cold process: generate, compile, first Furuta rollout | {_t(d['cold_load_and_first_rollout_s'])} "
            f"| ≤ {d['targets']['cold_load_and_first_rollout_s']:g} s | |",
            f"| warm model load | {_t(d['warm_load_s'])} | ≤ {d['targets']['warm_load_s']:g} s | |",
            f"| a new loop configuration of cached parts: process start to first rollout | "
            f"{_t(d['new_configuration_s'])} | ≤ {d['targets']['new_configuration_s']:g} s | |"]
    if "animate_mp4_5s_run_s" in d:
        rows.append(f"| `pendulab animate --html --mp4` of a 5 s run, start to files | {_t(d['animate_mp4_5s_run_s'])} | "
                    f"≤ {d['targets']['animate_mp4_5s_run_s']:g} s | |")
    for name, c in d["commands"].items():
        rows.append(f"| `pendulab {name}`, cold / warm cache | {_t(c['cold_s'])} / {_t(c['warm_s'])} | "
                    f"≤ {c['cold_target_s']:g} s / ≤ {c['warm_target_s']:g} s | |")
    der = d["derivation"]
    sym = der["symbolic_linearize_cold_cpu_s"]
    rows += ["", "Your own mechanism, cold cache: CPU seconds of `pendulab linearize FILE --at upright` for an n-link "
             "pendulum on a cart (`pendulab.benchmarks.derivation.write_chain`), on the recursive route that mechanism "
             "files take and on the symbolic one:", "",
             "| degrees of freedom | recursive route, CPU-s | target | symbolic route, CPU-s |", "|---|---|---|---|"]
    for dof, cpu in der["linearize_cold_cpu_s"].items():
        goal = der["targets_cpu_s"].get(dof)
        rows.append(f"| {dof} | {cpu:.1f} | {f'≤ {goal:g}' if goal else ''} | "
                    f"{f'{sym[dof]:.1f}' if dof in sym else ''} |")
    return "\n".join(rows)


def compiles_table(data: dict | None = None) -> str:
    """What compiles, when, and what it cost in the recorded run (one process on an empty cache)."""
    d = data or json.loads(RUN.read_text())
    c, chain = d["compile_cpu_s"], d["derivation"]["linearize_cold_cpu_s"]
    rows = ["| what | compiled | from | CPU-s, cold |", "|---|---|---|---|",
            "| a shipped Python system's model (Furuta, five-bars, motor pendulum) | once per model option | its "
            "shipped derivation (`src/pendulab/systems/derived/`, written by `make derivations`): no SymPy on a cold "
            "cache, unless the derivation is stale or `derivation=\"symbolic\"` is asked for | the Furuta's: "
            f"{c['model']:.2f}; its linearization and LQR (uncompiled) {c['linearize_and_design']:.2f} |",
            "| a mechanism file's model | once per file content | straight-line code from the recursive algorithms "
            "(docs/mechanisms.md) | the derivation table above: "
            f"{chain[min(chain, key=int)]:.1f} for {min(chain, key=int)} DOF, a whole `pendulab linearize` |",
            "| the first loop on a plant: the plant's loop function, the blocks' kernels it uses, its sample loop "
            "| once per loop size, and once per plant for the kernels that call the plant | `pendulab.sim.assemble`'s "
            f"kernel libraries | the Furuta's bare LQR loop: {c['first_loop_on_the_plant']:.2f} |",
            "| a new loop configuration: the kernels it adds, its sample loop | once per configuration | its own "
            "module, which calls the above | + encoder, noise, input delay: "
            f"{c['new_loop_configuration']:.2f} |",
            "| a batch driver (lock-step lanes, from 64 rollouts on; or one rollout at a time) | once per configuration, "
            "when it first runs a batch "
            f"| the same module | that configuration's lanes: {c['its_batch_driver']:.2f} |",
            "| a configuration with a user's controller or observer function | its sample loop, with the user's "
            "function bound in, in memory once per process (the kernels come from the cache) | the user's code | "
            "as a new configuration, in every process |",
            "| software in the loop (`--controller-from`) | the C by gcc once per export, the loop around it once "
            "| `pendulab.export.sil`, cached by the files' hash | not timed by the bench |"]
    return "\n".join(rows)


def sections() -> list[str]:
    return [current_table(), compiles_table()]


if __name__ == "__main__":
    print(*sections(), sep="\n\n")
