"""The way onto a rig without hardware: `pendulab rig emulate` (the twin as a board behind a pty) and
`pendulab rig run` (the host loop), end to end; the watchdog; the errors a host meets.

Real time is tested on a simulated clock (the board behind a :class:`SimulatedPort`): the host meets every
deadline, a link is lost after exactly sample k, a watchdog trips exactly its samples after the last command,
whatever the machine's load. The same runs in real time, against `pendulab rig emulate` in its own process,
are slow tests with bounds a loaded machine keeps."""

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_cli import cli

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.io.records import read_columns
from pendulab.rig import protocol
from pendulab.rig.board import Board, Pty, SimulatedClock, SimulatedPort
from pendulab.rig.host import HostLoop, run as run_host, write_log
from pendulab.sim import simulate

SHIPPED = Path(experiment.__file__).parents[1] / "experiments" / "furuta-rig.toml"


@pytest.fixture(scope="module")
def rig200(tmp_path_factory):
    """furuta-rig at 200 Hz (a 40-sample watchdog, 0.2 s): real time that a loaded test machine keeps (the
    emulator keeps the plant's time when it falls behind, so its catch-up can starve the watchdog briefly)."""
    text = SHIPPED.read_text().replace("sample_rate = 1000.0", "sample_rate = 200.0").replace(
        "watchdog_samples = 20", "watchdog_samples = 40").replace('name = "furuta-rig"', 'name = "furuta-rig-200"')
    path = tmp_path_factory.mktemp("rig") / "furuta-rig-200.toml"
    path.write_text(text)
    return path


def host_variant(name, tmp_path, extra=""):
    """Shipped experiment ``name`` without what only the board knows (a lost command, the motor's current and
    deadband), its input delayed one sample at least (a board applies a command at its next sample), plus
    ``extra`` lines. The PWM's quantization stays: the host knows what the bridge makes of a command."""
    text = (SHIPPED.parent / f"{name}.toml").read_text()
    text = re.sub(r"\n\[link\][^\[]*", "\n", text)
    text = re.sub(r"\n(current_limit|deadband) = [^\n]*", "", text)
    if "delay_samples" not in text.partition("[actuator]")[2].partition("\n[")[0]:
        text = text.replace("[actuator]\n", "[actuator]\ndelay_samples = 1\n")
    path = tmp_path / f"{name}-host.toml"
    path.write_text(re.sub(r"(\n\[observer\]\n)", r"\1" + extra, text))
    return path


@pytest.mark.parametrize("name", ["furuta-rig", pytest.param("furuta-delay", marks=pytest.mark.slow),
                                  pytest.param("furuta-swingup", marks=pytest.mark.slow),
                                  pytest.param("cartpole-swingup", marks=pytest.mark.slow),
                                  pytest.param("reaction-wheel-swingup", marks=pytest.mark.slow),
                                  pytest.param("fivebar-compound-pfl-observer", marks=pytest.mark.slow)])
def test_host_decides_as_the_compiled_simulation_to_the_bit(name, tmp_path):
    """Fed the measurements of a compiled rollout, the host sends the commands the rollout applied (one sample
    or more later, through the board's PWM) and ends on its estimate: Luenberger, predictor, swing-up supervisor, model copy and PFL."""
    setup = experiment.build(host_variant(name, tmp_path))
    run = simulate(setup.plant, setup.x0, seed=setup.seed, **setup.loop)
    host = HostLoop(setup)
    commands = np.array([host.step(y) for y in run.y])
    applied = commands if host.bridge is None else host.bridge.applied(commands)  # as the PWM makes them
    assert np.array_equal(applied[: -host.delay], run.u[host.delay:])
    assert np.array_equal(host.estimate, run.xhat[-1])
    host.reset()
    assert np.array_equal(host.step(run.y[0]), commands[0])
    with pytest.raises(ConfigError, match=f"needs {run.y.shape[1]} values"):
        host.step([0.0])
    host.k = run.y.shape[0]
    with pytest.raises(ConfigError, match=f"past the {run.y.shape[0] - 1} periods"):
        host.step(run.y[0])


