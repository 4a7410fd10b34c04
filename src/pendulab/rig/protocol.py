"""The board ↔ host protocol: framed binary messages over a serial line or a socket (docs/protocol.md).

A message is a packet ``version (1) | type (1) | sequence (2) | length (1) | body (length) | CRC (2)``,
integers little-endian, the CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection, no
final XOR) of every byte before it. On the wire each packet is COBS-encoded (no zero byte inside) and
written between two ``0x00`` delimiters, so a receiver finds the next frame after any garbage.

Messages: :class:`Hello` (the board's capabilities), :class:`Measurement` (encoder counts, time stamp,
fault flags, the command the board took), :class:`Command` (the input, echoing the measurement it answers),
:class:`Fault` and :class:`Stop`; for hardware in the loop and a controller on the board, :class:`Sense`
(the counts of the board's next sample), :class:`Telemetry` (a sample with the output and the estimate) and
:class:`Report` (the board's cycles and stack, after STOP); between runs, :class:`Parameters` (new values for
the board's controller) and :class:`Taken` (what it took). :func:`encode` writes one; a :class:`Decoder` takes
bytes as they arrive and returns the messages they complete, counting every frame it rejects and why. Each side
numbers its own messages (:class:`Sequence`). A frame that decodes can still be wrong for the run: the host checks every
message against the board's HELLO (``pendulab.rig.host``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from pendulab.errors import ConfigError

VERSION = 2  # 2: MEASUREMENT carries the echo of the command the board took (``accepted``)
DELIMITER = b"\x00"
HEADER = struct.Struct("<BBHB")  # version, type, sequence, body length
CRC = struct.Struct("<H")
MEASUREMENT_HEAD = struct.Struct("<IBH")  # timestamp_us, faults, accepted; then one i32 count per channel
TELEMETRY_HEAD = struct.Struct("<IBHBB")  # timestamp_us, faults, accepted, channels, inputs; counts, outputs, estimate
REPORT = struct.Struct("<6I")  # samples, clock_hz, cycles_max, cycles_mean, stack_bytes, rejected
HELLO_TAIL = struct.Struct("<BIH")  # after the counts: real_bytes, code_id, parameters (a controller's board)
MAX_BODY = 255
INPUT_KINDS = {0: "voltage", 1: "duty"}  # what a Command's value is: volts, or a PWM duty in [-1, 1]
FAULTS = {1: "watchdog", 2: "over-current", 3: "encoder", 4: "supply", 5: "host"}  # Fault.code and flag bits
NONE = 0xFFFF  # Measurement.accepted when no command arrived in time for the sample


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of ``b"123456789"``: 0x29B1)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: ``data`` without a zero byte, one byte longer per 254."""
    out, block = bytearray(), bytearray()
    for byte in data:
        if byte == 0:
            out += bytes([len(block) + 1]) + block
            block = bytearray()
        else:
            block.append(byte)
            if len(block) == 254:
                out += b"\xff" + block
                block = bytearray()
    return bytes(out + bytes([len(block) + 1]) + block)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode`; raises ValueError on input no encoder writes."""
    out, i = bytearray(), 0
    while i < len(data):
        code = data[i]
        if code == 0 or i + code > len(data):
            raise ValueError(f"COBS code {code} at byte {i} runs past the frame")
        block = data[i + 1:i + code]
        if 0 in block:
            raise ValueError(f"zero byte inside COBS block at {i}")
        out += block
        i += code
        if code < 255 and i < len(data):
            out.append(0)
    return bytes(out)


@dataclass(frozen=True)
class Hello:
    """The board's capabilities: sample rate (Hz), counts per revolution of each encoder channel, what a
    command's value is (``"voltage"`` or ``"duty"``) and the supply voltage (V); a board that runs the
    controller also says the bytes of its reals, its code's id (``PL_CODE_ID``: the exported code beside its
    parameters) and how many parameters it takes (:class:`Parameters`). 0 for a board without a controller."""

    rate_hz: int
    counts_per_rev: tuple[int, ...]
    input_kind: str = "voltage"
    supply_voltage: float = 24.0
    seq: int = 0
    real_bytes: int = 0
    code_id: int = 0
    parameters: int = 0
    type = 1


@dataclass(frozen=True)
class Measurement:
    """One sample: its time stamp (µs on the board's clock, wrapping at 2³²), the fault flags (bit k−1 set:
    fault code k of :data:`FAULTS` active), the encoder counts, one per channel, and ``accepted``: the echo
    of the command the board took at this sample (the answer to the measurement before, if it came in
    time; :data:`NONE` if none came)."""

    timestamp_us: int
    counts: tuple[int, ...]
    faults: int = 0
    seq: int = 0
    accepted: int = NONE
    type = 2

    def fault_names(self) -> list[str]:
        """The faults whose flag is set, by name (``fault 7`` for a bit :data:`FAULTS` does not name)."""
        return [FAULTS.get(bit + 1, f"fault {bit + 1}") for bit in range(8) if self.faults >> bit & 1]


@dataclass(frozen=True)
class Command:
    """The input for the sample ``echo`` (the Measurement's sequence number it answers): volts or a duty."""

    value: float
    echo: int
    seq: int = 0
    type = 3


@dataclass(frozen=True)
class Fault:
    """A fault the board latched (code of :data:`FAULTS`); the board holds V = 0 until restarted."""

    code: int
    seq: int = 0
    type = 4


@dataclass(frozen=True)
class Stop:
    """End of the run: the receiver sets its output to zero."""

    seq: int = 0
    type = 5


@dataclass(frozen=True)
class Sense:
    """Hardware in the loop: the encoder counts of the board's sample ``seq``, from the plant the host
    simulates; the board runs that sample when it arrives (lock step)."""

    counts: tuple[int, ...]
    seq: int = 0
    type = 6


@dataclass(frozen=True)
class Telemetry:
    """A sample as the board ran it: a :class:`Measurement`'s fields, the voltage it applied over the sample on
    each input (V) and, with the controller on the board, its state estimate."""

    timestamp_us: int
    counts: tuple[int, ...]
    outputs: tuple[float, ...]
    estimate: tuple[float, ...] = ()
    faults: int = 0
    seq: int = 0
    accepted: int = NONE
    type = 7


@dataclass(frozen=True)
class Report:
    """The board's account of a run, sent when STOP ends it: its samples, the sample handler's cycles (most
    and mean, in ticks of a ``clock_hz`` counter; 0: the board has none), its stack's high-water mark (0: not
    measured) and the frames from the host it dropped."""

    samples: int
    clock_hz: int
    cycles_max: int
    cycles_mean: int
    stack_bytes: int
    rejected: int = 0
    seq: int = 0
    type = 8


@dataclass(frozen=True)
class Parameters:
    """Between runs, host → board: the controller's parameters from ``offset`` on, in the board's reals
    (``real_bytes`` 4 or 8, as its HELLO says). The board takes them whole or not at all and says so
    (:class:`Taken`); the runs that follow use them."""

    offset: int
    values: tuple[float, ...]
    real_bytes: int = 4
    seq: int = 0
    type = 9


@dataclass(frozen=True)
class Taken:
    """The board's answer to :class:`Parameters`: their offset, how many it took (0: none; it takes them only
    between runs) and the CRC-16 of every parameter it now holds, as its reals' bytes."""

    offset: int
    count: int
    crc: int
    seq: int = 0
    type = 10


def parameter_bytes(values, real_bytes: int) -> bytes:
    """``values`` as a board of ``real_bytes``-byte reals holds them, little-endian (what :class:`Taken`'s
    CRC covers)."""
    return struct.pack(f"<{len(values)}{'f' if real_bytes == 4 else 'd'}", *values)


def _body(m) -> bytes:
    if isinstance(m, Hello):
        kind = {v: k for k, v in INPUT_KINDS.items()}.get(m.input_kind)
        if kind is None:
            raise ConfigError(f"Hello.input_kind = {m.input_kind!r}: must be one of {', '.join(INPUT_KINDS.values())}")
        return struct.pack(f"<IBfB{len(m.counts_per_rev)}IBIH", m.rate_hz, kind, m.supply_voltage,
                           len(m.counts_per_rev), *m.counts_per_rev, m.real_bytes, m.code_id, m.parameters)
    if isinstance(m, Measurement):
        return struct.pack(f"<IBH{len(m.counts)}i", m.timestamp_us, m.faults, m.accepted, *m.counts)
    if isinstance(m, Command):
        return struct.pack("<Hf", m.echo, m.value)
    if isinstance(m, Fault):
        return struct.pack("<B", m.code)
    if isinstance(m, Stop):
        return b""
    if isinstance(m, Sense):
        return struct.pack(f"<{len(m.counts)}i", *m.counts)
    if isinstance(m, Telemetry):
        return struct.pack(f"<IBHBB{len(m.counts)}i{len(m.outputs) + len(m.estimate)}f", m.timestamp_us, m.faults,
                           m.accepted, len(m.counts), len(m.outputs), *m.counts, *m.outputs, *m.estimate)
    if isinstance(m, Report):
        return REPORT.pack(m.samples, m.clock_hz, m.cycles_max, m.cycles_mean, m.stack_bytes, m.rejected)
    if isinstance(m, Parameters):
        if m.real_bytes not in (4, 8):
            raise ConfigError(f"Parameters.real_bytes = {m.real_bytes!r}: must be 4 or 8")
        return struct.pack("<HB", m.offset, m.real_bytes) + parameter_bytes(m.values, m.real_bytes)
    if isinstance(m, Taken):
        return struct.pack("<HHH", m.offset, m.count, m.crc)
    raise ConfigError(f"message {m!r}: not a protocol message (Hello, Measurement, Command, Fault, Stop, Sense, "
                      "Telemetry, Report, Parameters, Taken)")


def encode(message) -> bytes:
    """The frame of ``message`` on the wire: ``0x00 | COBS(packet) | 0x00``."""
    try:
        body = _body(message)
    except struct.error as e:
        raise ConfigError(f"{type(message).__name__} {message}: a field does not fit its wire type ({e})") from None
    if len(body) > MAX_BODY:
        raise ConfigError(f"{type(message).__name__}: body of {len(body)} bytes, at most {MAX_BODY}")
    packet = HEADER.pack(VERSION, message.type, message.seq & 0xFFFF, len(body)) + body
    return DELIMITER + cobs_encode(packet + CRC.pack(crc16(packet))) + DELIMITER


def decode_packet(packet: bytes):
    """The message of one COBS-decoded packet; raises ValueError naming what is wrong with it."""
    if len(packet) < HEADER.size + CRC.size:
        raise ValueError(f"{len(packet)} bytes: shorter than a header and a CRC")
    (crc,) = CRC.unpack(packet[-2:])
    if crc16(packet[:-2]) != crc:
        raise ValueError("CRC mismatch")
    version, kind, seq, length = HEADER.unpack(packet[:HEADER.size])
    if version != VERSION:
        raise ValueError(f"protocol version {version}, this host speaks {VERSION}")
    body = packet[HEADER.size:-2]
    if len(body) != length:
        raise ValueError(f"body of {len(body)} bytes, the header says {length}")
    try:
        if kind == 1:
            rate, input_kind, supply, n = struct.unpack_from("<IBfB", body)
            counts = struct.unpack_from(f"<{n}I", body, 10)
            if input_kind not in INPUT_KINDS:
                raise ValueError(f"input kind {input_kind}")
            tail = body[10 + 4 * n:]  # a board without a controller may end here
            if len(tail) not in (0, HELLO_TAIL.size):
                raise ValueError(f"hello body of {len(body)} bytes, not 10 + 4 per channel (+ 7)")
            controller = HELLO_TAIL.unpack(tail) if tail else (0, 0, 0)
            return Hello(rate, counts, INPUT_KINDS[input_kind], supply, seq, *controller)
        if kind == 2:
            if (len(body) - MEASUREMENT_HEAD.size) % 4:
                raise ValueError(f"measurement body of {len(body)} bytes, not 7 + 4 per channel")
            ts, faults, accepted = MEASUREMENT_HEAD.unpack_from(body)
            counts = struct.unpack(f"<{(len(body) - MEASUREMENT_HEAD.size) // 4}i", body[MEASUREMENT_HEAD.size:])
            return Measurement(ts, counts, faults, seq, accepted)
        if kind == 3:
            echo, value = struct.unpack("<Hf", body)
            return Command(value, echo, seq)
        if kind == 4:
            (code,) = struct.unpack("<B", body)
            return Fault(code, seq)
        if kind == 5 and not body:
            return Stop(seq)
        if kind == 6 and len(body) % 4 == 0:
            return Sense(struct.unpack(f"<{len(body) // 4}i", body), seq)
        if kind == 7:
            ts, faults, accepted, m, n = TELEMETRY_HEAD.unpack_from(body)
            rest = len(body) - TELEMETRY_HEAD.size - 4 * (m + n)
            if rest < 0 or rest % 4:
                raise ValueError(f"telemetry body of {len(body)} bytes, not 9 + 4 per channel, input and state")
            counts = struct.unpack_from(f"<{m}i", body, TELEMETRY_HEAD.size)
            values = struct.unpack_from(f"<{n + rest // 4}f", body, TELEMETRY_HEAD.size + 4 * m)
            return Telemetry(ts, counts, values[:n], values[n:], faults, seq, accepted)
        if kind == 8:
            return Report(*REPORT.unpack(body), seq)
        if kind == 9:
            offset, width = struct.unpack_from("<HB", body)
            if width not in (4, 8) or (len(body) - 3) % width:
                raise ValueError(f"parameters body of {len(body)} bytes, not 3 + {width} per value")
            values = struct.unpack_from(f"<{(len(body) - 3) // width}{'f' if width == 4 else 'd'}", body, 3)
            return Parameters(offset, values, width, seq)
        if kind == 10:
            return Taken(*struct.unpack("<HHH", body), seq)
    except struct.error as e:
        raise ValueError(f"type {kind} with a body of {len(body)} bytes ({e})") from None
    raise ValueError(f"unknown message type {kind}")


@dataclass
class Sequence:
    """A sender's message counter: :meth:`next` gives 0, 1, 2, … wrapping at 65 536."""

    value: int = -1

    def next(self) -> int:
        self.value = (self.value + 1) & 0xFFFF
        return self.value


@dataclass
class Decoder:
    """Frames from a byte stream: :meth:`feed` bytes as they arrive, get the messages they complete.

    A frame that is not a valid packet (garbage, a flipped bit, a truncated frame, another protocol
    version) is counted in ``rejected`` by reason and skipped; decoding resumes at the next delimiter."""

    buffer: bytearray = field(default_factory=bytearray)
    rejected: dict[str, int] = field(default_factory=dict)
    max_frame: int = 2 * (HEADER.size + MAX_BODY + CRC.size)

    def feed(self, data: bytes) -> list:
        messages = []
        self.buffer += data
        while True:
            end = self.buffer.find(0)
            if end < 0:
                if len(self.buffer) > self.max_frame:  # no delimiter for longer than any frame: garbage
                    self._reject("frame longer than any message")
                    self.buffer.clear()
                return messages
            frame = bytes(self.buffer[:end])
            del self.buffer[:end + 1]
            if not frame:
                continue
            try:
                messages.append(decode_packet(cobs_decode(frame)))
            except ValueError as e:
                self._reject(_reason(str(e)))
        return messages

    def _reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1


def _reason(message: str) -> str:
    """A rejection's reason without its numbers, so that like rejections count together."""
    return " ".join("".join(c for c in message if not c.isdigit()).split())
