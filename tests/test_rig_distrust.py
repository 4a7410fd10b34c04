"""The host trusts no frame (issue 31): a board that lies at HELLO is refused with one line; during a run a frame
that does not fit is counted and dropped, a fault flag stops the run naming the fault, and the counts of what
went wrong are in the summary by name. The board is the twin behind a simulated clock, made to misbehave by
``SimulatedPort(tamper=...)``."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.rig import protocol
from pendulab.rig.board import Board, SimulatedClock, SimulatedPort
from pendulab.rig.host import run as run_host

SHIPPED = Path(experiment.__file__).parents[1] / "experiments" / "furuta-rig.toml"


@pytest.fixture(scope="module")
def setup():
    return experiment.build(SHIPPED)


def rig(setup, tamper=None, duration=0.5):
    """``(rows, summary, port)`` of a host run of ``duration`` s against the twin whose messages ``tamper`` edits."""
    clock = SimulatedClock()
    port = SimulatedPort(Board(setup, seed=0), clock, tamper=tamper)
    rows, summary = run_host(setup, port, duration, clock=clock)
    return rows, summary, port


def hello(**change):
    return lambda m: dataclasses.replace(m, **change) if isinstance(m, protocol.Hello) else m


@pytest.mark.parametrize("change, match", [
    ({"supply_voltage": 12.0}, r"the board's supply is 12 V, furuta-rig assumes 24 V \(\[actuator\] supply_voltage"),
    ({"counts_per_rev": (4096, 4096)}, r"the board counts \[4096, 4096\] per revolution, furuta-rig 8000"),
    ({"counts_per_rev": (8000, 8000, 8000)}, r"the board sends 3 encoder channels, furuta-rig measures 2"),
    ({"rate_hz": 500}, r"the board samples at 500 Hz, furuta-rig at 1000 Hz"),
    ({"supply_voltage": float("nan")}, r"HELLO supply_voltage = nan: must be a finite number > 0 V"),
])
def test_a_hello_that_does_not_fit_the_experiment_is_refused_in_one_line(setup, change, match):
    with pytest.raises(ConfigError, match=r"^--port SimulatedPort: " + match):
        rig(setup, hello(**change))


def test_a_board_that_takes_a_duty_gets_volts_over_its_supply(setup):
    rows, s, port = rig(setup, hello(input_kind="duty"))
    sent = np.array([m.value for m in port.received if isinstance(m, protocol.Command)])
    volts = np.array([r["command"][0] for r in rows])
    assert s["ended"] == "completed" and np.max(np.abs(sent)) <= 1.0
    assert np.allclose(sent, np.clip(volts / 24.0, -1, 1), rtol=1e-6) and np.max(np.abs(volts)) > 1.0


@pytest.mark.parametrize("channels", [0, 1, 3])
def test_a_measurement_with_another_channel_count_is_counted_and_dropped(setup, channels):
    def every_tenth(m):
        if isinstance(m, protocol.Measurement) and m.seq % 10 == 5:
            return dataclasses.replace(m, counts=(m.counts + (0, 0))[:channels])
        return m

    rows, s, _ = rig(setup, every_tenth)
    assert s["ended"] == "completed" and s["samples"] == 500
    assert s["rejected_frames"] == {f"MEASUREMENT with {channels} channels, HELLO announced 2": 50}
    assert s["dropped_measurements"] == 50 and all(r["lost"] for r in rows if r["k"] % 10 == 5)


def test_a_fault_flag_stops_the_run_with_the_fault_named(setup):
    def over_current_at_100(m):
        if isinstance(m, protocol.Measurement) and m.seq >= 100:
            return dataclasses.replace(m, faults=1 << 1)  # bit 1: fault code 2, over-current; no FAULT message
        return m

    rows, s, port = rig(setup, over_current_at_100)
    assert s["ended"] == "the board reports over-current at sample 100" and not s["success"]
    assert s["faults"] == {"over-current": 1} and s["watchdog_trips"] == 0 and len(rows) == 100
    assert port.stopped  # the host sent STOP


def test_a_sequence_that_goes_back_is_dropped_and_one_that_jumps_is_lost_samples(setup):
    sent = []

    def replay_and_skip(m):
        if not isinstance(m, protocol.Measurement):
            return m
        sent.append(m)
        if m.seq == 200:  # the board sends sample 150 again after 200
            return [m, sent[150]]
        return None if 300 <= m.seq < 305 else m  # and loses 300-304

    rows, s, _ = rig(setup, replay_and_skip)
    assert s["ended"] == "completed" and s["rejected_frames"] == {"MEASUREMENT whose sequence goes back": 1}
    assert s["dropped_measurements"] == 5 and [r["k"] for r in rows] == list(range(500))


def test_both_sides_number_their_messages_and_lost_commands_are_counted(setup):
    """The host's HELLO, COMMANDs and STOP count 0, 1, 2, …; the board's link loses 1 % of the commands
    ([link] drop_rate), and the host counts each one from the board's ``accepted`` echo."""
    rows, s, port = rig(setup, duration=2.0)
    commands = [m for m in port.received if isinstance(m, protocol.Command)]
    assert [m.seq for m in commands] == list(range(len(commands))) == [m.echo for m in commands]
    assert [m.seq for m in port.received if isinstance(m, protocol.Hello)] == [0]
    assert [m.seq for m in port.received if isinstance(m, protocol.Stop)] == [0]
    link = [r["command_lost"] for r in rows]
    assert s["lost_commands"] == sum(link) and 0.002 < s["lost_commands"] / len(rows) < 0.03
    assert s["watchdog_trips"] == 0 and s["faults"] == {}


