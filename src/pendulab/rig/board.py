"""The digital twin as a board: an experiment's plant behind its sensors and drive, one sample at a time.

:class:`Board` is what ``pendulab rig emulate`` serves. At sample ``k`` it applies the command that answered
measurement ``k − 1`` (a board applies a command at its next sample interrupt: the rig's one sample of
delay; ``[actuator] delay_samples = d`` adds ``d − 1`` more), through the link (a lost or missing command:
held or zeroed, the watchdog), saturation, PWM, dead zone and current limit. It then reads the encoders
(quantizer, missed counts, noise, measurement delay) as counts and integrates the plant over the period
(RK4, ``[simulation] substeps``). The blocks run their kernels as Python, as the reference loop does
(:mod:`pendulab.sim.interpreted`).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from pendulab.errors import ConfigError
from pendulab.rig.protocol import (
    FAULTS,
    NONE,
    Command,
    Decoder,
    Fault,
    Hello,
    Measurement,
    Parameters,
    Sequence,
    Stop,
    Taken,
    Telemetry,
    crc16,
    encode,
    parameter_bytes,
)
from pendulab.sim.integrators import adaptive_interval, rk_step
from pendulab.sim.interpreted import Hooks
from pendulab.sim.loop import prepare

WATCHDOG = next(code for code, name in FAULTS.items() if name == "watchdog")


class Board:
    """An experiment's plant and its rig-side blocks, advanced one sample per :meth:`sample` call."""

    def __init__(self, setup, seed: int = 0):
        plant = setup.sim_plant
        if not hasattr(plant, "compiled"):
            raise ConfigError(f"{plant.name} is a linear model: a board drives the nonlinear plant")
        loop = prepare(plant, **setup.loop)
        if loop.FR.size:
            raise ConfigError(f"{setup.name}: the board integrates the plant without a [friction] table")
        self.loop, self.plant, self.dt = loop, plant, loop.dt
        facts = loop.facts()
        if "encoder_resolution" not in facts:
            raise ConfigError(f"{setup.name}: a board reads encoders; give [sensors] encoder_ppr")
        self.q = facts["encoder_resolution"]
        if np.any(self.q <= 0):
            raise ConfigError(f"{setup.name}: every measured channel must be an encoder angle for the board to send counts")
        self.counts_per_rev = tuple(int(round(2 * np.pi / q)) for q in self.q)
        self.sensors = [b for b in loop.blocks if b.role == "sensor"]
        self.link = facts.get("link")  # the wire, and the delay in it, are the twin's own below; the rest drives
        self.drive = [b for b in loop.blocks if b.role == "actuator" and not {"link", "input_delay"} & set(b.facts())]
        extra = facts.get("input_delay", 1) - 1
        self.in_flight = deque([loop.L.u_ref.copy()] * extra)
        self.hooks = Hooks(plant, loop.config.ny, loop.blocks)
        self.receive = self.hooks.function(self.link.receive) if self.link is not None else None  # the twin's link
        self.z = {b.key: self.hooks.start(b) for b in loop.blocks}
        self.s = self.hooks.signals(plant, loop.L, loop.dt, seed, loop.records(1))  # records: the latest sample
        self.s.u = loop.L.u_ref.copy()
        self.x = np.asarray(setup.x0, float).copy()
        self.held = self.applied = loop.L.u_ref.copy()
        self.h_try = loop.dt / 4.0  # the adaptive integrator's first step
        plant.rhs(self.x, self.held)  # load the compiled model before the first sample's deadline
        self.fault = False
        self.k = 0

    def hello(self, seq: int = 0, controller=None) -> Hello:
        """The board's HELLO; with the ``controller`` it runs (a :class:`pendulab.export.CLibrary`), its code's
        id and parameters."""
        bridge = self.loop.facts().get("bridge")
        supply = bridge.params.supply if bridge is not None else 24.0
        code = (0, 0, 0) if controller is None else (controller.real_bytes, controller.code_id,
                                                     controller.parameter_count)
        return Hello(int(round(1 / self.dt)), self.counts_per_rev, "voltage", float(supply), seq, *code)

    def sample(self, command: float | None, timestamp_us: int, echo: int = NONE) -> tuple[Measurement, np.ndarray, bool]:
        """Read the encoders at sample k and apply ``command`` (None: none arrived; ``echo``: the measurement it
        answered) over period k, which :meth:`advance` then integrates (a board sends its measurement before
        anything else). Returns the measurement, the voltage applied over the period and whether the watchdog
        tripped now."""
        s, k = self.s, self.k
        s.k, s.x = k, self.x
        arrived = command is not None
        s.u = np.array([command], float) if arrived else self.held.copy()
        was, taken = self.fault, arrived
        if self.link is not None:
            lost = self.receive(self.link.params, self.z[self.link.key].Z, s.seed, k, 0, s.u, s.rec["LINK"],
                                arrived)  # every sample: the twin's link may lose the command
            taken = arrived and not lost
            self.fault = bool(self.z[self.link.key].Z[2] > 0)
        if arrived:
            self.held = np.array([command], float)
        u = self._drive()
        counts = self._counts()
        self.k += 1
        flags = (1 << (WATCHDOG - 1)) if self.fault else 0
        accepted = echo & 0xFFFF if taken else NONE
        return Measurement(timestamp_us & 0xFFFFFFFF, counts, flags, k & 0xFFFF, accepted), u, self.fault and not was

    def sample_on_board(self, controller, timestamp_us: int) -> tuple[Telemetry, np.ndarray]:
        """Sample k of a board that runs ``controller`` itself (a :class:`pendulab.export.CLibrary`: the
        exported C): the encoders, its step on their counts, its output through the drive (no link: nothing
        crosses one). Returns the TELEMETRY and the voltage applied over the period."""
        s, k = self.s, self.k
        s.k, s.x = k, self.x
        counts = self._counts()
        out = controller.step(controller.measurement_from_counts(counts))
        s.u = out.copy()
        u = self._drive()
        self.k += 1
        return Telemetry(timestamp_us & 0xFFFFFFFF, counts, tuple(float(v) for v in out),
                         tuple(float(v) for v in controller.estimate()), 0, k & 0xFFFF), u

    def _drive(self) -> np.ndarray:
        """``s.u`` through the input delay and the drive's blocks: the voltage applied over the period."""
        s = self.s
        if self.in_flight:
            self.in_flight.append(s.u.copy())
            s.u = self.in_flight.popleft()
        for b in self.drive:
            self.hooks.run(b, "command", self.z[b.key], s)
        self.applied = s.u.copy()
        return self.applied

    def _counts(self) -> tuple[int, ...]:
        """The encoders at sample ``s.k``: the sensors' chain on the state, in counts."""
        s = self.s
        s.y = self.loop.L.Cm @ self.x
        for b in self.sensors:
            self.hooks.run(b, "sample", self.z[b.key], s)
        return tuple(int(c) for c in np.round(s.y / self.q))

    def advance(self) -> None:
        """The plant over the period of the latest sample, under the input applied then (the experiment's
        integrator, the reference loop's NumPy steps)."""
        loop, u = self.loop, self.applied
        if loop.substeps == 0:
            self.x, self.h_try = adaptive_interval(lambda x: self.plant.rhs(x, u), self.x, self.dt, self.h_try,
                                                   *loop.tol, loop.config.tableau)
            return
        h = self.dt / loop.substeps
        for sub in range(loop.substeps):
            self.x = rk_step(lambda tau, x: self.plant.rhs(x, u), self.x, h, loop.config.tableau, sub * h)


