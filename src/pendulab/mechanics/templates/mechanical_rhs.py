# Declarations for readers and linters: the generator cuts this header (pendulab.mechanics.generated).
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np
    from numba import njit
    from pendulab.mechanics.generated import NANGLE, NQ, NZ, mass_force_t, solve_spd, trig_args, zdot
    from pendulab.mechanics.jitflags import BORROWED, COUNTED
    from pendulab.mechanics.vecmath import sincos
# --- end of declarations ---
# Template appended to every generated mechanical model (see pendulab.mechanics.codegen).
# It uses the generated functions ``trig_args``, ``mass_force_t`` and ``zdot``, the constants
# NQ, NZ, NANGLE and the linalg template.


WM_SHAPE = (NQ, NQ)  # matrix scratch of rhs_ws (the mass matrix)
NWV = NQ + NZ + 3 * NANGLE  # vector scratch of rhs_ws: forces, ż, the angles and their sines and cosines


@njit(cache=True, inline="always", error_model="numpy")
def rhs_ws(x, u, w, p, out, wm, wv):
    """State derivative ``[q̇, M⁻¹ (F + w), ż]`` of ``x = [q, q̇, z]``; ``wm``, ``wv`` are scratch."""
    a = NQ + NZ  # the angles, then their table
    trig_args(x, p, wv, a, 0, 1)
    for k in range(NANGLE):
        s, c = sincos(wv[a + k])
        wv[a + NANGLE + 2 * k] = s
        wv[a + NANGLE + 2 * k + 1] = c
    rhs_table(x, wv, a + NANGLE, 0, 1, u, w, p, out, wm, wv)


@njit(cache=True, inline="always", error_model="numpy")
def rhs_table(x, T, t, l, S, u, w, p, out, wm, wv):
    """:func:`rhs_ws` for lane ``l`` of ``x``, ``u``, ``p`` and ``out``, which hold ``S``
    rollouts side by side (element i of lane l at ``l + i S``), with the sines and cosines of
    ``trig_args`` read from lane ``t`` of the table ``T``; ``wm`` and ``wv[:NQ + NZ]`` are scratch."""
    F = wv
    mass_force_t(x, T, t, l, S, u, p, wm, F)
    for i in range(NQ):
        F[i] += w[i]
    solve_spd(wm, F, NQ)
    for i in range(NQ):
        out[l + i * S] = x[l + (NQ + i) * S]
        out[l + (NQ + i) * S] = F[i]
    if NZ > 0:
        zd = wv[NQ:]
        zdot(x, u, p, l, S, zd)
        for i in range(NZ):
            out[l + (2 * NQ + i) * S] = zd[i]


@njit(cache=True, error_model="numpy", **BORROWED)
def plant_rhs(x, u, w, p, out, wm, wv):
    """:func:`rhs_ws` out of line: compiled once with the model, for the loops that call it at
    several places (stages of an adaptive step, joint friction, model-copy observers)."""
    rhs_ws(x, u, w, p, out, wm, wv)


@njit(cache=True, error_model="numpy", **COUNTED)
def rhs(x, u, p, out):
    """State derivative without disturbance (allocating convenience)."""
    plant_rhs(x, u, np.zeros(NQ), p, out, np.empty(WM_SHAPE), np.empty(NWV))  # compiled once, shared
