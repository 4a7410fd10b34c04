"""The loop's counter-based draws (pendulab.sim.kernels.gaussian, uniform), compiled and run as Python, equal
their definition written here in plain Python integers: SplitMix64 on (seed, sample, channel), then Box–Muller."""

import math

import numpy as np
import pytest

from pendulab.sim import assemble
from pendulab.sim.interpreted import namespace

MASK = (1 << 64) - 1


def _mix64(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def _counter(seed: int, k: int, i: int) -> int:
    return _mix64((seed * 0x9E3779B97F4A7C15 + k * 0xD1B54A32D192ED03 + i * 0x8CB92BA72F3D8DD7) & MASK)


def reference_gaussian(seed: int, k: int, i: int) -> float:
    base = _counter(seed, k, i)
    a, b = _mix64(base ^ 0x243F6A8885A308D3), _mix64(base ^ 0x13198A2E03707344)
    u1 = (float(a >> 11) + 1.0) * (1.0 / 9007199254740992.0)
    u2 = float(b >> 11) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def reference_uniform(seed: int, k: int, i: int) -> float:
    return float(_mix64(_counter(seed, k, i) ^ 0xA4093822299F31D0) >> 11) * (1.0 / 9007199254740992.0)


CASES = [(0, 0, 0), (3, 17, 1), (2**62 + 5, 10**6, 1 << 20), (2**63 - 1, 2**40, 7), (11, 4999, 0)]


@pytest.mark.parametrize("seed, k, i", CASES)
def test_the_draws_are_their_definition(furuta, seed, k, i):
    compiled = assemble.library(furuta.code, 2)
    python = namespace(furuta.code, 2)
    with np.errstate(over="ignore"):
        for draw, want in (("gaussian", reference_gaussian), ("uniform", reference_uniform)):
            assert getattr(compiled, draw)(seed, k, i) == want(seed, k, i) == python[draw](seed, k, i), draw


def test_the_draws_have_their_moments():
    g = np.array([reference_gaussian(5, k, 0) for k in range(20000)])
    u = np.array([reference_uniform(5, k, 0) for k in range(20000)])
    assert abs(g.mean()) < 0.03 and abs(g.std() - 1) < 0.03 and abs(np.mean(g**4) - 3) < 0.15
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.var() - 1 / 12) < 0.003 and u.min() >= 0 and u.max() < 1