class Pty:
    """The board's end of a pseudo-terminal in raw mode; the host opens :attr:`device` like a serial port."""

    def __init__(self):
        import os  # deferred: the emulator only
        import tty  # deferred: the emulator only

        self.fd, slave = os.openpty()
        tty.setraw(slave)
        self.device = os.ttyname(slave)
        self._slave = slave

    def read(self, timeout: float) -> bytes:
        import os  # deferred: the emulator only
        import select  # deferred: the emulator only

        ready, _, _ = select.select([self.fd], [], [], max(timeout, 0.0))
        return os.read(self.fd, 4096) if ready else b""

    def write(self, data: bytes) -> None:
        import os  # deferred: the emulator only

        os.write(self.fd, data)

    def close(self) -> None:
        import os  # deferred: the emulator only

        for fd in (self.fd, self._slave):
            os.close(fd)


class Tcp:
    """The board's end of a local TCP socket: it listens on ``host:port`` and serves one host."""

    def __init__(self, address: str):
        import socket  # deferred: the emulator only

        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise ConfigError(f"--tcp {address!r}: must be HOST:PORT, e.g. 127.0.0.1:5555")
        self.server = socket.create_server((host, int(port)))
        self.device = f"socket://{host}:{self.server.getsockname()[1]}"
        self.conn = None

    def read(self, timeout: float) -> bytes:
        import select  # deferred: the emulator only

        if self.conn is None:
            ready, _, _ = select.select([self.server], [], [], max(timeout, 0.0))
            if ready:
                import socket  # deferred: the emulator only

                self.conn, _ = self.server.accept()
                self.conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # a frame goes out when written
            return b""
        ready, _, _ = select.select([self.conn], [], [], max(timeout, 0.0))
        if not ready:
            return b""
        data = self.conn.recv(4096)
        if not data:  # the host closed: wait for the next one
            self.conn.close()
            self.conn = None
        return data

    def write(self, data: bytes) -> None:
        if self.conn is not None:
            try:
                self.conn.sendall(data)
            except OSError:
                self.conn = None

    def close(self) -> None:
        for s in (self.conn, self.server):
            if s is not None:
                s.close()


