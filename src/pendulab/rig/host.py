"""The host's side of the rig: the experiment's observer, supervisor and controller on each measurement.

:class:`HostLoop` decides; ``step(y) -> command``. It runs the compiled loop's own decision code: the
generated ``host_step`` (:func:`pendulab.sim.assemble.host_source`) emits the lines the simulation's
``run`` executes between measuring and actuating, on the same block kernels, so a decision on the rig
is, to the bit, the one the compiled simulation makes from the same measurement
(``tests/test_rig.py``). The observer is driven by the input the host knows the plant receives: its own
command ``max(delay_samples, 1)`` samples ago (a board applies a command at its next sample), clipped
to the experiment's limits.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np

from pendulab.errors import ConfigError
from pendulab.export.controller import export_c
from pendulab.sim.loop import prepare



def _fresh(state):
    """A copy of a block's initial state (an array, or a NamedTuple of arrays)."""
    return type(state)(*(a.copy() for a in state)) if isinstance(state, tuple) else state.copy()


class HostLoop:
    """An experiment's board-side blocks, compiled, stepped one measurement at a time (the experiment's units)."""

    def __init__(self, setup, duration: float | None = None):
        """``setup``: a built experiment (:func:`pendulab.experiment.build`); ``duration``: how long it will run
        (s; default: the experiment's), for the feed-forward table the controller reads."""
        given = setup.lasting(duration).loop
        loop = prepare(setup.plant, **given)
        blocks = tuple(b for b in loop.blocks if b.placement == "board")  # the controller's own (the rig's delay
        # and bridge, which its observer's input goes through, are applied below)
        if not any(b.role == "observer" for b in blocks):
            raise ConfigError(f"{setup.name}: the rig measures the angles only; the host needs an [observer]")
        if not loop.L.feedback_estimate:
            raise ConfigError(f"{setup.name}: observer.feedback = 'state' needs the plant's true state, which a host "
                              "does not have")
        oracle = [b.key for b in blocks if b.reads_plant]
        if oracle:
            raise ConfigError(f"{setup.name}: the {oracle[0]} block reads the plant's true state (observer "
                              "model_at = 'plant' or continuous = true), which a host does not have")
        config = dataclasses.replace(loop.config, blocks=blocks, host=True, friction=False, nxp=loop.plant.nx,
                                     decimated=False, injected={g: f for b in blocks for g, f in b.functions.items()})
        decision = dataclasses.replace(loop, config=config)
        self.module = decision.module
        facts = loop.facts()
        self.delay = facts.get("input_delay", 1)
        self.bridge = facts.get("bridge")  # the board's PWM: the host knows the voltage it makes of a command
        self.loop, self.blocks = loop, blocks
        self.p = np.asarray(setup.plant.p, float) if hasattr(setup.plant, "p") else np.zeros(0)
        self.records = decision.records(1)
        nx, nu, nq = loop.L.x_ref.size, loop.L.u_ref.size, loop.notes["nq"]
        self.signals = [np.zeros(nx), np.zeros(nx), np.zeros(nx), np.zeros(nx), np.zeros(nu), np.zeros(nq),
                        np.zeros(nq), np.zeros(nu)]  # x (never read: feedback is the estimate), e, xh, d, v, w, gh,
        # and the command to send
        self.reset()

    def reset(self) -> None:
        """Back to sample 0: the blocks' initial states, the operating-point input in flight."""
        states = []
        for b in self.blocks:
            states += [b.params, _fresh(b.state)] + ([b.continuous.copy()] if b.continuous.size else [])
        self._blocks_and_signals = (*states, *self.records.values(), *self.signals)  # host_step's last arguments
        self.in_flight = deque([self.loop.L.u_ref.copy()] * self.delay)
        self.applied = self.loop.L.u_ref.copy()
        self.k = 0

    @property
    def estimate(self) -> np.ndarray:
        """The state estimate of the latest sample (absolute)."""
        return self.signals[2].copy()

    def step(self, y) -> np.ndarray:
        """The command for measurement ``y`` (the measured outputs, SI units), and the loop's state advanced."""
        L = self.loop.L
        if self.k >= L.u_ff.shape[0]:
            raise ConfigError(f"sample {self.k}: past the {L.u_ff.shape[0] - 1} periods this HostLoop was made for "
                              "(HostLoop(setup, duration))")
        y = np.array(y, float).reshape(-1)
        if y.shape != L.y_eq.shape:
            raise ConfigError(f"measurement = {y.tolist()}: needs {L.y_eq.size} values")
        self.applied = self.in_flight.popleft()  # the input the plant receives over the coming period
        if self.bridge is not None:
            self.applied = self.bridge.applied(self.applied)
        self.module.host_step(self.k, y, self.applied, self.loop.dt, max(self.loop.substeps, 1), L, self.loop.K,
                              self.loop.pc, self.p, *self._blocks_and_signals)
        command = self.signals[7].copy()
        self.in_flight.append(command)
        self.k += 1
        return command


