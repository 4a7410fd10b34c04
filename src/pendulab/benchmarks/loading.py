"""Benchmarks behind ``pendulab bench`` and ``benchmarks/``: model load and 10 s rollouts.

- cold load: a fresh process with an empty code cache generates the model (from its shipped
  derivation) and JIT-compiles it, then runs one rollout;
- warm load: a fresh process with that cache loads the model and runs one rollout
  (no SymPy, no compilation);
- rollout: the 10 s LQR balance at 1 kHz, in-process after warm-up, median of
  ``repeat`` runs; bare loop (full-state LQR + saturation) and full loop
  (Luenberger observer + encoder quantization + saturation);
- commands (:data:`COMMANDS`): ``pendulab ...`` in a new process, from its start to its result,
  with an empty cache (cold) and with the cache it left (warm);
- a new configuration of cached parts (:func:`new_configuration_s`): a process that runs a block list never
  run before, whose model and block kernels are cached, from its start to its first rollout;
- a movie (:func:`movie_seconds`): ``pendulab animate --html --mp4`` of a 5 s run, process start to files;
- what each compile costs (:func:`compile_seconds`): one process on an empty cache, stage by stage.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numba
import numpy as np

from pendulab.analysis.linearize import linearize
from pendulab.control import lqr
from pendulab.estimation import luenberger
from pendulab.sim import Encoder, simulate
from pendulab.systems import get_system
from pendulab.version import __version__

CHILD = r"""
import json, time
t0 = time.perf_counter()
from pendulab.systems import get_system
model = get_system("furuta").model("thesis")
plant = model.plant("unam2020")
t1 = time.perf_counter()
from pendulab.benchmarks.loading import w2_setup
run = w2_setup(plant, full_loop=True)
run()
t2 = time.perf_counter()
print(json.dumps({"model_load_s": t1 - t0, "load_and_first_rollout_s": t2 - t0}))
"""


NEW_CONFIGURATION = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from pendulab.analysis.linearize import linearize
from pendulab.control import lqr
from pendulab.sim import Encoder, simulate
from pendulab.systems import get_system
plant = get_system("furuta").model("thesis").plant("unam2020")
lin = linearize(plant, "upright")
ctrl = lqr(lin, 100 * np.diag([25.0, 25.0, 1.0, 1.0]), 1.0)
x0 = lin.x_eq + np.array([0.0, -np.deg2rad(10.0), 0.0, 0.0])
for blocks in json.loads(sys.argv[1]):
    kw = {k: (Encoder(*v) if k == "encoder" else v) for k, v in blocks.items()}
    simulate(plant, x0, duration=1.0, controller=ctrl, seed=0, **kw)
print(json.dumps({"s": time.perf_counter() - t0}))
"""
# the parts a user has run before (their kernels and the model cached), then a configuration never run
PARTS = [{"u_limits": [-24.0, 24.0], "encoder": [2000, 4]}, {"noise_std": [1e-3, 1e-3], "input_delay": 2}]
NEW = {"u_limits": [-24.0, 24.0], "encoder": [2000, 4], "noise_std": [1e-3, 1e-3], "input_delay": 2}


