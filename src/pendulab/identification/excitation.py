"""Excitation signals for identification, each limited to a given amplitude and active window.

All return ``u(t)`` sampled at ``t`` (s); outside ``[t0, t1]`` the signal is zero (B Fig. 21
excites over 2–8 s).
"""

from __future__ import annotations

import numpy as np

from pendulab.errors import ConfigError


def _window(t, t0, t1):
    if not t1 > t0:
        raise ConfigError(f"active window [{t0}, {t1}]: t1 must be after t0")
    return (t >= t0) & (t <= t1)


def _amplitude(a):
    if not a > 0:
        raise ConfigError(f"amplitude = {a!r}: must be > 0")
    return float(a)


def chirp(t, amplitude: float, f0: float, f1: float, t0: float, t1: float, method: str = "linear") -> np.ndarray:
    """Swept sine from ``f0`` to ``f1`` Hz over ``[t0, t1]``, ``method`` "linear" or "logarithmic"."""
    from scipy.signal import chirp as sp_chirp  # deferred: SciPy submodules load on use

    t = np.asarray(t, float)
    if method not in ("linear", "logarithmic"):
        raise ConfigError(f"method = {method!r}: must be 'linear' or 'logarithmic'")
    if not (f0 > 0 and f1 > 0):
        raise ConfigError(f"f0 = {f0!r}, f1 = {f1!r}: frequencies must be > 0 Hz")
    on = _window(t, t0, t1)
    u = np.zeros_like(t)
    u[on] = _amplitude(amplitude) * sp_chirp(t[on] - t0, f0, t1 - t0, f1, method=method, phi=-90)
    return u


def multisine(t, amplitude: float, frequencies, t0: float, t1: float, seed: int = 0) -> np.ndarray:
    """Sum of sines at ``frequencies`` (Hz) with Schroeder-like random phases, scaled to peak ``amplitude``."""
    t = np.asarray(t, float)
    f = np.asarray(frequencies, float)
    if f.size == 0 or np.any(f <= 0):
        raise ConfigError(f"frequencies = {f.tolist()}: need at least one, all > 0 Hz")
    on = _window(t, t0, t1)
    phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, f.size)
    s = np.sin(2 * np.pi * np.outer(t[on] - t0, f) + phases).sum(axis=1)
    u = np.zeros_like(t)
    peak = np.abs(s).max()
    u[on] = _amplitude(amplitude) * s / (peak if peak > 0 else 1.0)
    return u


def prbs(t, amplitude: float, hold: float, t0: float, t1: float, seed: int = 0) -> np.ndarray:
    """Pseudo-random binary sequence ±``amplitude``, switching on a grid of ``hold`` seconds."""
    t = np.asarray(t, float)
    if not hold > 0:
        raise ConfigError(f"hold = {hold!r}: must be > 0 s")
    on = _window(t, t0, t1)
    slots = np.floor((t[on] - t0) / hold).astype(int)
    bits = np.random.default_rng(seed).integers(0, 2, slots.max() + 1 if slots.size else 1)
    u = np.zeros_like(t)
    u[on] = _amplitude(amplitude) * (2 * bits[slots] - 1)
    return u
