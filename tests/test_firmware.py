"""The board's firmware (issue 30): pendulab's C99 board runtime around the exported controller, built for a
port, speaking the protocol with the host's own decoder, and run against the simulated plant in lock step
(`pendulab rig hil`): to the last bit of `simulate --controller-from`, on the posix port and on an emulated
Cortex-M4 (QEMU's mps2-an386, built with Debian's gcc-arm-none-eabi)."""

import os
import shutil
import tty
from pathlib import Path

import numpy as np
import pytest
from test_cli import cli

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.experiment import run_setup
from pendulab.export import export_c, firmware
from pendulab.export.sil import CLibrary, software_in_the_loop
from pendulab.rig import hil
from pendulab.rig.protocol import (
    Command,
    Fault,
    Hello,
    Parameters,
    Report,
    Sense,
    Stop,
    Taken,
    Telemetry,
    crc16,
    encode,
    parameter_bytes,
)

SHIPPED_DIR = Path(experiment.__file__).parents[1] / "experiments"
QEMU = pytest.mark.skipif(not (shutil.which("arm-none-eabi-gcc") and shutil.which("qemu-system-arm")),
                          reason="needs Debian's gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm "
                                 "(.ci/run installs them)")


def export(name, board, folder, mode="on-board", **changes):
    cfg = experiment.load(name) if isinstance(name, str) else name
    for table, values in changes.items():
        cfg.setdefault(table, {}).update(values)
    setup = experiment.build(cfg)
    fw, code = firmware.firmware_of(setup, board, mode)
    firmware.write(fw, code, folder)
    return setup


class Board:
    """A built firmware in a process, its terminal opened raw, and the host's decoder on it."""

    def __init__(self, folder):
        self.proc, path = hil.start(folder)
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)
        self.link = hil.Lockstep(self.fd, 2, 1, 4, "test")

    def send(self, *messages, raw=b""):
        os.write(self.fd, raw + b"".join(encode(m) for m in messages))

    def close(self):
        os.close(self.fd)
        self.proc.terminate()
        self.proc.wait(5)