junk = st.one_of(st.binary(max_size=40), st.builds(
    lambda kind, seq, body: protocol.HEADER.pack(protocol.VERSION, kind, seq, len(body)) + body,
    st.integers(0, 7), st.integers(0, 2**16 - 1), st.binary(max_size=30)))


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.integers(0, 499), junk), max_size=6), st.integers(0, 3))
def test_nothing_a_board_sends_makes_the_host_raise(setup, insertions, wrong_hello):
    """Random bytes and valid-CRC packets of any type and body, at random samples: the run ends with a
    summary (or a one-line ConfigError at HELLO), never with another exception."""
    at = dict(insertions)

    def tamper(m):
        if isinstance(m, protocol.Measurement) and m.seq in at:
            packet = at[m.seq]
            frame = b"\x00" + protocol.cobs_encode(packet + protocol.CRC.pack(protocol.crc16(packet))) + b"\x00"
            return [m, frame, packet]
        if isinstance(m, protocol.Hello) and wrong_hello:
            return dataclasses.replace(m, input_kind="duty") if wrong_hello == 1 else m
        return m

    try:
        rows, s, _ = rig(setup, tamper)
    except ConfigError as e:
        assert "\n" not in str(e)
        return
    assert s["samples"] == len(rows) and isinstance(s["rejected_frames"], dict)


def test_a_run_longer_than_the_experiments_input_table_is_refused_in_one_line():
    from pendulab.rig.host import HostLoop

    cfg = experiment.load(SHIPPED)
    cfg["simulation"]["duration"] = 3.0
    cfg["excitation"] = {"amplitude": 1.0, "f0": 0.5, "f1": 5.0, "t0": 0.0, "t1": 3.0}
    with pytest.raises(ConfigError, match=r"^--duration 10: longer than furuta-rig's \[simulation\] duration = 3 s, "
                                          r"over which its \[excitation\] is given"):
        HostLoop(experiment.build(cfg), 10.0)
    HostLoop(experiment.build(cfg), 3.0)  # as long as the table: fine
    short = HostLoop(experiment.build(cfg), 1.0)  # shorter: the head of the table
    assert short.loop.L.u_ff.shape == (1001, 1)


