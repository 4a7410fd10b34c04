"""Property-based tests (hypothesis) of every file format: experiment, parameter and mechanism files, CSV logs.

Each input either works, and then what it gave is admissible (finite numbers, every declared rule held),
or fails with the error class of its kind and one line that begins with the entry as the user wrote it
(``simulation.duration = ...: rule``; in a file given by path, ``FILE: parameters.m2.unit = ...``). A
small budget runs in the normal suite; ``-m slow`` runs a larger one, with whole simulations through the
CLI, which must never leave a half-written output folder.
"""

import copy
import json
import math
import re
import tomllib

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings, strategies as st
from test_cli import cli

from pendulab import experiment
from pendulab.errors import ConfigError, DesignError, EquilibriumError, ModelError, ParameterError, PendulabError
from pendulab.io.config import UNBOUNDED, NUMBER, Key, read_toml
from pendulab.io.matrices import parse_matrix
from pendulab.io.outputs import MANIFEST
from pendulab.io.records import check_record, read_columns
from pendulab.systems import load_mechanism, resolve

FAST = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
SLOW = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)

SCHEMA = experiment.schema.EXPERIMENT
TABLES = {t: k.type for t, k in SCHEMA.items() if isinstance(k.type, dict)}
ENTRIES = {f"{t}.{key}": k for t, decl in TABLES.items() for key, k in decl.items()}
BASES = ["furuta-lqr", "furuta-observer", "fivebar-observer", "fivebar-spherical-pfl", "furuta-swingup",
         "cartpole-lqr", "furuta-delay", "furuta-rig"]
HOSTILE = [math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -1e-300, 1e-9, 0.5, 2.5, 3, 1e300, 10**12]
WORDS = ["", "x", "rad", "deg", "lqr", "none", "upright", "estimate", "q1", "nan", "furuta", "unam2020"]
FILE_ERRORS = (ConfigError, ParameterError, ModelError, DesignError, EquilibriumError)
MODEL_PROBLEM = r"(LQR|discrete LQR|pole placement|\(A, B\) is not controllable|the mass matrix of)"  # no one entry

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12),
                    st.sampled_from(HOSTILE))
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                      st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)


def one_line(e: Exception) -> str:
    msg = str(e)
    assert msg and "\n" not in msg and "Traceback" not in msg, msg
    return msg


def entry_named(msg: str) -> str | None:
    """The declared experiment entry (``table`` or ``table.key``) a message begins with, else None."""
    m = re.match(r"\[?([A-Za-z_]\w*)(?:\.(\w+))?", msg)
    if m is None or m[1] not in SCHEMA:
        return None
    return f"{m[1]}.{m[2]}" if m[2] and f"{m[1]}.{m[2]}" in ENTRIES else m[1]


def in_type(k: Key):
    """Hostile values of an entry's own type: NaN, ±inf, 0, negatives, huge; names that exist elsewhere."""
    t = k.type
    if isinstance(t, tuple):
        return st.one_of(*(in_type(Key(x, "")) for x in t))
    return {bool: st.booleans(), str: st.sampled_from(WORDS), int: st.sampled_from([0, -1, 1, 2, 3, 10**12, 2**63]),
            NUMBER: st.sampled_from(HOSTILE), list: st.lists(st.sampled_from([*HOSTILE, 1.0]), max_size=6)
            }.get(t, st.just({}))


@st.composite
def one_entry_changed(draw):
    """A shipped experiment with one declared entry set to a hostile value of its own type (or of another),
    or a key misspelt, or an entry removed: ``(cfg, how, field, value)``."""
    cfg = copy.deepcopy(experiment.load(draw(st.sampled_from(BASES))))
    field = draw(st.sampled_from(sorted(ENTRIES)))
    table, key = field.split(".")
    how = draw(st.sampled_from(["value", "value", "value", "type", "typo", "remove"]))
    value = draw(in_type(ENTRIES[field]) if how == "value" else values)
    if how == "remove":
        if key not in cfg.get(table, {}):
            how = "value"
        else:
            del cfg[table][key]
    if how == "typo":
        key, field = key + "x", f"{table}.{key}x"
    if how != "remove":
        cfg.setdefault(table, {})[key] = value
    return cfg, how, field, value


def build(cfg):
    return experiment.build(experiment.runner.validate(cfg, SCHEMA))


