# Declarations for readers and linters: the generator cuts this header (pendulab.mechanics.generated).
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np
    from numba import njit
    from pendulab.mechanics.generated import NQ, NU, force, input_matrix, lu_factor, lu_solve, mass
    from pendulab.mechanics.jitflags import COUNTED
# --- end of declarations ---
# Partial feedback linearization (Spong 1994; thesis B §5.3) for mechanical and closed-chain modules.
# Uses the module's ``mass``, ``force`` and ``input_matrix`` and the linalg template.


@njit(cache=True, error_model="numpy", **COUNTED)
def pfl_input(x, v, pc, act, gamma, u):
    """Inputs ``u`` that make the actuated accelerations ``η̈_a = v`` for the model with parameters ``pc``.

    With ``M η̈ + h = B u`` (``h`` = Coriolis, gravity, friction and the uncertainty estimate
    ``gamma``): the unactuated rows give ``η̈_u = −M_uu⁻¹ (M_ua η̈_a + h_u)``, so
    ``τ_a = h_a − M_au M_uu⁻¹ h_u + Υ v`` with ``Υ = M_aa − M_au M_uu⁻¹ M_ua`` (B eqs. 77–85);
    then ``B_a u = τ_a``.
    """
    na = act.size
    nun = NQ - na
    M = np.empty((NQ, NQ))
    h = np.empty(NQ)
    mass(x, pc, M)
    force(x, np.zeros(NU), pc, h)
    for i in range(NQ):
        h[i] = gamma[i] - h[i]
    una = np.empty(nun, dtype=np.int64)
    k = 0
    for i in range(NQ):
        found = False
        for j in range(na):
            if act[j] == i:
                found = True
        if not found:
            una[k] = i
            k += 1
    tau = np.empty((na, 1))
    for a in range(na):
        s = h[act[a]]
        for b in range(na):
            s += M[act[a], act[b]] * v[b]
        tau[a, 0] = s
    if nun > 0:
        Muu = np.empty((nun, nun))
        Z = np.empty((nun, na + 1))
        for i in range(nun):
            for j in range(nun):
                Muu[i, j] = M[una[i], una[j]]
            for b in range(na):
                Z[i, b] = M[una[i], act[b]]
            Z[i, na] = h[una[i]]
        piv = np.empty(nun, dtype=np.int64)
        lu_factor(Muu, piv, nun)
        lu_solve(Muu, piv, Z, nun, 0, na + 1)
        for a in range(na):
            s = 0.0
            for i in range(nun):
                r = 0.0
                for b in range(na):
                    r += Z[i, b] * v[b]
                s += M[act[a], una[i]] * (r + Z[i, na])
            tau[a, 0] -= s
    Bm = np.empty((NQ, NU))
    input_matrix(x, pc, Bm)
    Ba = np.empty((na, na))
    for a in range(na):
        for j in range(na):
            Ba[a, j] = Bm[act[a], j]
    piv = np.empty(na, dtype=np.int64)
    lu_factor(Ba, piv, na)
    lu_solve(Ba, piv, tau, na, 0, 1)
    for j in range(na):
        u[j] = tau[j, 0]