class SimulatedClock:
    """Time that passes only when someone waits: ``perf_counter()`` and ``sleep(s)`` as the ``time`` module's,
    for a host loop tested without real time (:class:`SimulatedPort`)."""

    def __init__(self):
        self.now = 0.0
        self.waiting: list = []  # ports whose board runs while the clock advances

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.advance(self.now + max(seconds, 0.0))

    def advance(self, until: float) -> None:
        """Move to ``until``, letting each board sample whenever one of its instants passes."""
        for port in self.waiting:
            port.run_until(until)
        self.now = max(self.now, until)


class SimulatedPort:
    """A :class:`Board` behind a serial port's interface, on a :class:`SimulatedClock`: deterministic real time.

    The board announces HELLO until the host answers, then samples at exactly ``k dt`` of simulated time:
    each sample applies the latest command that arrived before it (the one that answered the measurement
    before: the rig's one sample of delay), sends its MEASUREMENT at once, and a FAULT when its watchdog
    trips. The host's computing takes no simulated time, so it meets every deadline unless it stops
    answering; ``lose_after = k``: the board goes silent after k measurements (a link lost exactly there).
    ``tamper(message)``: what the board sends instead of each message (a message, a list of them, raw
    bytes, or None: nothing), a misbehaving board for the host's tests.
    ``read`` waits as pyserial's does: up to ``timeout`` of simulated time for a first byte."""

    def __init__(self, board: Board, clock: SimulatedClock, lose_after: int | None = None, tamper=None,
                 controller=None):
        self.board, self.clock, self.lose_after, self.tamper = board, clock, lose_after, tamper
        self.controller = controller  # the exported C the board runs itself (TELEMETRY, no commands), or None
        self.timeout, self.started, self.stopped = 0.0, None, False
        self.inbox, self.command, self.decoder = bytearray(), None, Decoder()
        self.announced = -1.0
        self.hellos, self.faults, self.taken = Sequence(), Sequence(), Sequence()
        self.received: list = []  # every message the host sent, in order
        self.applied: list = []  # the input the board applied over each sample's period
        clock.waiting.append(self)

    def _send(self, message) -> None:
        out = message if self.tamper is None else self.tamper(message)
        for m in out if isinstance(out, list) else [out]:
            self.inbox += m if isinstance(m, (bytes, bytearray)) else b"" if m is None else encode(m)

    def _due(self) -> float:
        """When the board next writes: a HELLO (every 0.1 s until answered), a sample, or never."""
        if self.stopped:
            return float("inf")
        if self.started is None:
            return self.announced + 0.1
        if self.lose_after is not None and self.board.k >= self.lose_after:
            return float("inf")
        return self.started + self.board.k * self.board.dt

    def run_until(self, until: float) -> None:
        """Everything the board does up to simulated time ``until``."""
        while (due := self._due()) <= until:
            if self.started is None:
                self._send(self.board.hello(self.hellos.next(), self.controller))
                self.announced = due
                continue
            value, echo = (None, NONE) if self.command is None else (self.command.value, self.command.echo)
            stamp = int(round((due - self.started) * 1e6))
            if self.controller is not None:
                m, u = self.board.sample_on_board(self.controller, stamp)
                tripped = False
            else:
                m, u, tripped = self.board.sample(value, stamp, echo)
            self.applied.append(u)
            self.command = None
            self._send(m)
            if tripped:
                self._send(Fault(WATCHDOG, self.faults.next()))
            self.board.advance()

    @property
    def in_waiting(self) -> int:
        self.run_until(self.clock.now)
        return len(self.inbox)

    def read(self, size: int = 1) -> bytes:
        if not self.in_waiting and self.timeout:
            self.clock.advance(min(self._due(), self.clock.now + self.timeout))
        data = bytes(self.inbox[:size])
        del self.inbox[:size]
        return data

    def write(self, data: bytes) -> int:
        self.run_until(self.clock.now)
        for m in self.decoder.feed(data):
            self.received.append(m)
            if isinstance(m, Hello) and self.started is None:
                self.started = self.clock.now  # sample 0 is now
                if self.controller is not None:
                    self.controller.restart()  # a new run, with the parameters the host set
            elif isinstance(m, Parameters):
                self._send(self._take(m))
            elif isinstance(m, Command):
                self.command = m
            elif isinstance(m, Stop):
                self.stopped = True
        return len(data)

    def _take(self, m: Parameters) -> Taken:
        """PARAMETERS as the board runtime takes them (pl_board.c): whole, between runs, in its reals' width."""
        c, taken = self.controller, 0
        if c is not None and self.started is None and m.real_bytes == c.real_bytes and \
                0 <= m.offset and m.offset + len(m.values) <= c.parameter_count:
            c.set_parameters(m.values, m.offset)
            taken = len(m.values)
        held = () if c is None else tuple(c.parameters)
        return Taken(m.offset, taken, crc16(parameter_bytes(held, c.real_bytes if c else 4)), self.taken.next())

    def reset_input_buffer(self) -> None:
        self.inbox.clear()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.clock.waiting.remove(self)