def test_host_refuses_an_observer_that_reads_the_plant(tmp_path):
    for extra in ('model_at = "plant"\n', "continuous = true\n"):
        path = host_variant("fivebar-compound-pfl-observer", tmp_path, extra)
        with pytest.raises(ConfigError, match="reads the plant's true state"):
            HostLoop(experiment.build(path))


def emulator(config, *args):
    """Start `pendulab rig emulate CONFIG --pty`; returns the process and the device it prints first."""
    proc = subprocess.Popen([sys.executable, "-m", "pendulab.cli", "rig", "emulate", str(config), "--pty", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ)
    line = proc.stdout.readline().split()
    assert line and line[0] == "device", proc.stderr.read()
    return proc, line[1]


def simulated(config, lose_after=None):
    """The experiment's board behind a port on a simulated clock."""
    clock = SimulatedClock()
    return SimulatedPort(Board(experiment.build(config), seed=0), clock, lose_after), clock


def test_host_balances_the_simulated_rig_and_its_log_replays(tmp_path):
    """furuta-rig at its 1 kHz on a simulated clock: every sample answered in time, the log replays to the bit."""
    port, clock = simulated(SHIPPED)
    setup = experiment.build(SHIPPED)
    rows, s = run_host(setup, port, 2.0, clock=clock)
    assert s["ended"] == "completed" and s["success"] and s["samples"] == 2000
    assert s["deadline_misses"] == 0 and s["dropped_measurements"] == 0 and s["watchdog_trips"] == 0
    assert port.stopped  # the host ended with STOP
    write_log(rows, setup, tmp_path / "rig_log.csv")
    log = read_columns(tmp_path / "rig_log.csv")
    assert log["k"].size == 2000 and np.all(np.diff(log["k"]) == 1)
    host = HostLoop(setup, 2.0)  # the decisions again, offline, from the logged measurements
    again = np.array([host.step([q1, q2])[0] for q1, q2 in zip(log["q1_meas"], log["q2_meas"])])
    assert np.array_equal(again, log["V"])


def test_a_link_lost_after_sample_k_ends_the_run_with_k_samples_logged():
    port, clock = simulated(SHIPPED, lose_after=150)
    rows, s = run_host(experiment.build(SHIPPED), port, 2.0, clock=clock)
    assert s["ended"].startswith("link lost: no measurement") and "after sample 149" in s["ended"]
    assert len(rows) == s["samples"] == 150 and not s["success"]
    port, clock = simulated(SHIPPED, lose_after=0)  # nothing after the HELLO: a legitimate log of no samples
    rows, s = run_host(experiment.build(SHIPPED), port, 2.0, clock=clock)
    assert s["ended"].startswith("link lost") and rows == [] and s["samples"] == 0


def test_the_board_trips_its_watchdog_exactly_when_the_host_goes_quiet():
    """A host that answers five measurements, then nothing: FAULT, and the flag, the watchdog's 20 samples later."""
    port, clock = simulated(SHIPPED)
    decoder, got, answered = protocol.Decoder(), [], []
    port.write(protocol.encode(protocol.Hello(1000, (8000, 8000))))
    while not any(isinstance(m, protocol.Fault) for m in got) and clock.now < 1.0:
        port.timeout = 0.002
        for m in decoder.feed(port.read(4096)):
            got.append(m)
            if isinstance(m, protocol.Measurement) and len(answered) < 5:
                port.write(protocol.encode(protocol.Command(1.0, m.seq)))
                answered.append(m.seq)
    fault = next(m for m in got if isinstance(m, protocol.Fault))
    assert fault.code == 1 and fault.seq == 0  # the board's first FAULT
    flagged = [m.seq for m in got if isinstance(m, protocol.Measurement) and m.faults & 1]
    assert flagged[0] == answered[-1] + 1 + 20 and flagged == list(range(flagged[0], flagged[-1] + 1))
    measured = [m for m in got if isinstance(m, protocol.Measurement)]
    assert [m.accepted for m in measured[1:6]] == answered[:5]  # each took the answer to the one before
    assert all(m.accepted == protocol.NONE for m in measured[6:])


def test_the_host_refuses_a_board_at_another_rate(rig200):
    port, clock = simulated(rig200)
    with pytest.raises(ConfigError, match="the board samples at 200 Hz, furuta-rig at 1000 Hz"):
        run_host(experiment.build(SHIPPED), port, 1.0, clock=clock)


@pytest.mark.slow
def test_host_balances_the_emulated_rig_and_its_log_replays(rig200, tmp_path):
    proc, device = emulator(rig200)
    try:
        out = cli("rig", "run", str(rig200), "--port", device, "--duration", "3", "--out", str(tmp_path / "run"),
                  "--json", check=False)
    finally:
        proc.wait(timeout=20)
    s = json.loads(out.stdout)
    for key in ("samples", "deadline_misses", "dropped_measurements", "lost_commands", "watchdog_trips",
                "final_deviation", "success", "on_time", "achieved_rate_hz", "late_samples", "worst_gap_s"):
        assert key in s
    if s["on_time"] >= s["on_time_limit"] and s["ended"] == "completed":  # real time held: it balances
        assert s["success"] and s["samples"] == 600 and s["watchdog_trips"] == 0 and out.returncode == 0, json.dumps(s)
    else:  # a loaded machine lost real time: the summary says so, and the run fails (no slow motion)
        assert not s["success"] and out.returncode == 1
    assert "commands" in proc.stderr.read()  # the emulator ends on the host's STOP with its counts
    log = read_columns(tmp_path / "run" / "rig_log.csv")
    assert log["k"].size == s["samples"] and np.all(np.diff(log["k"]) == 1)
    host = HostLoop(experiment.build(rig200))  # the decisions again, offline, from the logged measurements
    again = np.array([host.step([q1, q2])[0] for q1, q2 in zip(log["q1_meas"], log["q2_meas"])])
    assert np.allclose(again, log["V"], rtol=0, atol=1e-12)


def test_watchdog_zeroes_the_voltage_and_latches():
    board = Board(experiment.build("furuta-rig"), seed=3)
    for _ in range(50):
        board.sample(5.0, 0)
    volts = [board.sample(None, 0)[1][0] for _ in range(30)]
    assert np.all(np.array(volts[20:]) == 0.0) and board.fault  # within watchdog_samples = 20 of the last command
    assert board.sample(5.0, 0)[1][0] == 0.0  # latched: a new command does not clear it
    m = board.sample(5.0, 0)[0]
    assert m.faults & 1 and len(m.counts) == 2


@pytest.mark.slow
def test_host_exits_with_the_fault_when_it_stops_answering(rig200, tmp_path):
    """A host that goes quiet: the board trips its watchdog, says FAULT, and the next host hears it."""
    import serial

    proc, device = emulator(rig200)
    try:
        port = serial.Serial(device, timeout=0.002)
        dec, got, answered, seen = protocol.Decoder(), [], 0, 0
        deadline = time.time() + 10
        while not any(isinstance(m, protocol.Fault) for m in got) and time.time() < deadline:
            msgs = dec.feed(port.read(max(port.in_waiting, 1)))
            got += msgs
            if any(isinstance(m, protocol.Hello) for m in msgs) and answered == 0:
                port.write(protocol.encode(protocol.Hello(200, (8000, 8000))))
            for m in msgs:
                if isinstance(m, protocol.Measurement) and answered < 5:
                    port.write(protocol.encode(protocol.Command(1.0, m.seq)))
                    answered, seen = answered + 1, max(m.seq for m in msgs if isinstance(m, protocol.Measurement))
        fault = next(m for m in got if isinstance(m, protocol.Fault))
        flagged = [m for m in got if isinstance(m, protocol.Measurement) and m.faults & 1]
        assert fault.code == 1 and fault.seq == 0  # the board's first FAULT
        assert flagged and 39 <= min(m.seq for m in flagged) - seen <= 40 + 3  # 40 samples after the last command
        port.write(protocol.encode(protocol.Stop()))
        port.close()
        assert proc.wait(timeout=20) == 0
    finally:
        proc.terminate()


def test_host_says_what_is_wrong_with_the_port(tmp_path):
    r = cli("rig", "run", "furuta-rig", "--port", "/dev/does-not-exist", "--duration", "1", "--out",
            str(tmp_path / "a"), check=False)
    assert r.returncode == 2 and "/dev/does-not-exist" in r.stderr and not (tmp_path / "a").exists()
    other = Pty()  # a peer that speaks the next version
    frame = protocol.encode(protocol.Hello(1000, (8000, 8000)))
    packet = bytearray(protocol.cobs_decode(frame[1:-1])[:-2])
    packet[0] = protocol.VERSION + 1
    bad = b"\x00" + protocol.cobs_encode(bytes(packet) + protocol.CRC.pack(protocol.crc16(bytes(packet)))) + b"\x00"
    announcing = threading.Event()

    def announce():  # as a board does, until answered (pyserial empties the input when it opens the port)
        while not announcing.wait(0.05):
            other.write(bad)

    thread = threading.Thread(target=announce)
    thread.start()
    try:
        r = cli("rig", "run", "furuta-rig", "--port", other.device, "--duration", "1", "--out", str(tmp_path / "c"),
                check=False)
    finally:
        announcing.set()
        thread.join()
        other.close()
    assert r.returncode == 2 and "another protocol version" in r.stderr
    for args, match in ((["--duration", "nan"], "--duration nan"), (["--duration", "-1"], "--duration -1"),
                        (["--duration", "1", "--baud", "0"], "--baud 0")):
        r = cli("rig", "run", "furuta-rig", "--port", "/dev/null", *args, "--out", str(tmp_path / "d"), check=False)
        assert r.returncode == 2 and match in r.stderr


@pytest.mark.slow
def test_the_emulator_at_another_rate_is_refused_with_one_line(rig200, tmp_path):
    proc, device = emulator(rig200)  # a 200 Hz board, a 1 kHz experiment
    try:
        r = cli("rig", "run", "furuta-rig", "--port", device, "--duration", "1", "--out", str(tmp_path / "b"),
                check=False)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert r.returncode == 2 and "samples at 200 Hz, furuta-rig at 1000 Hz" in r.stderr


@pytest.mark.slow
def test_host_reports_a_lost_link_and_keeps_the_log(rig200, tmp_path):
    proc, device = emulator(rig200)

    def kill_when_running():  # the board goes away mid-run: 1 s after the host connected
        for line in proc.stderr:
            if "host connected" in line:
                time.sleep(1.0)
                break
        proc.kill()

    threading.Thread(target=kill_when_running).start()
    r = cli("rig", "run", str(rig200), "--port", device, "--duration", "10", "--out", str(tmp_path / "run"),
            check=False)
    proc.wait(timeout=20)
    assert r.returncode == 1 and "link lost" in r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    log = read_columns(tmp_path / "run" / "rig_log.csv")
    # on a loaded machine the board may be gone before the first sample: a log of no rows is a good one too
    assert s["ended"].startswith("link lost") and not s["success"] and log["k"].size == s["samples"]


@pytest.mark.slow
def test_a_run_that_fails_its_check_exits_1_as_simulate_does(rig200, tmp_path):
    strict = tmp_path / "strict.toml"
    strict.write_text(rig200.read_text().replace("final_deviation_below = 0.0175", "final_deviation_below = 1e-12"))
    proc, device = emulator(strict)
    try:
        out = cli("rig", "run", str(strict), "--port", device, "--duration", "1", "--out", str(tmp_path / "run"),
                  check=False)
    finally:
        proc.wait(timeout=20)
    assert out.returncode == 1 and "the run failed its check: final deviation" in out.stderr
    assert (tmp_path / "run" / "rig_log.csv").exists() and (tmp_path / "run" / "summary.json").exists()
