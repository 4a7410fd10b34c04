"""Hardware in the loop: the board's firmware against the experiment's simulated plant, in lock step.

The plant, its sensors and its drive are the compiled loop of ``pendulab simulate EXP --controller-from``
(:func:`pendulab.export.sil.in_the_loop`); where that loop calls the exported controller, it sends the
board the sample's encoder counts (SENSE) and waits for the board's TELEMETRY: the voltage it applied and
its estimate. The plant advances one period only when the board has answered it, so the run does not
depend on how fast this computer or an emulated CPU is; with the same C build and C library (the posix
board) it is the simulation's to the last bit. Before the run the board gets the experiment's parameters
(:func:`pendulab.rig.host.send_parameters`): a firmware exported from another experiment runs this one's
gains and limits, if the rest of its code is this experiment's.
"""

from __future__ import annotations

import ctypes
import os
import re
import select
import shutil
import subprocess
import time
from collections import deque
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError, PendulabError
from pendulab.experiment import run_setup
from pendulab.export import export_c, firmware
from pendulab.export.sil import in_the_loop, read_export
from pendulab.rig.host import check_hello, send_parameters
from pendulab.rig.protocol import FAULTS, Decoder, Hello, Report, Sense, Stop, Telemetry, encode
from pendulab.sim.blocks.foreign import ForeignController

ANSWER_WITHIN = 5.0  # s the firmware may take to answer a sample (an emulated CPU is slow) or to say HELLO
_STEP = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
_PAIR = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


class HilError(PendulabError):
    """The board stopped answering, answered another sample or latched a fault."""


class Lockstep:
    """The link to a running firmware: one sample per :meth:`sample`, its telemetry kept in order."""

    def __init__(self, fd: int, ny: int, nu: int, nx: int, where: str):
        self.fd, self.ny, self.nu, self.nx, self.where = fd, ny, nu, nx, where
        self.decoder, self.inbox, self.other = Decoder(), deque(), []
        self.k, self.telemetry, self.reply_s, self.received_s = 0, [], [], []
        self.started = time.perf_counter()
        self.failure: BaseException | None = None  # what stopped the exchange (raised after the loop)
        self.outputs, self.estimate = np.zeros(nu, np.float32), np.zeros(nx, np.float32)
        self.report: Report | None = None  # the board's account of the run, after STOP
        self.parameters: dict = {}  # what the host sent the board before the run (pendulab.rig.host.send_parameters)

    def receive(self, kind, within: float = ANSWER_WITHIN):
        """The next message of type ``kind`` (messages of other types are kept in ``other``), waiting at most
        ``within`` s for it."""
        end = time.monotonic() + within
        while True:
            while self.inbox:
                m = self.inbox.popleft()
                if isinstance(m, kind):
                    return m
                self.other.append(m)
            left = end - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                refused = "; ".join(f"{n} × {why}" for why, n in self.decoder.rejected.items())
                raise HilError(f"{self.where}: no {kind.__name__.upper()} within {within:g} s"
                               + (f" after sample {self.k - 1}" if self.k else "")
                               + (f" (frames refused: {refused}; a firmware of another pendulab? export it again)"
                                  if refused else ""))
            self.inbox.extend(self.decoder.feed(os.read(self.fd, 4096)))

    def sample(self, counts) -> None:
        """Send sample k's counts; keep the board's applied voltage and estimate."""
        counts = tuple(int(c) for c in counts)
        sent = time.perf_counter()
        os.write(self.fd, encode(Sense(counts, self.k & 0xFFFF)))
        t = self.receive(Telemetry)
        now = time.perf_counter()
        self.reply_s.append(now - sent)
        self.received_s.append(now - self.started)
        if t.seq != self.k & 0xFFFF or tuple(t.counts) != counts:
            raise HilError(f"{self.where}: TELEMETRY {t.seq} with counts {list(t.counts)} answered sample {self.k} "
                           f"of counts {list(counts)}")
        if t.faults:
            names = [FAULTS.get(b + 1, f"fault {b + 1}") for b in range(8) if t.faults >> b & 1]
            raise HilError(f"{self.where}: the board reports {', '.join(names)} at sample {self.k}")
        if (len(t.outputs), len(t.estimate)) != (self.nu, self.nx):
            raise HilError(f"{self.where}: TELEMETRY with {len(t.outputs)} inputs and {len(t.estimate)} estimated "
                           f"states, the controller has {self.nu} and {self.nx}: a firmware in I/O mode, or of "
                           "another experiment?")
        self.outputs[:], self.estimate[:] = t.outputs, t.estimate
        self.telemetry.append(t)
        self.k += 1

    def controller(self, meta: dict, **loop) -> ForeignController:
        """The board as the loop's exported controller: callbacks in place of the library's functions."""
        ny, nu, nx = self.ny, self.nu, self.nx

        def guarded(f):
            def call(*args):
                if self.failure is not None:
                    return
                try:
                    f(*args)
                except BaseException as e:  # noqa: BLE001 - raised after the loop; a callback cannot raise
                    self.failure = e
            return call

        def from_counts(counts, y):
            c = np.ctypeslib.as_array((ctypes.c_long * ny).from_address(counts))
            self.sample(c)
            np.ctypeslib.as_array((ctypes.c_float * ny).from_address(y))[:] = 0.0  # the board converts them

        def step(c, y, u):
            np.ctypeslib.as_array((ctypes.c_float * nu).from_address(u))[:] = self.outputs

        def estimate(c, xhat):
            np.ctypeslib.as_array((ctypes.c_float * nx).from_address(xhat))[:] = self.estimate

        self._callbacks = (_STEP(guarded(step)), _PAIR(guarded(estimate)), _PAIR(guarded(from_counts)))
        return ForeignController(self._callbacks[0], self._callbacks[1], np.zeros(1), ny, nu, nx, True,
                                 meta["dt"], self.where, **loop, from_counts=self._callbacks[2],
                                 resolution=np.array(meta["resolution"]))