def test_a_port_that_is_not_a_terminal_or_is_taken_is_refused_in_one_line(tmp_path):
    from pendulab.rig.board import Pty
    from pendulab.rig.host import open_port

    (tmp_path / "file").write_text("")
    for path, match in (("/dev/null", "not a serial port"), (str(tmp_path / "file"), "not a serial port"),
                        (str(tmp_path / "nothing"), "no such device")):
        with pytest.raises(ConfigError, match=rf"^--port '{path}': {match}"):
            open_port(path, 115200)
    board = Pty()
    try:
        first = open_port(board.device, 115200)
        with pytest.raises(ConfigError, match=r"another program has it open .*one host per board"):
            open_port(board.device, 115200)
        first.close()
        open_port(board.device, 115200).close()  # free again once the first host let go
    finally:
        board.close()


def test_samples_lost_beyond_the_real_time_budget_fail_the_run(setup):
    """On time is the fraction of samples answered before their deadline: 5 % lost fails the default 99 %."""
    rows, s, _ = rig(setup, lambda m: None if isinstance(m, protocol.Measurement) and m.seq % 20 == 7 else m)
    assert s["ended"] == "completed" and s["on_time"] == pytest.approx(0.95) and s["on_time_limit"] == 0.99
    assert not s["success"]
    rows, s, _ = rig(setup, duration=2.0)  # long enough to settle within the final-deviation check
    assert s["success"] and s["on_time"] == 1.0 and s["achieved_rate_hz"] == pytest.approx(1000.0)
    assert s["late_samples"] == 0 and s["worst_gap_s"] == pytest.approx(0.001)


@pytest.mark.slow  # real time
def test_an_emulator_that_falls_behind_catches_up_as_a_plant_does(setup):
    """An emulator stalled for 30 ms every 100 reads (a loaded machine) at 1 kHz: it falls behind, but sample k
    stays at k dt of wall time (it catches up, counting its late samples) instead of stretching its schedule."""
    import time

    from pendulab.rig.board import serve

    class SlowLink:
        def __init__(self):
            self.sent, self.reads = False, 0

        def read(self, timeout):
            self.reads += 1
            time.sleep(0.03 if self.reads % 100 == 0 else max(timeout, 0.0))
            if not self.sent:
                self.sent = True
                return protocol.encode(protocol.Hello(1000, (8000, 8000)))
            return b""

        def write(self, data):
            pass

    start = time.perf_counter()
    counts = serve(Board(setup, seed=0), SlowLink(), stopped=lambda: time.perf_counter() - start > 1.0)
    assert counts["late_samples"] > 50 and counts["achieved_rate_hz"] > 900  # it kept the plant's time
    assert counts["lost_commands"] == counts["samples"] - 1  # no host answered


def test_a_rig_log_with_lost_samples_is_read_as_it_is(setup, tmp_path):
    """validate and identify read rig_log.csv with no column options: the applied input, and the lost
    measurements left out (counted) instead of refusing the log."""
    from pendulab.identification.logs import read_record, validate
    from pendulab.rig.host import write_log

    rows, s, _ = rig(setup, lambda m: None if isinstance(m, protocol.Measurement) and m.seq % 25 == 3 else m,
                     duration=1.0)
    write_log(rows, setup, tmp_path / "rig_log.csv")
    record = read_record(tmp_path / "rig_log.csv", setup.plant)
    assert s["dropped_measurements"] == 40 == int(record.missing.sum())
    assert np.array_equal(record.u[:, 0], [r["applied"][0] for r in rows])  # V_applied, not the command V
    v = validate(setup.plant, record, horizon=0.05)
    assert v.skipped == 40 and np.all(np.isfinite(v.fit)) and v.as_dict()["skipped_samples"] == 40
    text = (tmp_path / "rig_log.csv").read_text().splitlines()
    assert ",," in text[4]  # a lost sample's counts are empty cells: read as missing, not refused


