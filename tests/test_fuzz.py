"""Property-based tests (hypothesis): every input either works or fails with a pendulab error.

Experiment files (random tables, keys, types and values, NaN, inf, huge and negative numbers
included), matrix expressions, parameter overrides, TOML text and CSV logs. A small budget runs
in the normal suite; ``-m slow`` runs a larger one, with whole simulations through the CLI,
which must never leave a half-written output folder.
"""

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from test_cli import cli

from pendulab import experiment
from pendulab.errors import PendulabError
from pendulab.io.config import read_toml
from pendulab.io.matrices import parse_matrix
from pendulab.io.outputs import MANIFEST

FAST = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
SLOW = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12),
    st.sampled_from([0, -1, 1e-300, 1e300, -0.0, 2000, 0.5]),
)
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                      st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)
BASES = ["furuta-lqr", "furuta-observer", "fivebar-observer", "fivebar-spherical-pfl", "furuta-swingup"]


def known_keys(cfg):
    return [(table, key) for table, entries in cfg.items() if isinstance(entries, dict) for key in entries]


@st.composite
def experiment_files(draw):
    """A shipped experiment with 1-3 entries replaced, added or removed."""
    cfg = copy.deepcopy(experiment.load(draw(st.sampled_from(BASES))))
    for _ in range(draw(st.integers(1, 3))):
        keys = known_keys(cfg)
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


def builds_or_names_the_problem(cfg):
    try:
        experiment.build(experiment.runner.validate(cfg, experiment.schema.EXPERIMENT))
    except PendulabError as e:
        assert str(e) and "\n" not in str(e)


@FAST
@given(experiment_files())
def test_experiment_files_build_or_fail_with_a_pendulab_error(cfg):
    builds_or_names_the_problem(cfg)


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
    except PendulabError as e:
        assert "--Q" in str(e)
        return
    assert M.shape == (n, n) and np.all(np.isfinite(M))


@FAST
@given(st.dictionaries(st.sampled_from(["m1", "m2", "L1", "l2", "Jm", "R", "km", "g", "bogus", "Iyy1", "b1"]),
                       numbers, min_size=1, max_size=4))
def test_parameter_overrides_build_or_fail(over):
    cfg = copy.deepcopy(experiment.load("furuta-lqr"))
    cfg["model"]["parameters"] = over
    builds_or_names_the_problem(cfg)


@FAST
@given(st.text(max_size=200))
def test_toml_text_reads_or_fails(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("toml") / "x.toml"
    path.write_text(text)
    try:
        experiment.build(experiment.runner.validate(read_toml(path), experiment.schema.EXPERIMENT))
    except PendulabError:
        pass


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
def test_csv_logs_identify_or_fail(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("log") / "log.csv"
    path.write_text(text)
    out = cli("identify", "friction", str(path), check=False)
    assert out.returncode in (0, 2) and "Traceback" not in out.stderr, out.stderr


@pytest.mark.slow
@SLOW
@given(experiment_files())
def test_experiment_files_run_through_the_cli_or_fail_cleanly(tmp_path_factory, cfg):
    import tomli_w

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