LOST_AFTER = 0.25  # s without a measurement before the host calls the link lost
ON_TIME = 0.99  # fraction of samples answered before their deadline a run needs (default of [expect] on_time_above)
FIRST_WITHIN = 5.0  # s the first measurement may take after the HELLOs (a board starting up)


class _Interrupted(Exception):
    """Ctrl-C while the host waited for the board, before any sample."""


class RigError(ConfigError):
    """The run ended on the rig's side (a fault, a lost link); the log up to there is complete."""


def open_port(port: str, baud: int):
    """A pyserial port: a device path (``/dev/ttyUSB0``, the emulator's ``/dev/pts/N``) or ``socket://HOST:PORT``
    (``tcp://`` accepted)."""
    import serial  # deferred: the host loop only

    url = "socket://" + port[len("tcp://"):] if port.startswith("tcp://") else port
    device = "://" not in url
    if device:
        _check_terminal(port)
    try:  # a device is locked for this host alone (a second host on the same port is refused)
        return serial.serial_for_url(url, baudrate=baud, timeout=0, **({"exclusive": True} if device else {}))
    except (serial.SerialException, ValueError, OSError) as e:
        if device and "exclusively lock" in str(e):
            raise ConfigError(f"--port {port!r}: another program has it open (a second `pendulab rig run`?); "
                              "one host per board") from None
        raise ConfigError(f"--port {port!r}: cannot open it ({e})") from None


def _check_terminal(port: str) -> None:
    """Refuse a path that is not a terminal device (a file, /dev/null) before pyserial fails on it obscurely."""
    import os  # deferred: the host loop only

    if not os.path.exists(port):
        raise ConfigError(f"--port {port!r}: no such device (a serial port such as /dev/ttyUSB0, the emulator's "
                          "/dev/pts/N, or socket://HOST:PORT)")
    try:
        fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as e:
        raise ConfigError(f"--port {port!r}: cannot open it ({e.strerror})") from None
    try:
        if not os.isatty(fd):
            raise ConfigError(f"--port {port!r}: not a serial port (a terminal device such as /dev/ttyUSB0 or the "
                              "emulator's /dev/pts/N)")
    finally:
        os.close(fd)