def test_validate_tells_the_true_model_from_a_wrong_one_on_a_balancing_log(setup, tmp_path):
    """A balancing log cannot be replayed freely (the upright is unstable): with the defaults, validate predicts
    over 0.2 s from the model's own observer's estimate; the true set passes 70 %, a wrong one (lc2 +10 %,
    d2 ×4) fails."""
    from pendulab.identification.logs import AUTO_HORIZON, read_record, validate
    from pendulab.rig.host import write_log

    rows, s, _ = rig(setup, duration=5.0)
    write_log(rows, setup, tmp_path / "rig_log.csv")
    true = setup.plant
    values = true.params.values
    wrong = true.model.plant(true.params.with_values(lc2=1.1 * values["lc2"], d2=4 * values["d2"]))
    record = read_record(tmp_path / "rig_log.csv", true)
    right, other = (validate(p, record, estimate=True, auto=True) for p in (true, wrong))
    assert right.horizon == other.horizon == AUTO_HORIZON and right.starts == "observer" and "balancing" in right.why
    assert right.passed(70.0) and not other.passed(70.0)
    assert not validate(true, record, horizon=AUTO_HORIZON).passed(70.0)  # rates fitted from quantized angles


@pytest.mark.parametrize("change", ["", "on_drop = \"zero\"\n", "delay_samples = 3\n"])
def test_the_log_says_what_the_board_applied_through_pwm_and_lost_commands(setup, tmp_path, change):
    """``applied`` (the log's V_applied) is the input the board applied over each period: its PWM's
    quantization, and a command the board did not take (known from its echo) replaced by the one it held, or 0
    with on_drop = "zero", delay_samples − 1 samples later."""
    text = SHIPPED.read_text().replace("drop_rate = 0.01", "drop_rate = 0.05").replace("current_limit = 5.0\n", "")
    text = text.replace("delay_samples = 1\n", "") if "delay" in change else text
    text = text.replace("[link]\n", "[link]\n" + change) if "on_drop" in change else text.replace(
        "[actuator]\n", "[actuator]\n" + change)
    path = tmp_path / "rig.toml"
    path.write_text(text)
    s5 = experiment.build(path)
    clock = SimulatedClock()
    port = SimulatedPort(Board(s5, seed=3), clock)
    rows, s = run_host(s5, port, 1.0, clock=clock)
    assert s["lost_commands"] > 20
    board = np.array(port.applied)[: len(rows)]
    logged = np.array([r["applied"] for r in rows])
    assert np.array_equal(logged, board)
    assert len(np.unique(np.round(logged / (24.0 / 1024), 9) % 1)) == 1  # on the PWM's grid


IDENTIFY = SHIPPED.parent / "furuta-rig-identify.toml"
TRUE = {"Jm": 3e-5, "d1": 2e-3, "d2": 2.5e-4}  # the rig the logs come from: each 2-3× the unam2020 set's


@pytest.mark.slow  # 50 emulated runs and their identifications
def test_identifys_intervals_cover_the_truth_at_their_stated_rate(tmp_path):
    """50 logs of furuta-rig-identify through the emulated rig (PWM, encoders, lost commands), each of a plant
    drawn ±40 % around TRUE with its own PRBS: identify, started from the unam2020 set, puts the truth inside
    its 95 % intervals about 95 % of the time, and its standard errors are the errors' spread."""
    from pendulab.identification.logs import identify, read_record
    from pendulab.rig.host import write_log

    nominal = experiment.build(IDENTIFY).plant
    z = []
    for i in range(50):
        rng = np.random.default_rng(1000 + i)
        true = {n: v * rng.uniform(0.6, 1.4) for n, v in TRUE.items()}
        cfg = experiment.load(IDENTIFY)
        cfg["model"]["parameters"] = true
        cfg["excitation"]["seed"] = i
        setup = experiment.build(cfg)
        clock = SimulatedClock()
        rows, s = run_host(setup, SimulatedPort(Board(setup, seed=i), clock), 4.0, clock=clock)
        write_log(rows, setup, tmp_path / "rig_log.csv")
        res = identify(nominal, read_record(tmp_path / "rig_log.csv", nominal), tuple(TRUE))
        assert res.warnings == [] and s["lost_commands"] > 0
        z.append([(v - true[n]) / (c / 1.959963984540054) for n, v, c in zip(res.names, res.values, res.ci95)])
    z = np.array(z)
    covered = np.mean(np.abs(z) < 1.959963984540054, axis=0)
    assert np.all(covered >= 0.86), dict(zip(TRUE, covered))  # 43 of 50: below it, p < 2 % for a true 95 %
    assert np.all((np.std(z, axis=0) > 0.5) & (np.std(z, axis=0) < 1.5)), np.std(z, axis=0)


