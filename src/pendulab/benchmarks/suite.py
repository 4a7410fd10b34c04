"""Workloads W1–W4 of issue 5, run side by side in one process and reported as medians and ratios.

- W1: 10 s open-loop drop from 175° (Furuta); and a batch of ``w1_batch`` drops (170–179°) in one call;
- W2: 10 s LQR balance at 1 kHz from 10° off upright, ±24 V (bare: full-state LQR; full loop:
  + Luenberger observer + 2000-pulse ×4 encoders);
- W3: 10 000 rollouts of the bare W2 loop with ±20 % masses and inertias, both cores; against the
  hand-written kernel run on every core (``limit.w3``), and as the command a user runs (W3-cli:
  ``pendulab montecarlo`` of the same workload, process start to files written);
- W4: the W2 LQR loop on ``fivebar-spherical`` (10 s at 1 kHz, 1 % of the thesis's H(0)); and a batch of
  ``w4_batch`` of its rollouts in one call on every core (rollouts in parallel: a closed chain has no
  lock-step lanes);
- W2 on the Furuta pendulum written as a mechanism file (``furuta-dh.toml``, the same model by its DH rows):
  a mechanism file is no slower than a system written in Python.

Baselines (``pendulab.benchmarks.baselines``) run W1/W2 on the same model and gain (MuJoCo also
W1 and the batch of drops by its C-level ``rollout``, in a smaller batch timed per rollout; Drake W2 only,
with its own LQR gain, whose difference from pendulab's is reported); the
hand-written Numba kernel (``pendulab.benchmarks.limit``) is the "limit" for bare W2. The two
sides of each target ratio (W2 bare and its limit, W3 and ``limit.w3``, W3-cli and ``limit.w3``,
W4 and W2 bare) are timed in turn, so that a load burst on a shared machine moves both.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np

from pendulab.analysis.linearize import linearize
from pendulab.benchmarks import baselines as bl
from pendulab.benchmarks import limit
from pendulab.control import lqr
from pendulab.estimation import luenberger
from pendulab.io.matrices import parse_matrix
from pendulab.params import as_toml
from pendulab.sim import Encoder, simulate
from pendulab.sim.batch import BatchMetric, simulate_batch
from pendulab.systems import get_system, resolve


def median_time(fn, repeat: int) -> float:
    return median_times([fn], repeat)[0]


def median_times(fns, repeat: int) -> list[float]:
    """Medians of ``repeat`` timed calls of each of ``fns``, called in turn (a ratio of two is then measured
    under the same load of a shared machine)."""
    times = [[] for _ in fns]
    for _ in range(repeat):
        for fn, ts in zip(fns, times):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
    return [float(np.median(ts)) for ts in times]


W3_EXPERIMENT = """name = "bench-w3"
description = "pendulab bench W3: the bare W2 loop (full-state LQR, +-24 V, 1 kHz, 10 s) over masses and inertias +-20 %."
[model]
name = "furuta"
parameter_set = "unam2020"
[simulation]
duration = 10.0
sample_rate = 1000.0
initial_state = [0.0, 170.0, 0.0, 0.0]
angle_unit = "deg"
seed = 0
[design]
at = "upright"
[controller]
type = "lqr"
Q = "100*diag(25, 25, 1, 1)"
R = 1
[actuator]
limit = 24.0
[montecarlo]
seed = 0
spread = 0.2
vary = ["kg", "kg m^2"]
channel = "q2"
settle_from = 5.0
"""


def _w3_cli(rollouts: int, repeat: int, limit_kernel) -> tuple[float, float]:
    """Seconds of ``pendulab montecarlo`` of W3 in a new process, from its start to its files written,
    and of ``limit_kernel()``, timed in turn."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "w3.toml"
        path.write_text(W3_EXPERIMENT)

        def command(n: int):
            subprocess.run([sys.executable, "-m", "pendulab.cli", "montecarlo", str(path), "--n", str(n), "--no-plots",
                            "--no-worst", "--out", str(Path(folder) / "out"), "--overwrite"], check=True,
                           capture_output=True)

        command(2)  # the batch kernel from the cache, as any later run finds it
        cli, limit_s = median_times([lambda: command(rollouts), limit_kernel], repeat)
    return cli, limit_s