def check_hello(hello, setup, rate: int, channels: int, where: str) -> None:
    """Refuse a board whose HELLO does not fit the experiment, with one line naming the field: its rate,
    channel count, counts per revolution (against ``[sensors] encoder_ppr`` × ``decoding``) and supply
    (against ``[actuator] supply_voltage``, and the input limit it must be able to give)."""
    name = setup.name
    if hello.rate_hz != rate:
        raise ConfigError(f"{where}: the board samples at {hello.rate_hz} Hz, {name} at {rate} Hz "
                          "([simulation] sample_rate must match)")
    if len(hello.counts_per_rev) != channels:
        raise ConfigError(f"{where}: the board sends {len(hello.counts_per_rev)} encoder channels, {name} measures "
                          f"{channels}")
    if any(c < 1 for c in hello.counts_per_rev):
        raise ConfigError(f"{where}: HELLO counts_per_rev = {list(hello.counts_per_rev)}: must be >= 1 on every channel")
    encoder = setup.loop.get("encoder")
    if encoder is not None and any(c != encoder.ppr * encoder.decoding for c in hello.counts_per_rev):
        raise ConfigError(f"{where}: the board counts {list(hello.counts_per_rev)} per revolution, {name} "
                          f"{encoder.ppr * encoder.decoding} ([sensors] encoder_ppr × decoding must match)")
    supply = hello.supply_voltage
    if not (np.isfinite(supply) and supply > 0):
        raise ConfigError(f"{where}: HELLO supply_voltage = {supply!r}: must be a finite number > 0 V")
    pwm = setup.loop.get("pwm")
    if pwm is not None and not np.isclose(supply, pwm[0], rtol=1e-3):
        raise ConfigError(f"{where}: the board's supply is {supply:g} V, {name} assumes {pwm[0]:g} V "
                          "([actuator] supply_voltage must match)")
    limits = setup.loop.get("u_limits")
    top = np.max(np.abs(np.asarray(limits, float))) if limits is not None else 0.0
    if top > supply * (1 + 1e-6):
        raise ConfigError(f"{where}: {name} commands up to {top:g} V, beyond the board's {supply:g} V supply "
                          "(lower [actuator] limit, or use a board with that supply)")


def send_parameters(hello, code, write, receive, where: str) -> dict:
    """Check that the board runs ``code``'s controller (a :class:`pendulab.export.CExport` of the experiment)
    but for its parameters (HELLO's code id and parameter count), and send it ``code``'s parameters, which the
    board's following runs use: the gains of a re-tuned design, without flashing it again. ``write(bytes)``
    sends; ``receive(kind)`` is the board's next message of that type. Returns ``summary.json``'s
    ``parameters``: the code id, how many were sent and the CRC-16 the board confirmed."""
    from pendulab.rig.protocol import (  # deferred: the host loop only
        MAX_BODY,
        Parameters,
        Sequence,
        Taken,
        crc16,
        encode,
        parameter_bytes,
    )

    info, name = code.info, code.info["experiment"]
    if not hello.real_bytes:
        raise ConfigError(f"{where}: the board runs no controller (its HELLO announces none): export it with "
                          "`pendulab export firmware --mode on-board`")
    if hello.real_bytes not in (4, 8):
        raise ConfigError(f"{where}: HELLO real_bytes = {hello.real_bytes}: must be 4 (float) or 8 (double)")
    if (hello.code_id, hello.parameters) != (info["code_id"], info["parameter_count"]):
        raise ConfigError(f"{where}: the board runs controller code {hello.code_id:08X} ({hello.parameters} "
                          f"parameters), {name} exports {info['code_id']:08X} ({info['parameter_count']}): they "
                          f"differ beyond their parameters (the model, the blocks, the rate); export the firmware "
                          f"from {name}")
    values, width = info["parameter_values"], hello.real_bytes
    per, seq, held = (MAX_BODY - 3) // width, Sequence(), None
    for first in range(0, len(values), per):
        chunk = tuple(values[first:first + per])
        write(encode(Parameters(first, chunk, width, seq.next())))
        taken = receive(Taken)
        if (taken.offset, taken.count) != (first, len(chunk)):
            raise ConfigError(f"{where}: the board took {taken.count} of the {len(chunk)} parameters from {first} "
                              "(a board takes them between runs only)")
        held = taken.crc
    sent = crc16(parameter_bytes(values, width))
    if values and held != sent:
        raise ConfigError(f"{where}: the board holds parameters of CRC {held:04X}, pendulab sent {sent:04X}")
    return {"code_id": f"{info['code_id']:08X}", "sent": len(values), "crc": f"{sent:04X}"}