ICOUNT_SHIFT = 6  # QEMU runs 2^6 ns of virtual time per instruction: the board's clock counts instructions
LAUNCH = {  # board -> the command that runs its build, and the pattern of the terminal's path in its output
    "posix": (lambda build: [str(build / "firmware")], r"^(/\S+)$"),
    "qemu-mps2-an386": (lambda build: ["qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
                                       "-serial", "pty", "-icount", f"shift={ICOUNT_SHIFT}", "-kernel",
                                       str(build / "firmware.elf")], r"char device redirected to (/dev/\S+)"),
}


def start(folder: Path) -> tuple[subprocess.Popen, str]:
    """Build (``make``) and start the firmware in ``folder``; returns the process and its terminal's path."""
    fw = firmware.read(folder)
    if fw["board"] not in LAUNCH:
        raise ConfigError(f"--firmware {folder}: board {fw['board']!r} does not run on this computer; boards that "
                          f"do: {', '.join(LAUNCH)}")
    command, pattern = LAUNCH[fw["board"]]
    needed = ("make", firmware.BUILDS[fw["board"]][0], *(["qemu-system-arm"] if fw["board"].startswith("qemu") else []))
    tools = [t for t in needed if not shutil.which(t)]
    if tools:
        raise ConfigError(f"--firmware {folder}: {tools[0]} is not installed (Debian: apt-get install "
                          f"{firmware.PACKAGES.get(tools[0], tools[0])})")
    make = subprocess.run(["make", "-s", "-C", str(folder)], capture_output=True, text=True)
    if make.returncode != 0:
        first = next((ln for ln in make.stderr.splitlines() if "error" in ln), make.stderr.strip()[:200])
        raise ConfigError(f"--firmware {folder}: `make -C {folder}` failed: {first}")
    proc = subprocess.Popen(command(Path(folder) / "build"), stdout=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    path = ""
    while select.select([proc.stdout], [], [], ANSWER_WITHIN)[0]:
        line = proc.stdout.readline()
        found = re.search(pattern, line.strip())
        if found or not line:
            path = found.group(1) if found else ""
            break
    if not path:
        proc.kill()
        said = proc.communicate()[1].strip().splitlines()
        raise HilError(f"--firmware {folder}: the firmware did not say its terminal within {ANSWER_WITHIN:g} s"
                       + (f" ({said[-1]})" if said else ""))
    return proc, path


def run(setup, folder, duration: float | None = None):
    """Run ``setup`` with the firmware in ``folder`` as its controller, in lock step, for ``duration`` s
    (default: the experiment's). Returns ``(run, lockstep)``: the experiment's run (its result and
    ``[expect]`` checks) and the exchange (telemetry, reply times)."""
    import tty  # deferred: POSIX terminals only

    folder = Path(folder)
    fw = firmware.read(folder)
    if fw["mode"] != "on-board":
        raise ConfigError(f"--firmware {folder}: mode {fw['mode']!r}; hardware in the loop runs the controller on "
                          "the board (export it with --mode on-board)")
    _, _, meta = read_export(folder)
    setup = setup.lasting(duration)
    code = export_c(setup)  # what the board must run; its parameters are sent before the run
    proc, path = start(folder)
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    try:
        tty.setraw(fd)
        link = Lockstep(fd, meta["ny"], meta["nu"], meta["nx"], f"--firmware {folder}")
        hello = link.receive(Hello)
        check_hello(hello, setup, int(round(1 / setup.loop["dt"])), meta["ny"], f"--firmware {folder}")
        link.parameters = send_parameters(hello, code, lambda b: os.write(fd, b), link.receive, f"--firmware {folder}")
        os.write(fd, encode(Hello(hello.rate_hz, hello.counts_per_rev, hello.input_kind, hello.supply_voltage)))
        outcome = run_setup(in_the_loop(setup, lambda **loop: link.controller(meta, **loop), f"firmware {fw['board']}"))
        if link.failure is not None:
            raise link.failure
        os.write(fd, encode(Stop()))
        link.report = link.receive(Report)
    finally:
        os.close(fd)
        proc.terminate()
        proc.wait(timeout=5)
    return outcome, link


def rows_of(outcome, link: Lockstep) -> list[dict]:
    """The run as ``rig_log.csv`` rows (:func:`pendulab.rig.host.write_log`): the board's counts, estimate and
    output, and the input the plant received (after the drive's blocks)."""
    r = outcome.result
    out = []
    for k, t in enumerate(link.telemetry):
        out.append({"k": k, "board_t": t.timestamp_us * 1e-6, "received": link.received_s[k], "counts": t.counts,
                    "faults": t.faults, "y": r.y[k], "xhat": np.asarray(t.estimate, float),
                    "command": np.array(t.outputs, float), "applied": r.u[k], "compute": np.nan,
                    "latency": link.reply_s[k],
                    "deadline_miss": False, "lost": False, "command_lost": False, "late": False})
    return out


def summary(setup, outcome, link: Lockstep, folder) -> dict:
    """``summary.json``: ``pendulab rig run``'s keys (a lock-step run meets every deadline and loses nothing),
    the experiment's checks, and the board's cost: cycles per step, stack, code and static RAM."""
    board = firmware.read(folder)["board"]
    final = next((c for c in outcome.checks if c.name.startswith("final |position deviation|")), None)
    r = outcome.result
    deviation = float(np.abs(r.deviation()[-1, :len(r.output_names)]).max())  # as simulate's check computes it
    reply = np.asarray(link.reply_s) * 1e6
    stats = {"median": float(np.median(reply)), "p99": float(np.percentile(reply, 99)), "max": float(reply.max())} \
        if reply.size else {}
    wall = link.received_s[-1] - link.received_s[0] if len(link.received_s) > 1 else 0.0
    return {
        "experiment": setup.name, "board": board, "lockstep": True, "samples": len(link.telemetry),
        "rate_hz": int(round(1 / setup.loop["dt"])),
        "achieved_rate_hz": float((len(link.received_s) - 1) / wall) if wall > 0 else 0.0,
        "late_samples": 0, "worst_gap_s": 0.0, "on_time": 1.0, "on_time_limit": 1.0, "deadline_misses": 0,
        "dropped_measurements": 0, "lost_commands": 0, "faults": {}, "watchdog_trips": 0,
        "final_deviation": deviation, "final_deviation_limit": final.limit if final else float("nan"),
        "success": outcome.passed, "ended": "completed",
        "checks": [{"name": c.name, "value": c.value, "limit": c.limit, "passed": c.passed} for c in outcome.checks],
        "compute_us": {}, "reply_us": stats, "jitter_us": {},
        "rejected_frames": dict(link.decoder.rejected), "other_messages": len(link.other),
        "firmware": {"board": board, **_cost(link.report, board), **firmware.memory(folder)},
        "parameters": link.parameters,
    }


def _cost(report: Report | None, board: str) -> dict:
    """The sample handler's cost from the board's REPORT: cycles of its counter per step and, under QEMU, the
    instructions (its clock counts virtual time, 2^ICOUNT_SHIFT ns per instruction); its stack."""
    if report is None or not report.clock_hz:
        return {}
    out = {"clock_hz": report.clock_hz, "cycles_per_step": {"max": report.cycles_max, "mean": report.cycles_mean},
           "stack_bytes": report.stack_bytes or None, "rejected_frames": report.rejected}
    if board.startswith("qemu"):
        per = 1e9 / report.clock_hz / 2 ** ICOUNT_SHIFT
        out["instructions_per_step"] = {"max": round(report.cycles_max * per), "mean": round(report.cycles_mean * per)}
    return out