def new_configuration_s(cache: str) -> float:
    """Wall seconds from a new process's start to the first rollout of a configuration never run before,
    made of parts that are cached (the model and its block kernels; :data:`PARTS` run first)."""
    env = {**os.environ, "PENDULAB_CACHE_DIR": cache}
    run = [sys.executable, "-c", NEW_CONFIGURATION]
    subprocess.run([*run, json.dumps(PARTS)], env=env, capture_output=True, check=True)
    out = subprocess.run([*run, json.dumps([NEW])], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["s"]


COMPILES = r"""
import json, time
import numpy as np
from pendulab.analysis.linearize import linearize
from pendulab.control import lqr
from pendulab.sim import Encoder, simulate
from pendulab.sim.batch import BatchMetric, simulate_batch
from pendulab.systems import get_system
stages, mark = {}, [time.process_time()]
def stage(name):
    now = time.process_time()
    stages[name], mark[0] = now - mark[0], now
plant = get_system("furuta").model("thesis").plant("unam2020")
plant.rhs(np.zeros(plant.nx))
stage("model")
lin = linearize(plant, "upright")
ctrl = lqr(lin, 100 * np.diag([25.0, 25.0, 1.0, 1.0]), 1.0)
x0 = lin.x_eq + np.array([0.0, -np.deg2rad(10.0), 0.0, 0.0])
stage("linearize_and_design")
simulate(plant, x0, duration=0.01, controller=ctrl, u_limits=(-24.0, 24.0))
stage("first_loop_on_the_plant")
new = dict(controller=ctrl, u_limits=(-24.0, 24.0), encoder=Encoder(2000, 4), noise_std=[1e-3, 1e-3], input_delay=2)
simulate(plant, x0, duration=0.01, **new)
stage("new_loop_configuration")
simulate_batch(plant, np.tile(x0, (4, 1)), metric=BatchMetric("q2"), duration=0.01, lock_step=True, **new)
stage("its_batch_driver")
print(json.dumps(stages))
"""


def compile_seconds(cache: str) -> dict:
    """CPU seconds of each compile stage of one new process on the empty code cache ``cache``: the Furuta model
    (generated from its shipped derivation, its right-hand side compiled), its linearization (the Jacobians) and
    LQR, the first loop on it (the plant function of the loops, the block kernels it uses and its sample loop),
    a new configuration (the kernels it adds and its loop), and that configuration's lock-step batch driver."""
    env = {**os.environ, "PENDULAB_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, "-c", COMPILES], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


COMMANDS = {  # what a user runs first: arguments, and the seconds it may take cold and warm (issue 18)
    "lqr furuta": (["lqr", "furuta", "--Q", "100*diag(25,25,1,1)", "--R", "1"], 5.0, 1.0),
    "lqr fivebar-spherical": (["lqr", "fivebar-spherical", "--Q", "blockdiag(8 I, 0.2 I)", "--R", "1"], 15.0, 1.0),
}


def command_seconds(args: list[str], cache: str) -> float:
    """Wall seconds of ``pendulab ARGS`` in a new process using the code cache ``cache``."""
    env = {**os.environ, "PENDULAB_CACHE_DIR": cache}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pendulab.cli", *args], env=env, capture_output=True, check=True)
    return time.perf_counter() - t0


def movie_seconds(cache: str) -> float:
    """Wall seconds of ``pendulab animate RUN --html --mp4`` in a new process, for a 5 s run of the Furuta drop
    (30 frames per second), from its start to the files written (issue 34: at most 20 s)."""
    with tempfile.TemporaryDirectory() as folder:
        text = (resources.files("pendulab.experiments") / "furuta-drop.toml").read_text()
        exp = Path(folder) / "drop-5s.toml"
        exp.write_text(text.replace("duration = 10.0", "duration = 5.0", 1))
        command_seconds(["simulate", str(exp), "--out", f"{folder}/run", "--no-plots"], cache)
        return command_seconds(["animate", f"{folder}/run", "--html", f"{folder}/a.html", "--mp4",
                                f"{folder}/a.mp4"], cache)


def w2_setup(plant, full_loop: bool):
    """A callable that runs the 10 s LQR balance at 1 kHz from 10° off upright."""
    lin = linearize(plant, "upright")
    ctrl = lqr(lin, 100 * np.diag([25.0, 25.0, 1.0, 1.0]), 1.0)
    obs = luenberger(lin, [-40, -45, -50, -55]) if full_loop else None
    x0 = lin.x_eq + np.array([0.0, -np.deg2rad(10.0), 0.0, 0.0])
    kwargs = dict(duration=10.0, dt=1e-3, controller=ctrl, observer=obs, u_limits=(-24.0, 24.0), seed=0)
    if full_loop:
        kwargs["encoder"] = Encoder(2000, 4)
    return lambda: simulate(plant, x0, **kwargs)


def _child(cache: str) -> dict:
    env = {**os.environ, "PENDULAB_CACHE_DIR": cache}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    d = json.loads(out.stdout.strip().splitlines()[-1])
    d["process_s"] = time.perf_counter() - t0
    return d


def run(repeat: int = 7, progress=None) -> dict:
    """Measure cold/warm load and rollout times; returns a JSON-ready dict (seconds)."""
    say = progress or (lambda s: None)
    with tempfile.TemporaryDirectory() as cache:
        say("what each compile costs, on an empty cache")
        compiles = compile_seconds(cache)
    with tempfile.TemporaryDirectory() as cache:
        say("cold load (fresh cache: generate, compile)")
        cold = _child(cache)
        say("warm load (cached code)")
        warm = [_child(cache) for _ in range(3)]
        say("a new configuration of cached parts: process start to its first rollout")
        new_configuration = new_configuration_s(cache)
        say("pendulab animate --mp4 of a 5 s run")
        movie = movie_seconds(cache)
    commands = {}
    for name, (args, cold_target, warm_target) in COMMANDS.items():
        say(f"pendulab {name}: cold, then warm")
        with tempfile.TemporaryDirectory() as cache:
            cold_s = command_seconds(args, cache)
            warm_s = float(np.median([command_seconds(args, cache) for _ in range(3)]))
        commands[name] = {"cold_s": cold_s, "warm_s": warm_s, "cold_target_s": cold_target,
                          "warm_target_s": warm_target}
    plant = get_system("furuta").model("thesis").plant("unam2020")
    rollouts = {}
    for label, full in (("bare", False), ("full_loop", True)):
        say(f"rollouts: {label}")
        fn = w2_setup(plant, full)
        fn()
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        med = float(np.median(times))
        rollouts[label] = {"median_s": med, "min_s": float(min(times)), "real_time_factor": 10.0 / med, "runs": repeat}
    return {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "cpu": _cpu_model(), "system": platform.platform(),
                    "pendulab": __version__, "numba": numba.__version__, "numpy": np.__version__},
        "cold_load_s": cold["model_load_s"],
        "cold_load_and_first_rollout_s": cold["load_and_first_rollout_s"],
        "warm_load_s": float(np.median([w["model_load_s"] for w in warm])),
        "warm_load_and_first_rollout_s": float(np.median([w["load_and_first_rollout_s"] for w in warm])),
        "warm_process_s": float(np.median([w["process_s"] for w in warm])),
        "new_configuration_s": new_configuration,
        "animate_mp4_5s_run_s": movie,
        "compile_cpu_s": compiles,
        "rollout_10s_1kHz": rollouts,
        "commands": commands,
        "targets": {"warm_load_s": 1.0, "rollout_s": 0.020, "cold_load_and_first_rollout_s": 10.0,
                    "new_configuration_s": 3.0, "animate_mp4_5s_run_s": 20.0},
    }


def _cpu_model() -> str:
    """The CPU's model name as the kernel reports it (Linux), else the processor's architecture."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()