def run(setup, port, duration: float, baud: int = 115200, stopped=lambda: False, say=lambda text: None,
        clock=None, board: bool = False):
    """Connect (HELLO checked: :func:`check_hello`), answer every measurement for ``duration`` s, send STOP.
    ``board``: the controller runs on the board (`pendulab export firmware --mode on-board`); the host only
    supervises: it sends the experiment's parameters (:func:`send_parameters`), starts the run, logs the
    board's TELEMETRY (its outputs and estimate) and stops it.
    Returns ``(rows, summary)``; ``rows`` holds every sample even when the run ends early (then ``summary``
    says why, and :class:`RigError` follows once the caller has written them). ``port``: a device path or
    URL (:func:`open_port`), or an open port; ``clock``: what gives the time and waits (default: the ``time``
    module; :class:`pendulab.rig.board.SimulatedClock` with a :class:`~pendulab.rig.board.SimulatedPort`
    runs the loop deterministically).

    No frame is trusted: a MEASUREMENT with another channel count than HELLO's, or a sequence number that
    goes back, is counted (``rejected_frames``) and dropped; a jump of the sequence is lost measurements;
    a fault flag or FAULT message stops the run naming the fault; a command the board did not take in
    time (its ``accepted`` echo) is a lost command. A board that takes a PWM duty gets V / supply."""
    import gc  # deferred: the host loop only
    import time  # deferred: the host loop only
    from collections import Counter  # deferred: the host loop only

    import serial  # deferred: the host loop only

    from pendulab.rig.protocol import (  # deferred: the host loop only
        FAULTS,
        VERSION,
        Command,
        Decoder,
        Fault,
        Hello,
        Measurement,
        Sequence,
        Stop,
        Telemetry,
        encode,
    )

    host = HostLoop(setup, duration)
    if not board:
        host.step(host.loop.L.y_eq)  # compiles (or loads) the step and runs its code paths once, before any deadline
        host.reset()
    rate = int(round(1 / host.loop.dt))
    channels = host.loop.L.Cm.shape[0]
    clock = clock or time
    ser = open_port(port, baud) if isinstance(port, str) else port
    port = port if isinstance(port, str) else type(port).__name__
    decoder, rows, ended, parameters = Decoder(), [], None, None
    sequences = {kind: Sequence() for kind in (Hello, Command, Stop)}  # the host numbers its own messages
    refused, faults = Counter(), Counter()  # frames that decode but do not fit the run; faults by name
    try:
        hello, deadline = None, clock.perf_counter() + 5.0
        while hello is None and clock.perf_counter() < deadline and not stopped():
            for m in decoder.feed(ser.read(4096) or b""):
                if isinstance(m, Hello):
                    hello = m
            clock.sleep(0.001)
        if hello is None and stopped():
            raise _Interrupted
        if hello is None:
            other = sum(n for r, n in decoder.rejected.items() if r.startswith("protocol version"))
            raise ConfigError(f"--port {port}: " + (f"the peer speaks another protocol version ({other} packets refused; "
                              f"pendulab speaks version {VERSION})" if other else "no HELLO within 5 s (is the board "
                              "or `pendulab rig emulate` running there?)"))
        check_hello(hello, setup, rate, channels, f"--port {port}")
        if board:
            def receive(kind):
                end = clock.perf_counter() + FIRST_WITHIN
                while clock.perf_counter() < end and not stopped():
                    found = [m for m in decoder.feed(ser.read(4096) or b"") if isinstance(m, kind)]
                    if found:
                        return found[0]
                    clock.sleep(0.001)
                if stopped():
                    raise _Interrupted
                raise ConfigError(f"--port {port}: no {kind.__name__.upper()} within {FIRST_WITHIN:g} s")

            parameters = send_parameters(hello, export_c(host.loop, experiment=setup.name), ser.write, receive,
                                         f"--port {port}")
            say(f"parameters: {parameters['sent']} sent to controller {parameters['code_id']}")
        supply = hello.supply_voltage
        wire = (lambda v: v) if hello.input_kind == "voltage" else (lambda v: min(max(v / supply, -1.0), 1.0))  # noqa: E731
        q = 2 * np.pi / np.asarray(hello.counts_per_rev, float)
        say(f"connected: {rate} Hz, {list(hello.counts_per_rev)} counts/rev, commands in {hello.input_kind}")
        dt, total = 1.0 / rate, int(round(duration * rate))
        gc.collect()
        gc.disable()  # no collector pause inside the real-time loop (enabled again below)
        ser.timeout = 0.002  # a read returns as soon as a byte arrives
        ser.reset_input_buffer()  # the board's announcements; it samples from our HELLO on
        ser.write(encode(Hello(rate, hello.counts_per_rev, hello.input_kind, hello.supply_voltage,
                               sequences[Hello].next())))
        t0, last_seen, expected, offset = clock.perf_counter(), clock.perf_counter(), 0, None
        y = None
        while len(rows) < total and ended is None:
            if stopped():
                ended = "interrupted"
                break
            try:
                msgs = decoder.feed(ser.read(max(ser.in_waiting, 1)))  # waits (up to the port's timeout) for a byte
            except (serial.SerialException, OSError) as e:
                ended = f"link lost: {port} closed after sample {expected - 1} ({e})"
                break
            now = clock.perf_counter()
            if not msgs and now - last_seen > (max(LOST_AFTER, 50 * dt) if y is not None else FIRST_WITHIN):
                ended = f"link lost: no measurement from {port} for {now - last_seen:.2f} s after sample {expected - 1}"
                break
            for m in msgs:
                if isinstance(m, Fault):
                    name = FAULTS.get(m.code, f"fault {m.code}")
                    faults[name] += 1
                    ended = ended or f"the board latched a fault ({m.code}: {name}) at sample {expected}"
                    continue
                if isinstance(m, Stop):
                    ended = ended or f"the board stopped the run at sample {expected}"
                    continue
                if not isinstance(m, Telemetry if board else Measurement):
                    refused[f"{type(m).__name__.upper()} during the run"] += 1
                    continue
                if len(m.counts) != channels:
                    refused[f"MEASUREMENT with {len(m.counts)} channels, HELLO announced {channels}"] += 1
                    continue
                gap = (m.seq - expected) & 0xFFFF
                if y is not None and gap >= 0x8000:
                    refused["MEASUREMENT whose sequence goes back"] += 1
                    continue
                if m.faults:
                    faults.update(m.fault_names())
                    ended = ended or f"the board reports {', '.join(m.fault_names())} at sample {expected}"
                    break
                if y is not None and gap > max(LOST_AFTER, 50 * dt) * rate:
                    ended = f"link lost: the board's sequence jumped from {expected - 1} to {m.seq}"
                    break
                last_seen = received = clock.perf_counter()
                for _ in range(gap if y is not None else 0):  # lost measurements: hold the last
                    held = rows[-1]["command"] if board else host.step(y)  # the host's timeline goes on; nothing sent
                    rows.append(_row(expected, None, np.nan, np.nan, y, host, held, np.nan, False, True, False, False))
                    if board:  # what the board did then is lost with its TELEMETRY: its last output is logged
                        rows[-1].update(applied=rows[-2]["applied"], xhat=np.full(host.estimate.size, np.nan))
                    expected += 1
                taken = m.accepted == ((m.seq - 1) & 0xFFFF)  # the board took the answer to the last measurement
                if offset is None:
                    offset = received - m.timestamp_us * 1e-6
                y = np.asarray(m.counts, float) * q
                if board:  # the board decided: log what it did
                    row = _row(expected, m, received - t0, np.nan, y, host, m.outputs, np.nan, False, False, False,
                               False)
                    outputs = np.asarray(m.outputs, float)
                    row.update(applied=outputs if host.bridge is None else host.bridge.applied(outputs),
                               xhat=np.asarray(m.estimate, float) if m.estimate else np.full(host.estimate.size, np.nan))
                    rows.append(row)
                    expected += 1
                    if len(rows) >= total:
                        break
                    continue
                c0 = clock.perf_counter()
                v = host.step(y)
                compute = clock.perf_counter() - c0
                ser.write(encode(Command(wire(float(v[0])), m.seq, sequences[Command].next())))
                sent = clock.perf_counter()
                instant = offset + m.timestamp_us * 1e-6  # the sample's instant on the host's clock
                miss, late = sent > instant + dt, received > instant + dt
                rows.append(_row(expected, m, received - t0, compute, y, host, v, sent - received, miss, False,
                                 bool(rows) and not taken, late))
                expected += 1
                if len(rows) >= total:
                    break
        if ended is None and len(rows) < total:
            ended = "interrupted"
    except _Interrupted:  # Ctrl-C before the run began (waiting for HELLO, sending parameters): nothing ran
        ended = "interrupted"
    finally:
        gc.enable()
        try:
            ser.write(encode(Stop(sequences[Stop].next())))
            ser.flush()
        except Exception:  # noqa: BLE001 - the link may be gone; the log is what matters now
            pass
        ser.close()
    _applied_as_taken(rows, host, setup.config.get("link", {}).get("on_drop", "hold"))
    summary = _summary(setup, host, rows, {**decoder.rejected, **refused}, ended, faults)
    if parameters is not None:
        summary["parameters"] = parameters
    return rows, summary


