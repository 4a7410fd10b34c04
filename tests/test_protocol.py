"""The board <-> host protocol (issue 14, part 3): round trips, every single-bit flip and truncation detected,
resynchronisation after garbage. Property-based (hypothesis), derandomized in the normal suite."""

import struct

import pytest
from hypothesis import given, settings, strategies as st

from pendulab.errors import ConfigError
from pendulab.rig.protocol import (
    VERSION,
    Command,
    Decoder,
    Fault,
    Hello,
    Measurement,
    Parameters,
    Report,
    Sense,
    Stop,
    Taken,
    Telemetry,
    cobs_decode,
    cobs_encode,
    crc16,
    decode_packet,
    encode,
)

SETTINGS = settings(max_examples=40, derandomize=True, deadline=None)
u16, u32 = st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
i32 = st.integers(-2**31, 2**31 - 1)
messages = st.one_of(
    st.builds(Hello, st.integers(1, 100_000), st.lists(u32, min_size=1, max_size=8).map(tuple),
              st.sampled_from(["voltage", "duty"]), f32, u16, st.sampled_from([0, 4, 8]), u32, u16),
    st.builds(Measurement, u32, st.lists(st.integers(-2**31, 2**31 - 1), max_size=16).map(tuple),
              st.integers(0, 255), u16, u16),
    st.builds(Command, f32, u16, u16),
    st.builds(Fault, st.integers(0, 255), u16),
    st.builds(Stop, u16),
    st.builds(Sense, st.lists(i32, max_size=16).map(tuple), u16),
    st.builds(Telemetry, u32, st.lists(i32, max_size=8).map(tuple), st.lists(f32, max_size=4).map(tuple),
              st.lists(f32, max_size=12).map(tuple), st.integers(0, 255), u16, u16),
    st.builds(Report, u32, u32, u32, u32, u32, u32, u16),
    st.builds(Parameters, u16, st.lists(f32, max_size=63).map(tuple), st.just(4), u16),
    st.builds(Parameters, u16, st.lists(st.floats(allow_nan=False), max_size=31).map(tuple), st.just(8), u16),
    st.builds(Taken, u16, u16, u16, u16),
)


def test_crc_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1


@SETTINGS
@given(st.binary(max_size=600))
def test_cobs_round_trips_without_zero_bytes(data):
    encoded = cobs_encode(data)
    assert 0 not in encoded and cobs_decode(encoded) == data


@SETTINGS
@given(messages)
def test_every_message_round_trips(message):
    frame = encode(message)
    assert frame[0] == 0 and frame[-1] == 0 and 0 not in frame[1:-1]
    assert Decoder().feed(frame) == [message]


@SETTINGS
@given(messages)
def test_every_single_bit_flip_is_detected(message):
    """A flipped bit loses that frame (counted as rejected), never yields a wrong message, and the next frame
    still arrives whole."""
    frame, after = encode(message), encode(Stop(seq=7))
    for i in range(len(frame)):
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            decoder = Decoder()
            assert decoder.feed(bytes(bad) + after) == [Stop(seq=7)], (i, bit)


@SETTINGS
@given(messages)
def test_every_truncation_is_detected(message):
    frame = encode(message)
    for n in range(1, len(frame) - 1):
        decoder = Decoder()
        assert decoder.feed(frame[:n] + b"\x00") == []
        assert sum(decoder.rejected.values()) == (1 if n > 1 else 0)


@SETTINGS
@given(st.binary(max_size=300), st.lists(messages, min_size=1, max_size=5))
def test_the_decoder_resynchronises_after_garbage(garbage, sent):
    stream = garbage + b"".join(encode(m) for m in sent)
    decoder, got = Decoder(), []
    for k in range(0, len(stream), 7):  # as a serial port delivers it: a few bytes at a time
        got += decoder.feed(stream[k:k + 7])
    assert got[-len(sent):] == sent


def test_rejections_are_counted_by_reason():
    decoder = Decoder()
    other = bytearray(cobs_decode(encode(Stop(seq=1))[1:-1]))
    other[0] = VERSION + 1
    other[-2:] = struct.pack("<H", crc16(bytes(other[:-2])))
    assert decoder.feed(b"\x00" + cobs_encode(bytes(other)) + b"\x00") == []
    assert decoder.rejected == {"protocol version , this host speaks": 1}
    with pytest.raises(ValueError, match=f"protocol version {VERSION + 1}, this host speaks {VERSION}"):
        decode_packet(bytes(other))


@pytest.mark.parametrize("message, match", [
    (Command(1.0, 2**16), r"does not fit its wire type"),
    (Hello(1000, (1,), "current"), r"input_kind = 'current': must be one of voltage, duty"),
    (Measurement(0, tuple(range(70))), r"body of 287 bytes, at most 255"),
    ("hello", r"not a protocol message"),
])
def test_unencodable_messages_are_clear_errors(message, match):
    with pytest.raises(ConfigError, match=match):
        encode(message)


def test_the_specification_page_example_runs():
    import re
    from pathlib import Path

    page = (Path(__file__).parents[1] / "docs" / "protocol.md").read_text()
    for block in re.findall(r"```python\n(.*?)```", page, re.S):
        exec(compile(block, "docs/protocol.md", "exec"), {})


def test_a_hello_without_a_controller_decodes_as_one_announcing_none():
    """A board without a controller (an I/O board of an earlier runtime, the emulator) may end HELLO after its
    counts: it announces no reals, no code and no parameters; any other length is refused."""
    body = struct.pack("<IBfB2I", 1000, 0, 24.0, 2, 8000, 8000)
    packet = struct.pack("<BBHB", VERSION, 1, 3, len(body)) + body
    assert decode_packet(packet + struct.pack("<H", crc16(packet))) == Hello(1000, (8000, 8000), seq=3)
    packet = struct.pack("<BBHB", VERSION, 1, 3, len(body) + 2) + body + b"\x04\x00"
    with pytest.raises(ValueError, match="hello body of 20 bytes"):
        decode_packet(packet + struct.pack("<H", crc16(packet)))
    with pytest.raises(ConfigError, match="Parameters.real_bytes = 2: must be 4 or 8"):
        encode(Parameters(0, (1.0,), 2))