@FAST
@given(one_entry_changed())
def test_one_changed_entry_builds_admissibly_or_is_named(change):
    """An error begins with the entry changed, or with one the file holds that the change made wrong (a model
    option that changes the state count names initial_state). A build that succeeds held every rule."""
    cfg, how, field, value = change
    table, key = field.split(".")
    try:
        setup = build(cfg)
    except FILE_ERRORS as e:
        msg = one_line(e)
        if how == "typo":
            assert msg.startswith(f"{table}: unknown key {key!r}"), msg
            return
        named = entry_named(msg)
        if named is None and isinstance(e, (DesignError, EquilibriumError)):  # what the values make of the model
            assert re.match(MODEL_PROBLEM, msg), f"{field} = {value!r}: {msg}"
            return
        assert named is not None, f"{field} = {value!r}: {msg}"
        written = {f"{t}.{k}" for t, d in cfg.items() if isinstance(d, dict) for k in d} | set(cfg)
        assert named in written or named == field, f"{field} = {value!r}: {msg}"
        return
    assert how != "typo", f"{field}: a misspelt key was accepted"
    k = ENTRIES[field]
    if how != "remove" and isinstance(value, (int, float)) and not isinstance(value, bool):
        assert math.isfinite(value) or field in UNBOUNDED, f"{field} = {value!r} accepted"
        assert k.rule is None or k.rule.ok(value), f"{field} = {value!r} accepted against {k.rule.text}"
    loop = setup.loop
    assert 0 < loop["dt"] < math.inf and 0 < loop["duration"] < math.inf
    assert setup.x0.shape == (setup.plant.nx,) and np.all(np.isfinite(setup.x0))


@st.composite
def experiment_files(draw):
    """A shipped experiment with 1-3 entries replaced, added or removed, by any value at all."""
    cfg = copy.deepcopy(experiment.load(draw(st.sampled_from(BASES))))
    for _ in range(draw(st.integers(1, 3))):
        keys = [(t, k) for t, entries in cfg.items() if isinstance(entries, dict) for k in entries]
        how = draw(st.sampled_from(["replace", "replace", "add", "remove", "table"]))
        if how == "replace" and keys:
            table, key = draw(st.sampled_from(keys))
            cfg[table][key] = draw(values)
        elif how == "add":
            table = draw(st.sampled_from([*cfg, "sensors", "actuator", "observer"]))
            if isinstance(cfg.get(table, {}), dict):
                cfg.setdefault(table, {})[draw(st.sampled_from(["noise_std", "limit", "delay_samples",
                                                                  "encoder_ppr", "u_min", "record_every",
                                                                  "substeps", "perturbation", "typo"]))] = draw(values)
        elif how == "remove" and keys:
            table, key = draw(st.sampled_from(keys))
            del cfg[table][key]
        else:
            cfg[draw(st.text(max_size=6))] = draw(values)
    return cfg


@FAST
@given(experiment_files())
def test_experiment_files_build_or_name_a_declared_entry(cfg):
    try:
        build(cfg)
    except FILE_ERRORS as e:
        msg = one_line(e)
        assert entry_named(msg) is not None or msg.startswith("config: unknown key") or re.match(MODEL_PROBLEM, msg), msg


matrix_text = st.one_of(
    st.text(max_size=20),
    st.builds(lambda f, xs, s: f"{s}diag({', '.join(xs)})" if f else f"[{', '.join(xs)}]",
              st.booleans(), st.lists(st.one_of(st.sampled_from(["1", "nan", "inf", "-inf", "1e400", "-3", "0", "x",
                                                                 "1,", "()"]),
                                                st.floats().map(repr)), max_size=6),
              st.sampled_from(["", "2*", "nan*", "-1*", "1e308*", "a*"])),
)


@FAST
@given(matrix_text, st.integers(1, 5))
def test_matrix_expressions_parse_to_finite_matrices_or_fail(text, n):
    try:
        M = parse_matrix(text, n, "--Q")
    except ConfigError as e:
        assert one_line(e).startswith("--Q"), str(e)
        return
    assert M.shape == (n, n) and np.all(np.isfinite(M))


@FAST
@given(st.dictionaries(st.sampled_from(["m1", "m2", "L1", "l2", "Jm", "R", "km", "g", "bogus", "Iyy1", "b1"]),
                       numbers, min_size=1, max_size=4))
def test_parameter_overrides_build_or_name_the_parameter(over):
    cfg = copy.deepcopy(experiment.load("furuta-lqr"))
    cfg["model"]["parameters"] = over
    try:
        setup = build(cfg)
    except (ConfigError, ParameterError) as e:
        msg = one_line(e)
        assert msg.startswith("model.parameters") or any(msg.startswith(f"{k} = ") for k in over), msg
        return
    except (DesignError, EquilibriumError) as e:  # values no design works with (a 1e11 kg arm): the model says why
        assert re.search(r"is what leaves it so|out of scale|moves no mass", one_line(e)), str(e)
        return
    for k, v in over.items():
        assert setup.plant.params.values[k] == v and math.isfinite(v)