def _applied_as_taken(rows, host: HostLoop, on_drop: str) -> None:
    """Each row's ``applied`` as the board applied it: a command the board did not take (``command_lost``, known
    one sample later from its echo) left the board holding the one before, or 0 with ``on_drop = "zero"``
    (the experiment's [link]), ``delay_samples − 1`` samples before it reached the bridge."""
    if not any(r["command_lost"] for r in rows):
        return
    taken = host.loop.L.u_ref.copy()  # what the board holds before its first command
    queue = deque([taken] * (host.delay - 1))
    for j, r in enumerate(rows):
        if j:
            taken = rows[j - 1]["command"] if not r["command_lost"] else 0.0 * taken if on_drop == "zero" else taken
        queue.append(taken)
        out = queue.popleft()
        r["applied"] = out if host.bridge is None else host.bridge.applied(out)


def _row(k, m, received, compute, y, host, v, latency, miss, lost, command_lost, late) -> dict:
    return {"k": k, "board_t": np.nan if m is None else m.timestamp_us * 1e-6, "received": received,
            "counts": None if m is None else m.counts, "faults": 0 if m is None else m.faults, "y": y.copy(),
            "xhat": host.estimate, "command": np.array(v, float), "applied": host.applied.copy(), "compute": compute,
            "latency": latency, "deadline_miss": miss, "lost": lost, "command_lost": command_lost, "late": late}


