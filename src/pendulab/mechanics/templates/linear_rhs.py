# Declarations for readers and linters: the generator cuts this header (pendulab.mechanics.generated).
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numba import njit
    from pendulab.mechanics.generated import NU, NX
    from pendulab.mechanics.jitflags import BORROWED
# --- end of declarations ---
# Template for linear plants ``ẋ = f0 + A (x − x_eq) + B (u − u_eq)``; ``p = [vec A, vec B, x_eq, u_eq, f0]``
# (``f0``: the drift of an affine linearization, zero at an equilibrium).


@njit(cache=True, error_model="numpy", **BORROWED)
def rhs(x, u, p, out):
    """State derivative of the linear plant whose matrices are packed in ``p``."""
    na = NX * NX
    nb = NX * NU
    nf = na + nb + NX + NU
    for i in range(NX):
        s = p[nf + i]
        for j in range(NX):
            s += p[i * NX + j] * (x[j] - p[na + nb + j])
        for j in range(NU):
            s += p[na + i * NU + j] * (u[j] - p[na + nb + NX + j])
        out[i] = s


WM_SHAPE = (1, 1, 1)
NWV = 1


@njit(cache=True, error_model="numpy", **BORROWED)
def rhs_ws(x, u, w, p, out, wm, wv):
    """Linear plants take no generalized disturbance (pendulab.sim refuses one); ``w`` and scratch unused."""
    rhs(x, u, p, out)


@njit(cache=True, error_model="numpy", **BORROWED)
def plant_rhs(x, u, w, p, out, wm, wv):
    """:func:`rhs_ws` out of line: compiled once with the model, for the loops that call it at
    several places (stages of an adaptive step, joint friction, model-copy observers)."""
    rhs_ws(x, u, w, p, out, wm, wv)