def serve(board: Board, link, stopped, say=lambda text: None) -> dict:
    """Run ``board`` in real time at its rate behind ``link`` (:class:`Pty` or :class:`Tcp`) until the host sends
    STOP or ``stopped()``: HELLO every 0.1 s until the host answers with its HELLO, then a MEASUREMENT per
    sample, the commands that answer them, a FAULT when the watchdog trips. Sample k is at ``k dt`` of wall
    time after the host's HELLO, whatever happens: an emulator that falls behind catches up (its late
    samples counted, the plant never waits for the host), and a command that comes after its sample is
    applied at the next one, or not at all. Returns counts of what happened, with the rate achieved."""
    import gc  # deferred: the emulator only
    import time  # deferred: the emulator only

    decoder, hellos, faults = Decoder(), Sequence(), Sequence()
    say(f"announcing at {int(round(1 / board.dt))} Hz; waiting for a host")  # (the first message loads the printer)
    started = None
    while started is None and not stopped():  # announce until the host says HELLO
        link.write(encode(board.hello(hellos.next())))
        deadline = time.perf_counter() + 0.1
        while started is None and time.perf_counter() < deadline and not stopped():
            for m in decoder.feed(link.read(deadline - time.perf_counter())):
                if isinstance(m, Hello):
                    started = time.perf_counter()
                elif isinstance(m, Stop):
                    return {"samples": 0, "commands": 0, "stopped_by": "host"}
    say("host connected")
    dt, command, answered, trips, late, stale, lost = board.dt, None, 0, 0, 0, 0, 0
    host_stop, stop_by = False, "signal"
    gc.collect()
    gc.disable()  # no collector pause inside the real-time loop
    started = first = time.perf_counter()  # the first sample is now: nothing slow (printing, collecting) before it
    try:
        while not stopped() and not host_stop:
            k = board.k
            t_k = started + k * dt
            for msg in decoder.feed(link.read(0.0)):  # whatever arrived while the last sample was computed
                if isinstance(msg, Command):
                    command, answered, stale = msg, answered + 1, stale + (msg.echo != ((k - 1) & 0xFFFF))
                host_stop = host_stop or isinstance(msg, Stop)
            late += time.perf_counter() - t_k > dt  # the emulator fell behind: it catches up, the plant did not wait
            lost += command is None and k > 0  # the answer to the last measurement did not come in time
            value, echo = (None, NONE) if command is None else (command.value, command.echo)
            m, _, tripped = board.sample(value, int(round((t_k - first) * 1e6)), echo)  # stamped at its instant
            link.write(encode(m))
            if tripped:
                trips += 1
                link.write(encode(Fault(WATCHDOG, faults.next())))
                say(f"watchdog: no command for {board.link.params.watchdog} samples at sample {k}; 0 V, fault latched")
            board.advance()
            command = None
            end = t_k + dt
            while not host_stop and (now := time.perf_counter()) < end:  # the latest command before the next sample
                for msg in decoder.feed(link.read(end - now)):
                    if isinstance(msg, Command):
                        command, answered, stale = msg, answered + 1, stale + (msg.echo != (k & 0xFFFF))
                    host_stop = host_stop or isinstance(msg, Stop)
    finally:
        gc.enable()
    if host_stop:
        stop_by = "host"
    elapsed = time.perf_counter() - first
    return {"samples": board.k, "achieved_rate_hz": board.k / elapsed if elapsed > 0 else 0.0,
            "commands": answered, "stale_commands": stale, "lost_commands": lost, "watchdog_trips": trips,
            "late_samples": late,
            "stopped_by": stop_by, "rejected": dict(decoder.rejected)}