def _stats(v) -> dict:
    v = np.asarray([x for x in v if np.isfinite(x)], float) * 1e6
    return {"median": float(np.median(v)), "p99": float(np.percentile(v, 99)), "max": float(v.max())} if v.size else {}


def _summary(setup, host, rows, rejected: dict, ended, faults: dict) -> dict:
    L = host.loop.L
    final = np.nan
    if rows:
        dev = rows[-1]["y"] - L.y_eq
        wrap = np.array([L.wrap[int(np.argmax(row))] for row in L.Cm])
        dev = np.where(wrap > 0, dev - wrap * np.round(dev / np.where(wrap > 0, wrap, 1)), dev)
        final = float(np.abs(dev).max())
    expect = setup.config.get("expect", {})
    limit = expect.get("final_deviation_below", np.deg2rad(2.0))
    dt = host.loop.dt
    received = np.array([r["received"] for r in rows if not r["lost"]])
    misses = int(sum(r["deadline_miss"] for r in rows))
    on_time = 1.0 - (misses + sum(r["lost"] for r in rows)) / len(rows) if rows else 0.0
    budget = float(expect.get("on_time_above", ON_TIME))
    gaps = np.diff(received) if received.size > 1 else np.zeros(0)
    return {
        "experiment": setup.name, "samples": len(rows), "rate_hz": int(round(1 / dt)),
        "achieved_rate_hz": float((received.size - 1) / (received[-1] - received[0])) if gaps.sum() > 0 else 0.0,
        "late_samples": int(sum(r["late"] for r in rows)), "worst_gap_s": float(gaps.max()) if gaps.size else 0.0,
        "on_time": float(on_time), "on_time_limit": budget,
        "deadline_misses": misses,
        "dropped_measurements": int(sum(r["lost"] for r in rows)),
        "lost_commands": int(sum(r["command_lost"] for r in rows)),
        "faults": dict(faults), "watchdog_trips": int(faults.get("watchdog", 0)),
        "final_deviation": final, "final_deviation_limit": float(limit),
        "success": bool(ended is None and rows and final <= limit and on_time >= budget), "ended": ended or "completed",
        "compute_us": _stats(r["compute"] for r in rows), "reply_us": _stats(r["latency"] for r in rows),
        "jitter_us": _stats(np.abs(np.diff(received) - host.loop.dt)) if received.size > 1 else {},
        "rejected_frames": dict(rejected),
    }