@pytest.mark.slow  # two emulated runs, three fits
def test_identify_warns_on_a_balancing_log_and_proposes_an_excitation_that_determines_it(setup, tmp_path):
    """On a balancing log the fitted replay cannot follow the log, which identify says (--strict: exit 1);
    --propose writes an open-loop experiment whose emulated log determines the parameter to 0.1 %."""
    import json

    import tomli_w

    from pendulab.identification.logs import identify, propose_excitation, read_record
    from pendulab.rig.host import write_log
    from test_cli import cli

    def emulate(cfg, seconds, path):
        cfg["model"]["parameters"] = {"d1": 2e-3}  # the rig's arm has twice the set's friction
        s = experiment.build(cfg)
        clock = SimulatedClock()
        rows, _ = run_host(s, SimulatedPort(Board(s, seed=0), clock), seconds, clock=clock)
        write_log(rows, s, path)
        return path

    balancing = emulate(experiment.load(SHIPPED), 3.0, tmp_path / "balancing.csv")
    out = cli("identify", "furuta", str(balancing), "--fit", "d1", "--strict", "--propose",
              str(tmp_path / "excite.toml"), "--json", check=False)
    said = "".join(out.stderr.split())  # as printed, wrapped anywhere
    assert out.returncode == 1 and "warning:thefittedmodel'sreplaydoesnotfollowthelog" in said
    assert "".join(f"wrote {tmp_path / 'excite.toml'}: Proposed by `pendulab identify furuta` to determine d1".split()) \
        in said
    proposed = experiment.load(tmp_path / "excite.toml")
    assert proposed["excitation"]["type"] == "prbs" and json.loads(out.stdout)["warnings"]
    plant = setup.plant
    assert tomli_w.dumps(propose_excitation(plant, ("d1",), 8.0)) == (tmp_path / "excite.toml").read_text()
    log = emulate(proposed, 8.0, tmp_path / "excited.csv")
    res = identify(plant, read_record(log, plant), ("d1",))
    assert abs(res.values[0] - 2e-3) < 1e-3 * 2e-3 and res.ci95[0] < 1e-2 * 2e-3 and res.warnings == []  # to 0.1 %


def test_a_board_that_runs_its_controller_is_supervised_and_logged(setup, tmp_path):
    """rig run --mode board: the board (here the twin running the exported C) decides; the host starts the run,
    logs each TELEMETRY (outputs, estimate), counts a lost one, and stops it; nothing is commanded."""
    from pendulab.export import export_c
    from pendulab.export.sil import CLibrary
    from pendulab.identification.logs import read_record
    from pendulab.rig.host import write_log

    export_c(setup, real="float").write(tmp_path / "c")
    lib = CLibrary(tmp_path / "c")
    clock = SimulatedClock()
    drop = lambda m: None if isinstance(m, protocol.Telemetry) and m.seq == 500 else m  # noqa: E731
    port = SimulatedPort(Board(setup, seed=0), clock, tamper=drop, controller=lib)
    rows, s = run_host(setup, port, 3.0, clock=clock, board=True)
    assert s["ended"] == "completed" and s["samples"] == 3000 and s["success"], s
    assert s["dropped_measurements"] == 1 and not any(isinstance(m, protocol.Command) for m in port.received)
    assert rows[10]["xhat"].shape == (4,) and np.isnan(rows[500]["xhat"]).all()
    write_log(rows, setup, tmp_path / "rig_log.csv")
    record = read_record(tmp_path / "rig_log.csv", setup.plant)
    assert int(record.missing.sum()) == 1 and np.array_equal(record.u[:, 0], [r["applied"][0] for r in rows])


