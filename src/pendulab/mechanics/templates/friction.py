# Joint friction components (pendulab.mechanics.friction). Appended to every generated module
# for the closed-loop kernel, and importable on its own so that Python evaluates friction
# curves with the very same code.

import math

import numpy as np
from numba import njit

from pendulab.mechanics.jitflags import COUNTED

VISCOUS = 1  # P = [fv]
SMOOTH_COULOMB = 2  # P = [fc, v_smooth]
KARNOPP = 3  # P = [fc, fs, vs, delta, v_stick, stick_time]: Coulomb, stiction, Stribeck
DAHL = 4  # P = [sigma0, fc]
LUGRE = 5  # P = [sigma0, sigma1, sigma2, fc, fs, vs]
NP_FRICTION = 6  # parameter slots per component row
# A friction table FR has one row per component: [kind, joint, state slot (-1: none), P0 .. P5].


@njit(cache=True, error_model="numpy")
def component_force(kind, P, v, z):
    """``(F, ż, hold)`` of one component at joint rate ``v`` (rad/s) with internal state ``z``.

    ``F`` (N·m) opposes the motion and is subtracted from the joint's generalized force;
    ``ż`` is the rate of the internal state (Dahl, LuGre). A Karnopp component inside its
    stick band ``|v| < v_stick`` returns ``F = 0`` and ``hold`` = its breakaway level ``fs``:
    the loop then solves for the force that holds the joint (see ``friction_rhs``).
    """
    if kind == VISCOUS:
        return P[0] * v, 0.0, 0.0
    if kind == SMOOTH_COULOMB:
        return P[0] * math.tanh(v / P[1]), 0.0, 0.0
    if kind == KARNOPP:
        av = abs(v)
        if av < P[4]:
            return 0.0, 0.0, P[1]
        g = P[0] if P[2] <= 0.0 else P[0] + (P[1] - P[0]) * math.exp(-((av / P[2]) ** P[3]))
        return g if v > 0.0 else -g, 0.0, 0.0
    if kind == DAHL:
        return P[0] * z, v - P[0] * abs(v) * z / P[1], 0.0
    if kind == LUGRE:
        g = P[3] + (P[4] - P[3]) * math.exp(-((v / P[5]) ** 2))
        zd = v - P[0] * abs(v) * z / g
        return P[0] * z + P[1] * zd + P[2] * v, zd, 0.0
    return 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy", **COUNTED)
def table_force(FR, V, Z):
    """Total friction per joint for rates ``V`` and internal states ``Z`` (Karnopp bands: 0)."""
    F = np.zeros(V.size)
    for c in range(FR.shape[0]):
        j = int(FR[c, 1])
        s = int(FR[c, 2])
        f, _, _ = component_force(int(FR[c, 0]), FR[c, 3:], V[j], Z[s] if s >= 0 else 0.0)
        F[j] += f
    return F