def write_log(rows, setup, path) -> None:
    """``rig_log.csv``: one row per sample, every column with its unit (:func:`pendulab.io.records.split_header`):
    ``k``, ``t`` (k / rate), ``received`` (host clock), the counts and angles measured, the estimate, the command
    sent (``V``) and the input the host knows the plant receives over the period (``V_applied``: the command
    ``max(delay_samples, 1)`` samples earlier, as the board's PWM of ``pwm_bits`` quantizes it; what
    ``pendulab validate`` and ``identify`` replay), compute
    and reply times, deadline miss, lost measurement, lost command (the board did not take the answer to the
    measurement before in time), fault flags."""
    from pendulab.io.outputs import atomic_write  # deferred: with the log

    plant = setup.plant
    outs = [plant.state_names[int(np.argmax(r))] for r in np.atleast_2d(plant.C)]
    header = ["k", "t [s]", "received [s]", *[f"counts_{n}" for n in outs], *[f"{n}_meas [rad]" for n in outs],
              *[f"{n}_hat" for n in plant.state_names], *[f"{n} [V]" for n in plant.input_names],
              *[f"{n}_applied [V]" for n in plant.input_names],
              "compute [s]", "reply [s]", "deadline_miss", "lost", "command_lost", "faults"]
    dt = setup.loop["dt"]

    def line(r):
        counts = r["counts"] or [""] * len(outs)
        t = r["k"] * dt
        cells = [r["k"], f"{t:.9g}", f"{r['received']:.9g}", *counts, *(f"{v:.17g}" for v in r["y"]),
                 *(f"{v:.17g}" for v in r["xhat"]), *(f"{v:.17g}" for v in r["command"]),
                 *(f"{v:.17g}" for v in r["applied"]), f"{r['compute']:.6g}",
                 f"{r['latency']:.6g}", int(r["deadline_miss"]), int(r["lost"]), int(r["command_lost"]), r["faults"]]
        return ",".join(str(c) for c in cells)

    text = "\n".join([",".join(header), *(line(r) for r in rows)]) + "\n"
    atomic_write(path, lambda f: f.write(text.encode()))