@FAST
@given(st.text(max_size=200))
def test_toml_text_reads_or_names_the_file(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("toml") / "x.toml"
    path.write_text(text)
    try:
        data = read_toml(path)
    except ConfigError as e:
        assert one_line(e).startswith(str(path)), str(e)
        return
    try:
        build(data)
    except FILE_ERRORS as e:
        msg = one_line(e)
        assert entry_named(msg) is not None or msg.startswith("config: unknown key"), msg


# --- parameter files: `pendulab params furuta --set unam2020 --toml`, changed ---------------------------------

PARAMETER_SET = tomllib.loads(cli("params", "furuta", "--set", "unam2020", "--toml").stdout)
PARAMETERS = sorted(PARAMETER_SET["parameters"])


@st.composite
def parameter_files(draw):
    """The thesis's set with one entry changed: a value, a unit, a parameter removed or unknown, a top-level key."""
    data = copy.deepcopy(PARAMETER_SET)
    name = draw(st.sampled_from(PARAMETERS))
    how = draw(st.sampled_from(["value", "value", "unit", "remove", "unknown", "top"]))
    if how == "value":
        data["parameters"][name]["value"] = draw(st.one_of(st.sampled_from(HOSTILE), scalars))
    elif how == "unit":
        data["parameters"][name]["unit"] = draw(st.sampled_from(["", "kg", "m", "g", "rad"]))
    elif how == "remove":
        del data["parameters"][name]
    elif how == "unknown":
        data["parameters"][name + "x"] = {"value": 1.0, "unit": "kg"}
    else:
        data[draw(st.sampled_from(["variant", "description", "base", "typo"]))] = draw(scalars)
    return data, how, name


@FAST
@given(parameter_files())
def test_parameter_files_load_admissibly_or_name_the_entry(tmp_path_factory, change):
    data, how, name = change
    path = tmp_path_factory.mktemp("set") / "mine.toml"
    path.write_text(tomli_w.dumps(data))
    try:
        plant = resolve("furuta", str(path))
    except (ConfigError, ParameterError, ModelError) as e:
        msg = one_line(e)
        assert msg.startswith((f"--set = {str(path)!r}: ", str(path))), msg
        rest = msg.removeprefix(f"--set = {str(path)!r}: ").removeprefix(f"{path}: ")
        unknown = re.match(r"(?:parameters: )?unknown key '(\w+)'", rest)
        said = unknown[1] if unknown else re.match(r"(?:parameters\.)?(\w+)", rest)[1]
        assert said in {*PARAMETERS, name + "x", "variant", "description", "base", "typo"}, msg
        if how in ("value", "unit", "remove"):
            assert name in msg, msg
        return
    assert how not in ("unknown", "remove") or name not in plant.model.compiled.param_names, f"{how} {name} accepted"
    assert np.all(np.isfinite(plant.p))


# --- mechanism files: `pendulab models --show cartpole`, changed --------------------------------------------

MECHANISM = tomllib.loads(cli("models", "--show", "cartpole").stdout)
BARTO = cli("params", "cartpole", "--set", "barto1983", "--toml").stdout
EXPRESSIONS = ["mc", "2*l", "-mp", "0", "nan", "mc*", "theta", "x", "1e400", "sqrt(-1)", ""]


@st.composite
def mechanism_files(draw):
    """The cart-pole with one entry changed: a joint, body or point field, a table repeated, a top-level key."""
    data = copy.deepcopy(MECHANISM)
    table = draw(st.sampled_from(["joints", "bodies", "points"]))
    i = draw(st.integers(0, len(data[table]) - 1))
    how = draw(st.sampled_from(["value", "value", "remove", "repeat", "top"]))
    if how == "value":
        key = draw(st.sampled_from(sorted(data[table][i])))
        data[table][i][key] = draw(st.one_of(st.sampled_from(EXPRESSIONS + ["revolute", "helical"]), scalars,
                                             st.lists(st.sampled_from(EXPRESSIONS + [0, 1, math.nan]), max_size=4)))
        where = f"{table}[{i}]"
    elif how == "remove":
        key = draw(st.sampled_from(sorted(data[table][i])))
        del data[table][i][key]
        where = f"{table}[{i}]"
    elif how == "repeat":
        data[table].append(copy.deepcopy(data[table][i]))
        where = f"{table}[{len(data[table]) - 1}]"
    else:
        key = draw(st.sampled_from(["gravity", "inputs", "equilibria", "id", "typo"]))
        data[key] = draw(st.one_of(scalars, st.lists(st.sampled_from(EXPRESSIONS), max_size=4)))
        where = key
    return data, how, where


@FAST
@given(mechanism_files())
def test_mechanism_files_load_or_name_the_entry(tmp_path_factory, change):
    """Loading checks the file (a derivation happens later, cached): an error begins with the file and names the
    table, the entry and its index as the file spells them."""
    data, how, where = change
    folder = tmp_path_factory.mktemp("mech")
    (folder / "barto1983.toml").write_text(BARTO)
    path = folder / "mine.toml"
    try:
        path.write_text(tomli_w.dumps(data))
    except (TypeError, ValueError):  # not representable in TOML: nothing a user could write
        return
    try:
        system = load_mechanism(path)
    except (ConfigError, ModelError, ParameterError) as e:
        msg = one_line(e)
        assert msg.startswith(f"{path}: "), msg
        said = msg.removeprefix(f"{path}: ")
        assert said.startswith((where.split("[")[0], "joints", "bodies", "points", "parameters", "inputs", "equilibria",
                                "skeleton", "unknown key")), msg
        return
    assert how != "repeat" or where.startswith("joints") is False, "a repeated joint name was accepted"
    assert system.id == data.get("id", "mine")


# --- CSV logs: every reader goes through pendulab.io.records --------------------------------------------------

cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.sampled_from(["", "x", "1", "0"]))