def run(repeat: int = 5, w3_rollouts: int = 10_000, baselines: bool = True, progress=None,
        w4_batch: int = 1000, w1_batch: int = 10_000) -> dict:
    """Measure every workload; returns seconds (medians of ``repeat`` runs; of ``10 repeat + 1`` for the
    millisecond workloads W1 and W2) and ratios."""
    say = progress or (lambda s: None)
    plant = resolve("furuta", "unam2020")
    lin = linearize(plant, "upright")
    Q, R = 100 * np.diag([25.0, 25.0, 1.0, 1.0]), np.eye(1)
    ctrl = lqr(lin, Q, R)
    obs = luenberger(lin, [-40, -45, -50, -55])
    x0 = lin.x_eq + np.array([0.0, -np.deg2rad(10.0), 0.0, 0.0])
    drop = np.array([0.0, np.deg2rad(175.0), 0.0, 0.0])
    sat = (-24.0, 24.0)
    out: dict = {"repeat": repeat, "seconds": {}, "ratios": {}, "skipped": {}}
    sec = out["seconds"]

    say("W1/W2: engine")
    drops = np.column_stack([np.zeros(w1_batch), np.deg2rad(np.linspace(170.0, 179.0, w1_batch)),
                             np.zeros(w1_batch), np.zeros(w1_batch)])
    w1 = lambda: simulate(plant, drop, duration=10.0)  # noqa: E731
    w2 = lambda: simulate(plant, x0, duration=10.0, controller=ctrl, u_limits=sat, seed=0)  # noqa: E731
    w2f = lambda: simulate(plant, x0, duration=10.0, controller=ctrl, observer=obs, u_limits=sat,  # noqa: E731
                           encoder=Encoder(2000, 4), seed=0)
    t0 = time.perf_counter()
    w1(), w2(), w2f()
    sec["first_call_compile_or_cache_load"] = time.perf_counter() - t0
    short = out["repeat_millisecond_workloads"] = 10 * repeat + 1  # a burst of load moves only a few of them
    sec["W1_engine"] = median_time(w1, short)
    # what a call costs besides the loop (checks, records, result): a one-sample rollout
    sec["W2_engine_call_overhead"] = median_time(
        lambda: simulate(plant, x0, duration=1e-3, controller=ctrl, u_limits=sat, seed=0), short)
    sec["W2_engine_full_loop"] = median_time(w2f, short)
    say(f"W1: a batch of {w1_batch} drops on all cores")
    w1b = lambda: simulate_batch(plant, drops, metric=BatchMetric("q2"), duration=10.0)  # noqa: E731
    simulate_batch(plant, drops[:2], metric=BatchMetric("q2"), duration=10.0)
    sec["W1_batch_engine"] = median_time(w1b, 1)
    out["W1_batch_rollouts"] = w1_batch

    say("W2: the Furuta pendulum as a mechanism file")
    with tempfile.TemporaryDirectory() as folder:
        values = Path(folder) / "unam2020.toml"
        values.write_text(as_toml(plant.params, get_system("furuta")).replace('variant = "thesis"\n', ""))
        mine = resolve(str(Path(str(resources.files("pendulab.benchmarks"))) / "furuta-dh.toml"), str(values))
    w2m = lambda: simulate(mine, x0, duration=10.0, controller=ctrl, u_limits=sat, seed=0)  # noqa: E731
    w2m()
    python_system, sec["W2_mechanism_file_bare"] = median_times([w2, w2m], short)

    say("W2: hand-written limit kernel")
    th = limit.thetas(plant.params.values)
    limit.w2(x0, th, ctrl.K[0], lin.x_eq, 24.0, 1e-3, 10)
    w2_limit = lambda: limit.w2(x0, th, ctrl.K[0], lin.x_eq, 24.0, 1e-3, 10_000)  # noqa: E731
    # the target ratios' two sides timed in turn, under the same load of a shared machine
    sec["W2_engine_bare"], sec["W2_limit_kernel"] = median_times([w2, w2_limit], short)

    say(f"W3: {w3_rollouts} rollouts on all cores")
    P = np.array([plant.model.plant(plant.params.perturbed(0.2, s, units=("kg", "kg m^2"))).p
                  for s in range(w3_rollouts)])
    X0 = np.tile(x0, (w3_rollouts, 1))
    metric = BatchMetric("q2", settle_from=5.0)
    w3 = lambda: simulate_batch(plant, X0, metric=metric, params=P, duration=10.0, controller=ctrl, u_limits=sat)  # noqa: E731
    first = w3()
    out["W3_rollouts"] = w3_rollouts
    out["W3_deterministic"] = bool(np.array_equal(first.values, w3().values))
    out["W3_success_rate"] = float(first.success.mean())
    TH = np.array([limit.thetas(plant.params.perturbed(0.2, s, units=("kg", "kg m^2")).values)
                   for s in range(w3_rollouts)])
    w3_limit = lambda: limit.w3(X0, TH, ctrl.K[0], lin.x_eq, 24.0, 1e-3, 10_000)  # noqa: E731
    w3_limit()
    sec["W3_engine"], sec["W3_limit_kernel"] = median_times([w3, w3_limit], max(1, min(repeat, 3)))
    say(f"W3-cli: pendulab montecarlo of the same {w3_rollouts} rollouts, process start to files written")
    sec["W3_cli"], sec["W3_limit_kernel_beside_cli"] = _w3_cli(w3_rollouts, max(1, min(repeat, 2)), w3_limit)

    say("W4: fivebar-spherical")
    fb = resolve("fivebar-spherical", "cicese2020")
    flin = linearize(fb, "upright")
    fK = lqr(flin, parse_matrix("blockdiag(8 I, 0.2 I)", 8, "Q"), np.eye(2))
    h0 = 0.01 * np.array([0, 0.1, 0.01, -0.1, 0, 0, 0, 0])
    w4 = lambda: simulate(fb, h0, duration=10.0, controller=fK, seed=0)  # noqa: E731
    w4o = lambda: simulate(fb, h0, duration=10.0)  # noqa: E731  (open loop: the MuJoCo five-bar's workload)
    w4()
    sec["W4_engine"], sec["W2_engine_bare_beside_W4"] = median_times([w4, w2], repeat)
    say(f"W4: a batch of {w4_batch} rollouts on all cores")
    H0 = np.tile(h0, (w4_batch, 1))
    w4b = lambda: simulate_batch(fb, H0, metric=BatchMetric("q3", settle_from=5.0), duration=10.0, controller=fK)  # noqa: E731
    simulate_batch(fb, H0[:2], metric=BatchMetric("q3", settle_from=5.0), duration=10.0, controller=fK)
    sec["W4_batch"] = median_time(w4b, 1)
    out["W4_batch_rollouts"] = w4_batch

    if baselines:
        w2_1s = simulate(plant, x0, duration=1.0, controller=ctrl, u_limits=sat, seed=0).x[-1]  # what a peer reproduces
        f = bl.lambdified_rhs(plant)
        say("baselines: student code (SymPy lambdify + solve_ivp per sample)")
        sec["W1_student"] = median_time(lambda: bl.student_w1(f, drop), repeat)
        sec["W2_student"] = median_time(lambda: bl.student_w2(f, x0, ctrl.K, lin.x_eq, 24.0), repeat)
        say("baselines: python-control nlsys")
        sec["W1_python_control"] = median_time(lambda: bl.python_control_w1(f, drop), repeat)
        sec["W2_python_control"] = median_time(lambda: bl.python_control_w2(f, x0, ctrl.K, lin.x_eq, 24.0), repeat)
        model = bl.mujoco_model(plant.params.values)
        if model is None:
            out["skipped"]["mujoco"] = "MuJoCo is not installed (pip install mujoco, or make bench)"
        else:
            say("baselines: MuJoCo mj_step loop")
            sec["W1_mujoco"] = median_time(lambda: bl.mujoco_w2(model, drop, ctrl.K, lin.x_eq, 24.0, control=False), repeat)
            sec["W2_mujoco"] = median_time(lambda: bl.mujoco_w2(model, x0, ctrl.K, lin.x_eq, 24.0), repeat)
            out["W2_mujoco_deviation_at_1s"] = float(np.abs(
                bl.mujoco_w2(model, x0, ctrl.K, lin.x_eq, 24.0, duration=1.0) - w2_1s).max())
            say("baselines: MuJoCo's C-level rollout (one drop; a batch of drops on every core)")
            sec["W1_mujoco_rollout"] = median_time(lambda: bl.mujoco_rollout(model, drop[None, :2], drop[None, 2:], threads=1), repeat)
            n_mj = max(2, w1_batch // 50)  # MuJoCo's steps cost ~100x pendulab's here: a smaller batch, per rollout
            sec["W1_batch_mujoco_rollout"] = median_time(
                lambda: bl.mujoco_rollout(model, drops[:n_mj, :2], drops[:n_mj, 2:], threads=os.cpu_count() or 1), 1)
            out["W1_batch_mujoco_rollouts"] = n_mj
            say("baselines: MuJoCo five-bar, its loop closed by an equality constraint (W4 open loop)")
            fb_mj = bl.mujoco_fivebar(fb.params.values)
            x_mj, out["W4_open_loop_mujoco_constraint_gap_m"] = bl.mujoco_fivebar_open_loop(fb_mj, fb, h0)
            out["W4_open_loop_mujoco_deviation"] = float(np.abs(x_mj - w4o().x[-1]).max())
            qpos, qvel = bl.mujoco_fivebar_state(fb, h0)
            sec["W4_open_loop_engine"], sec["W4_open_loop_mujoco_rollout"] = median_times(
                [w4o, lambda: bl.mujoco_rollout(fb_mj, qpos[None], qvel[None], threads=1)], repeat)
        if not bl.drake_installed():
            out["skipped"]["drake"] = "Drake is not installed (pip install drake, or make bench)"
        else:
            say("baselines: Drake MultibodyPlant, its LQR and Simulator (continuous plant; discrete plant)")
            Kd = bl.drake_lqr(plant.params.values, lin.x_eq, Q, R)
            out["W2_drake_lqr_gain_relative_difference"] = float(np.abs(Kd - ctrl.K).max() / np.abs(ctrl.K).max())
            for key, discrete in (("W2_drake", False), ("W2_drake_discrete", True)):
                loop = bl.drake_loop(plant.params.values, Kd, lin.x_eq, 24.0, discrete=discrete)
                out[f"{key}_deviation_at_1s"] = float(np.abs(bl.drake_w2(loop, x0, 1.0) - w2_1s).max())
                sec[key] = median_time(lambda: bl.drake_w2(loop, x0), repeat)
    r = out["ratios"]
    r["W2_bare_vs_limit"] = sec["W2_engine_bare"] / sec["W2_limit_kernel"]
    r["W2_mechanism_file_vs_python_system"] = sec["W2_mechanism_file_bare"] / python_system  # measured in turn
    r["W3_cli_vs_limit_kernel"] = sec["W3_cli"] / sec["W3_limit_kernel_beside_cli"]  # both sides timed in turn
    r["W3_engine_vs_limit_kernel"] = sec["W3_engine"] / sec["W3_limit_kernel"]
    cores = os.cpu_count() or 1
    r["W3_engine_per_rollout_vs_single_limit_per_core"] = (sec["W3_engine"] / w3_rollouts) / (
        sec["W2_limit_kernel"] / cores)
    r["W2_bare_loop_only_vs_limit"] = (sec["W2_engine_bare"] - sec["W2_engine_call_overhead"]) / sec["W2_limit_kernel"]
    r["W4_vs_W2_bare"] = sec["W4_engine"] / sec["W2_engine_bare_beside_W4"]
    r["W4_batch_per_rollout_vs_W4"] = sec["W4_batch"] / w4_batch / sec["W4_engine"]
    for name in ("student", "python_control", "mujoco", "drake", "drake_discrete"):
        for w in ("W1", "W2"):
            key = f"{w}_{name}"
            if key in sec:
                ref = sec["W1_engine"] if w == "W1" else sec["W2_engine_full_loop"]
                r[f"{key}_over_engine"] = sec[key] / ref
    if "W4_open_loop_mujoco_rollout" in sec:
        r["W4_open_loop_mujoco_rollout_over_engine"] = sec["W4_open_loop_mujoco_rollout"] / sec["W4_open_loop_engine"]
    if "W1_mujoco_rollout" in sec:
        r["W1_mujoco_rollout_over_engine"] = sec["W1_mujoco_rollout"] / sec["W1_engine"]
        r["W1_batch_mujoco_rollout_over_engine_per_rollout"] = (
            sec["W1_batch_mujoco_rollout"] / out["W1_batch_mujoco_rollouts"]) / (sec["W1_batch_engine"] / w1_batch)
    out["targets"] = {"W3_cli_vs_limit_kernel_max": 1.3, "W3_engine_per_rollout_vs_single_limit_per_core_max": 0.6,
                      "W2_bare_vs_limit_max": 1.35, "W2_full_loop_max_s": 0.002, "W2_student_over_engine_min": 1000,
                      "W2_mujoco_over_engine_min": 30, "W3_max_s": 6.0, "W4_max_s": 0.015}
    return out