@pytest.fixture(scope="module")
def posix_lqr(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fw") / "furuta-lqr"
    return export("furuta-lqr", "posix", folder), folder


def test_the_firmware_speaks_the_protocol_and_survives_bad_frames(posix_lqr):
    """The C board's HELLO, TELEMETRY and REPORT decode with the host's decoder; garbage, a flipped bit and a
    body of the wrong size from the host are dropped, counted in the REPORT, and the board goes on."""
    setup, folder = posix_lqr
    board = Board(folder)
    try:
        hello = board.link.receive(Hello)
        assert (hello.rate_hz, hello.counts_per_rev, hello.input_kind, hello.supply_voltage) == (1000, (8000, 8000),
                                                                                              "voltage", 24.0)
        flipped = bytearray(encode(Sense((0, 4000), 0)))
        flipped[5] ^= 0x01
        assert 0 not in flipped[1:-1]
        board.send(Hello(1000, (8000, 8000)))
        board.send(raw=b"\x07garbage\x00" + bytes(flipped) + encode(Sense((0, 4000, 1), 0)))  # a flipped bit; 3 for 2
        board.send(Sense((0, 4000), 0))
        t = board.link.receive(Telemetry)
        assert t.seq == 0 and t.counts == (0, 4000) and len(t.estimate) == 4 and t.faults == 0
        assert t.outputs == (pytest.approx(24.0),) and t.estimate[1] == pytest.approx(np.radians(170), abs=1e-6)
        board.send(Stop())
        report = board.link.receive(Report)
        assert report.samples == 1 and report.rejected == 3 and report.clock_hz == 10 ** 9
        assert board.link.decoder.rejected == {}
    finally:
        board.close()


def test_an_io_board_takes_the_command_at_the_next_sample_and_trips_its_watchdog(tmp_path):
    """I/O mode: the host's COMMAND for measurement k is applied at sample k + 1 and echoed in ``accepted``; the
    held command stays while none comes, and after [link] watchdog_samples without one the board latches the
    watchdog fault: zero volts, a FAULT, the flag in every sample."""
    export("furuta-lqr", "posix", tmp_path / "io", mode="io", link={"watchdog_samples": 3})
    board = Board(tmp_path / "io")
    try:
        board.link.receive(Hello)
        board.send(Hello(1000, (8000, 8000)))

        def sample(k):
            board.send(Sense((k, -k), k))
            return board.link.receive(Telemetry)

        first = sample(0)
        assert first.accepted == 0xFFFF and first.outputs == (0.0,) and first.estimate == ()
        board.send(Command(5.0, echo=0))
        taken = sample(1)
        assert taken.accepted == 0 and taken.outputs == (5.0,) and taken.counts == (1, -1)
        assert [sample(k).outputs for k in (2, 3)] == [(5.0,), (5.0,)]  # held
        tripped = sample(4)  # the third sample in a row without a command
        assert tripped.faults == 1 and tripped.outputs == (0.0,)
        assert [m.code for m in board.link.other if isinstance(m, Fault)] == [1]  # sent before the sample
        board.send(Command(5.0, echo=4))
        assert sample(5).outputs == (0.0,)  # latched until the next run's HELLO
    finally:
        board.close()


def test_hardware_in_the_loop_on_posix_is_the_simulation_to_the_bit(posix_lqr, tmp_path):
    """The posix firmware in lock step with the plant gives simulate --controller-from's run exactly: the same
    float C, compiled with the same flags, reading the same counts."""
    setup, folder = posix_lqr
    outcome, link = hil.run(setup, folder, 1.0)
    sil, _ = software_in_the_loop(setup, folder)
    reference = run_setup(sil.lasting(1.0)).result
    r = outcome.result
    assert np.array_equal(r.x, reference.x) and np.array_equal(r.u, reference.u)
    assert np.array_equal(r.xhat, reference.xhat) and len(link.telemetry) == r.t.size == 1001
    assert outcome.passed and link.report.samples == 1001


def test_the_rig_hil_command_writes_the_rig_files(posix_lqr, tmp_path):
    import json

    from pendulab.identification.logs import read_record

    setup, folder = posix_lqr
    out = cli("rig", "hil", "furuta-lqr", "--firmware", str(folder), "--duration", "3", "--out",
              str(tmp_path / "run"), "--json")
    s = json.loads(out.stdout)
    assert s["samples"] == 3001 and s["success"] and s["lockstep"] and s["deadline_misses"] == 0
    assert s["firmware"]["static_ram_bytes"] > 0 and s["firmware"]["cycles_per_step"]["max"] > 0
    assert s["parameters"]["sent"] == 34
    assert {p.name for p in (tmp_path / "run").iterdir()} == {"rig_log.csv", "summary.json", "run.json"}
    record = read_record(tmp_path / "run" / "rig_log.csv", setup.plant)
    assert record.t.size == 3001 and record.missing is None


@pytest.mark.parametrize("args, message", [
    (["--duration", "nan"], "--duration nan: must be a finite number of seconds > 0"),
    (["--duration", "0"], "--duration 0.0: must be a finite number of seconds > 0"),
    (["--firmware", "MISSING"], "--firmware MISSING: no firmware.json (write the folder with `pendulab export "
                                "firmware`)"),
])
def test_rig_hil_bad_input_is_one_line(posix_lqr, args, message, tmp_path):
    _, folder = posix_lqr
    full = ["rig", "hil", "furuta-lqr", "--firmware", str(folder), "--duration", "1", "--out", str(tmp_path / "r")]
    for flag, value in zip(args[::2], args[1::2]):
        full[full.index(flag) + 1] = value
    out = cli(*full, check=False)
    assert out.returncode == 2 and out.stderr.strip().splitlines()[-1] == f"error: {message}"
    assert not (tmp_path / "r").exists()


def test_the_board_takes_parameters_between_runs_only_and_a_new_run_keeps_them(posix_lqr):
    """HELLO announces the controller's code id and parameter count (the export's); PARAMETERS between runs are
    taken whole and confirmed by the CRC of all the board holds; in another width, past the end or during a
    run they are refused (TAKEN 0). The run that follows computes with them: the exported C given the same
    parameters (CLibrary, the firmware's own float build) gives the board's output to the bit."""
    setup, folder = posix_lqr
    info = export_c(setup).info
    gain = (-0.5, 3.0, -0.25, 0.375)
    board = Board(folder)
    try:
        hello = board.link.receive(Hello)
        assert (hello.real_bytes, hello.code_id, hello.parameters) == (4, info["code_id"], info["parameter_count"])
        assert info["parameters"][0] == {"name": "K", "offset": 0, "shape": [1, 4],
                                         "what": "the controller's state-feedback gain"}
        board.send(Parameters(0, gain, 4))
        held = list(gain) + info["parameter_values"][4:]
        assert board.link.receive(Taken) == Taken(0, 4, crc16(parameter_bytes(held, 4)), 0)
        for refused in (Parameters(0, (1.0,), 8), Parameters(info["parameter_count"] - 1, (1.0, 2.0), 4)):
            board.send(refused)
            assert board.link.receive(Taken).count == 0
        board.send(Hello(1000, (8000, 8000)))
        board.send(Sense((3, 3990), 0))
        during = Parameters(0, (0.0,), 4)
        board.send(during)
        t, taken = board.link.receive(Telemetry), board.link.receive(Taken)
        assert taken.count == 0 and taken.crc == crc16(parameter_bytes(held, 4))
        lib = CLibrary(folder)
        lib.set_parameters(gain)
        lib.restart()
        assert t.outputs == (lib.step(lib.measurement_from_counts((3, 3990)))[0],) and abs(t.outputs[0]) < 24
    finally:
        board.close()


def test_a_firmware_runs_another_experiments_gains_to_the_bit(posix_lqr, tmp_path):
    """Gain updates between runs: the firmware of furuta-lqr, run for an experiment whose LQR weights differ
    (the same code, other gains), is sent that experiment's parameters and runs its design: the same run, to
    the bit, as simulate --controller-from that experiment's own export, and not the flashed design's."""
    setup, folder = posix_lqr
    cfg = experiment.load("furuta-lqr")
    cfg["controller"]["Q"] = "100*diag(50, 25, 2, 1)"
    other = experiment.build(cfg)
    export(cfg, "posix", tmp_path / "own")
    outcome, link = hil.run(other, folder, 1.0)
    assert link.parameters == {"code_id": f"{export_c(setup).info['code_id']:08X}", "sent": 34,
                               "crc": link.parameters["crc"]}
    sil, _ = software_in_the_loop(other, tmp_path / "own")
    own = run_setup(sil.lasting(1.0)).result
    assert np.array_equal(outcome.result.x, own.x) and np.array_equal(outcome.result.u, own.u)
    flashed, _ = software_in_the_loop(setup, folder)
    assert np.abs(outcome.result.u - run_setup(flashed.lasting(1.0)).result.u).max() > 1.0


def test_a_firmware_of_another_experiment_or_mode_or_hello_is_refused(posix_lqr, tmp_path):
    setup, folder = posix_lqr
    code = export_c(setup).info["code_id"]
    with pytest.raises(ConfigError, match=rf"--firmware {folder}: the board runs controller code {code:08X} \(34 "
                       r"parameters\), furuta-swingup exports [0-9A-F]{8} \(48\): they differ beyond their "
                       r"parameters \(the model, the blocks, the rate\); export the firmware from furuta-swingup$"):
        hil.run(experiment.build("furuta-swingup"), folder, 0.1)
    export("furuta-lqr", "posix", tmp_path / "io", mode="io")
    with pytest.raises(ConfigError, match=r"mode 'io'; hardware in the loop runs the controller on the board"):
        hil.run(setup, tmp_path / "io", 0.1)
    cfg = experiment.load("furuta-lqr")
    cfg["sensors"]["encoder_ppr"] = 1000
    with pytest.raises(ConfigError, match=r"the board counts \[8000, 8000\] per revolution, furuta-lqr 4000"):
        hil.run(experiment.build(cfg), folder, 0.1)


def test_export_firmware_bad_input_is_one_line(tmp_path):
    for args, message in ((["--board", "arduino"], "--board 'arduino': must be one of posix, qemu-mps2-an386, stm32f4"),
                          (["--board", "posix", "--mode", "both"], "--mode 'both': must be one of on-board, io")):
        out = cli("export", "firmware", "furuta-lqr", *args, "--out", str(tmp_path / "f"), check=False)
        assert out.returncode == 2 and out.stderr.strip().splitlines()[-1] == f"error: {message}"
    out = cli("export", "firmware", "furuta-drop", "--board", "posix", "--out", str(tmp_path / "f"), check=False)
    assert out.returncode == 2 and "a board reads encoders" in out.stderr and not (tmp_path / "f").exists()


@QEMU
@pytest.mark.slow  # builds for Cortex-M4 and runs it under QEMU
@pytest.mark.parametrize("name", ["furuta-lqr", "furuta-swingup", "fivebar-compound-lqr-observer"])
def test_hardware_in_the_loop_on_an_emulated_cortex_m4_is_the_simulation_within_1e_4(name, tmp_path):
    """The same firmware built for a Cortex-M4 and run under QEMU gives simulate --controller-from's run over
    3 s to the last bit (the issue asked for 1e-4 of each state's scale): IEEE single arithmetic without
    contraction, and the runtime's own sinf, cosf and atan2f instead of the C library's (newlib's and glibc's
    differ by an ulp, which an encoder count then turns into a different run). The REPORT gives the
    instructions per step and the stack, the link map the static RAM."""
    setup = export(name, "qemu-mps2-an386", tmp_path / "fw")
    export(name, "posix", tmp_path / "posix")
    outcome, link = hil.run(setup, tmp_path / "fw", 3.0)
    sil, _ = software_in_the_loop(setup, tmp_path / "posix")
    reference = run_setup(sil.lasting(3.0)).result
    assert np.array_equal(outcome.result.x, reference.x)  # the board's own trigonometry: the same floats
    s = hil.summary(setup, outcome, link, tmp_path / "fw")["firmware"]
    assert s["instructions_per_step"]["max"] > 0 and 0 < s["stack_bytes"] < 16384 and s["static_ram_bytes"] > 0


ARM_GCC = pytest.mark.skipif(not shutil.which("arm-none-eabi-gcc"), reason="needs Debian's gcc-arm-none-eabi and "
                             "libnewlib-arm-none-eabi (.ci/run installs them)")


@ARM_GCC
def test_the_stm32_port_compiles_cleanly_and_is_not_run_here(tmp_path):
    """The real-board port (STM32F405/407: timer encoders, PWM, USART) builds with -Werror for the Cortex-M4F,
    two inputs included; hardware in the loop refuses it, naming the boards that run here."""
    import subprocess

    for name in ("furuta-swingup", "fivebar-compound-lqr-observer"):
        setup = export(name, "stm32f4", tmp_path / name)
        subprocess.run(["make", "-s", "-C", str(tmp_path / name)], check=True)
        m = firmware.memory(tmp_path / name)
        assert 0 < m["static_ram_bytes"] < 4096 and 0 < m["code_bytes"] < 64 * 1024
    with pytest.raises(ConfigError, match=r"board 'stm32f4' does not run on this computer; boards that do: posix, "
                                          r"qemu-mps2-an386"):
        hil.run(setup, tmp_path / "fivebar-compound-lqr-observer", 0.1)


@pytest.mark.parametrize("cc", ["cc", pytest.param("arm-none-eabi-gcc", marks=ARM_GCC)])
def test_the_headers_byte_counts_are_sizeof_the_struct_and_the_counter_wraps_safely(cc, tmp_path):
    """controller.h's state sizes are the compilers' sizeof (a 64-bit host's long and a 32-bit board's), and
    the sample counter wraps below 2^30 by a multiple of every ring it indexes (an int on every target)."""
    import re
    import subprocess

    from pendulab.export import export_c

    code = export_c("fivebar-compound-lqr-observer", real="float")
    code.write(tmp_path)
    info = code.info
    size = info["state_bytes" if cc == "cc" else "state_bytes_32bit"]["float"]
    assert f"{size} in float" in code.header.replace("\n * ", " ") or f"and {size} on a 32-bit" in code.header
    (tmp_path / "check.c").write_text('#include "controller.h"\n'
                                      f"typedef char sized[sizeof(pl_controller) == {size} ? 1 : -1];\n")
    flags = ["-std=c99", "-Wall", "-Werror", "-Wno-unused-local-typedefs", "-DPL_REAL_FLOAT", "-c", "-o",
             str(tmp_path / "check.o")]
    target = firmware.CORTEX_M4.split() if cc != "cc" else []
    subprocess.run([cc, *flags, *target, "-I", str(tmp_path), str(tmp_path / "check.c")], check=True)
    span = int(re.search(r"c->k -= (\d+)L", code.source).group(1))
    rings = {int(n) for n in re.findall(r"\(k(?: - back)?\) % (\d+)", code.source)}  # the model copy's readings
    assert rings and all(span % n == 0 for n in rings) and span == info["k_span"] and 2**28 < span <= 2**29


def test_the_sample_counter_wraps_without_a_trace(tmp_path):
    """Across the counter's wrap the controller computes what it computes one span earlier: the rings it
    indexes by k see no jump."""
    from pendulab.export import export_c
    from pendulab.export.controller import K_WRAP
    from pendulab.export.sil import CLibrary

    code = export_c("fivebar-compound-lqr-observer", real="float")
    code.write(tmp_path)
    lib = CLibrary(tmp_path)
    span, y = code.info["k_span"], np.array([0.01, 0.1 + 1e-3, -0.02])[: lib.meta["ny"]]

    def run(k0):
        lib.init()
        lib.state.view(np.int64)[0] = k0  # the struct's first field: the counter (a 64-bit long here)
        out = [lib.step(y * (1 + 0.1 * j)) for j in range(8)]
        return np.array(out), int(lib.state.view(np.int64)[0])

    wrapped, k_after = run(K_WRAP - 3)
    assert k_after == K_WRAP - 3 + 8 - span
    assert np.array_equal(wrapped, run(K_WRAP - 3 - span)[0])


@pytest.mark.skipif(not shutil.which("clang"), reason="needs clang (.ci/run installs it)")
def test_the_posix_firmware_compiles_cleanly_with_clang_too(tmp_path):
    import subprocess

    export("furuta-swingup", "posix", tmp_path / "fw")
    subprocess.run(["make", "-s", "-C", str(tmp_path / "fw"), "CC=clang"], check=True)
    assert (tmp_path / "fw" / "build" / "firmware").is_file()


@pytest.mark.parametrize("name", ["furuta-rig", pytest.param("furuta-delay", marks=pytest.mark.slow)])
def test_a_delay_aware_design_with_an_observer_exports_and_runs_on_the_board(name, tmp_path):
    """The board keeps its commands in flight and drives its observer with what the plant receives (through
    the input delay and the PWM it knows): without what only the rig knows (lost commands, the bridge's current
    limit, a dead zone, missed counts) the exported code in the loop is the built-in controller's run to the
    bit; the shipped experiment, all of it in the loop, runs on the posix board and passes its checks."""
    import re

    from pendulab.export import export_c

    text = (SHIPPED_DIR / f"{name}.toml").read_text()
    text = re.sub(r"\n\[link\][^\[]*", "\n", text)
    text = re.sub(r"\n(current_limit|deadband|missed_count_rate) = [^\n]*", "", text)
    (tmp_path / "board.toml").write_text(text)
    setup = experiment.build(tmp_path / "board.toml")
    export_c(setup).write(tmp_path / "c")
    sil, _ = software_in_the_loop(setup, tmp_path / "c")
    assert np.array_equal(run_setup(sil).result.x, run_setup(setup).result.x)
    shipped = export(name, "posix", tmp_path / "fw")
    outcome, link = hil.run(shipped, tmp_path / "fw")
    assert outcome.passed and len(link.telemetry) == outcome.result.t.size