def test_a_board_is_sent_the_experiments_parameters_before_the_run(setup, tmp_path):
    """rig run --mode board re-tunes the board between runs: the twin runs furuta-rig's exported C, the
    experiment asks for other LQR weights; the host sends its parameters (the same code: HELLO's code id
    matches) and the run is, to the bit, the one of a board flashed with that experiment's own export. A board
    of another controller (a swing-up) is refused with one line before anything runs."""
    from pendulab.errors import ConfigError
    from pendulab.export import export_c
    from pendulab.export.sil import CLibrary

    cfg = experiment.load(SHIPPED)
    cfg["controller"]["Q"] = "100*diag(50, 25, 2, 1)"
    retuned = experiment.build(cfg)
    export_c(setup, real="float").write(tmp_path / "flashed")
    export_c(retuned, real="float").write(tmp_path / "own")

    def run(folder):
        clock = SimulatedClock()
        port = SimulatedPort(Board(retuned, seed=0), clock, controller=CLibrary(tmp_path / folder))
        return run_host(retuned, port, 1.0, clock=clock, board=True)

    (rows, s), (own, s_own) = run("flashed"), run("own")
    assert s["parameters"]["sent"] == s_own["parameters"]["sent"] == 35 and s["success"]
    assert all(np.array_equal(a["applied"], b["applied"]) and np.array_equal(a["xhat"], b["xhat"])
               for a, b in zip(rows, own)) and len(rows) == 1000
    export_c(experiment.build("furuta-swingup"), real="float").write(tmp_path / "swingup")
    with pytest.raises(ConfigError, match=r"the board runs controller code [0-9A-F]{8} \(48 parameters\), "
                                          r"furuta-rig exports [0-9A-F]{8} \(35\): they differ beyond"):
        run("swingup")
    clock = SimulatedClock()
    with pytest.raises(ConfigError, match=r"the board runs no controller \(its HELLO announces none\)"):
        run_host(retuned, SimulatedPort(Board(retuned, seed=0), clock), 1.0, clock=clock, board=True)


def test_ctrl_c_before_the_run_began_is_an_interrupted_run(setup, tmp_path):
    """Ctrl-C while the host waits for HELLO or sends the board its parameters ends as an interrupted run with no
    sample (rig run then exits 130), not as a board that did not answer."""
    from pendulab.export import export_c
    from pendulab.export.sil import CLibrary

    export_c(setup, real="float").write(tmp_path / "c")
    for board, controller in ((False, None), (True, CLibrary(tmp_path / "c"))):
        clock = SimulatedClock()
        port = SimulatedPort(Board(setup, seed=0), clock, controller=controller)
        if board:  # Ctrl-C once the first PARAMETERS is sent: while the host waits for its TAKEN
            stopped = lambda: any(isinstance(m, protocol.Parameters) for m in port.received)  # noqa: E731
        else:  # Ctrl-C at once: while the host waits for HELLO
            stopped = lambda: True  # noqa: E731
        rows, s = run_host(setup, port, 1.0, clock=clock, board=board, stopped=stopped)
        assert rows == [] and s["ended"] == "interrupted" and s["samples"] == 0
        assert not any(isinstance(m, protocol.Hello) for m in port.received)  # the run was never started