@st.composite
def csv_logs(draw):
    header = draw(st.lists(st.sampled_from(["t", "q1_meas", "q5_meas", "q1", "tau1", "tau5", "junk"]), min_size=1,
                           max_size=6, unique=True))
    rows = draw(st.integers(0, 30))
    regular = draw(st.booleans())  # a plausible record: increasing time, finite values
    lines = [",".join(header)]
    for k in range(rows):
        if regular:
            lines.append(",".join(f"{k * 1e-3:.3f}" if h == "t" else f"{math.sin(k):.4f}" for h in header))
        else:
            lines.append(",".join(draw(cells) for _ in range(draw(st.integers(len(header) - 1, len(header) + 1)))))
    return "\n".join(lines) + "\n"


@FAST
@given(csv_logs())
def test_csv_logs_read_or_name_the_row_and_column(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("log") / "log.csv"
    path.write_text(text)
    try:
        columns = read_columns(path, required=("t",))
    except ConfigError as e:
        msg = one_line(e)
        assert msg.startswith(f"{path}: "), msg
        assert re.match(r"(row \d+(, column '[^']*')?|column '[^']*'|header|no |\w)", msg.removeprefix(f"{path}: "))
        return
    others = [name for name in columns if name != "t"]
    try:  # what every reader then asks of a record
        t, *_ = check_record(columns["t"], *(columns[n] for n in others), names=tuple(others), where=str(path))
    except ConfigError as e:
        assert one_line(e).startswith(f"{path}: "), str(e)
        return
    assert t.ndim == 1 and t.size >= 2 and np.all(np.diff(t) > 0)
    assert all(np.all(np.isfinite(columns[n])) for n in others)


@FAST
@given(csv_logs())
def test_csv_logs_identify_or_fail_in_one_line(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("log") / "log.csv"
    path.write_text(text)
    out = cli("identify", "friction", str(path), check=False)
    assert out.returncode in (0, 2) and "Traceback" not in out.stderr, out.stderr
    if out.returncode == 2:
        assert out.stderr.strip().splitlines()[-1].startswith("error: "), out.stderr


@pytest.mark.slow
@SLOW
@given(experiment_files())
def test_experiment_files_run_through_the_cli_or_fail_cleanly(tmp_path_factory, cfg):
    cfg.setdefault("simulation", {})
    sim = cfg["simulation"]
    if isinstance(sim, dict):  # bounded time: at most a second of simulated time
        d = sim.get("duration", 1.0)
        if isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d) and d > 1.0:
            sim["duration"] = 1.0
    folder = tmp_path_factory.mktemp("run")
    path = folder / "exp.toml"
    try:
        path.write_text(tomli_w.dumps(cfg))
    except (TypeError, ValueError):  # not representable in TOML (e.g. None): nothing a user could write
        return
    out = cli("simulate", str(path), "--out", str(folder / "o"), "--no-plots", "--json", check=False)
    assert out.returncode in (0, 1, 2) and "Traceback" not in out.stderr, out.stderr
    o = folder / "o"
    assert not o.exists() or json.loads((o / MANIFEST).read_text())["files"]
    assert not list(folder.glob(".o.staging-*"))


def test_the_shape_checks_catch_what_they_exist_for():
    """The helpers above fail on the messages of the round-3 sweep (internal names, no entry)."""
    for bad in ("spread = -0.5: must be in [0, 1)", "input_delay = -1: must be >= 0", "encoder decoding = 3: x",
                "R has eigenvalues [-0.0]: must be positive definite", "--at has 3 values but furuta has 4 states"):
        assert entry_named(bad) is None
    for good in ("model.perturbation = -0.5: must be in [0, 1)", "[swing_up] needs a balancing [controller]",
                 "actuator.delay_samples = -1: must be a whole number of samples >= 0"):
        assert entry_named(good) is not None
    with pytest.raises(AssertionError):
        one_line(PendulabError("two\nlines"))
