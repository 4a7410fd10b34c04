"""One rollout of the sampled-data loop: :func:`simulate`.

The loop's compiled ``run`` (:mod:`pendulab.sim.assemble`) records every sample; a loop with
a user block written in plain Python runs in the reference loop instead.
"""

from __future__ import annotations

import textwrap
import warnings

import numpy as np

from pendulab.errors import SimulationError
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.loop import ROLE_KEYWORDS, check_seed, prepare, result_of, vector
from pendulab.sim.reference import simulate_reference
from pendulab.sim.result import SimulationResult


def simulate(plant, x0, *, seed: int | None = None, **loop) -> SimulationResult:
    """Simulate ``plant`` (a Plant or LinearModel) from ``x0`` in the sampled-data loop.

    Parameters
    ----------
    duration, dt
        Run length and sample period (s).
    substeps, integrator, rtol, atol
        ``integrator="rk4"``: ``substeps`` classical RK4 steps per period; ``"dopri5"``:
        adaptive Dormand–Prince 5(4) with tolerances ``rtol``, ``atol``, landing exactly on
        every sample instant.
    controller : StateFeedback, PartialFeedbackLinearization, Supervisor, UserController or function, optional
        ``u = u_ff − K (x̂ − x_eq)`` (or the PFL law, or swing-up under its supervisor); a
        function ``f(t, x, y, z, u)`` is a user controller (:mod:`pendulab.sim.blocks.user`);
        without one ``u = u_ff``.
    observer : LuenbergerObserver, ModelObserver, UserObserver or function, optional
        Runs in the loop; the controller uses its estimate unless ``feedback="state"``.
        A sliding-mode observer with a filter also records the uncertainty estimate γ̂.
    feedback : "estimate" or "state", optional
        What the controller feeds back with an observer (default: its estimate).
    xhat0 : array, optional
        The observer's initial estimate (default: the operating point).
    compensate : bool
        Feed the sliding-mode observer's γ̂ to a partial-feedback-linearization controller
        (thesis B §5.4).
    u_ff : callable ``t -> u``, array (N+1, nu) or (nu,), optional
        Feed-forward input (absolute); default the operating-point input.
    friction : JointFriction, optional
        Friction components per joint (pendulab.mechanics.friction), on top of the
        parameter set's own viscous/Coulomb terms.
    name : str
        Recorded in the result's ``meta``.
    record_every : int
        Keep every n-th sample in the result (the loop runs every sample).
    seed : int, optional
        Seed of the measurement noise and of every random draw of the blocks.

    The blocks' own keywords (:mod:`pendulab.sim.blocks`, each declared by its block):

    {blocks}
    A user block written in plain Python runs in the reference loop (slowly, with a
    warning); everything else in the compiled one.
    """
    lp = prepare(plant, **loop)
    if lp.reference_only:
        warnings.warn("a user block is a plain Python function: running the NumPy reference loop (about a thousand "
                      "times slower); decorate it with numba.njit to run it compiled", stacklevel=2)
        return simulate_reference(plant, x0, seed=seed, **loop)
    x0 = vector(x0, plant.nx, "initial_state")
    plant.check_state(x0)
    seed = check_seed(seed)
    rec = lp.records(lp.recorded_times.size)
    fail = lp.run(x0, np.asarray(plant.p, float), lp.K, lp.pc, seed, rec)
    meta = {**lp.meta, "seed": seed}
    rows = lp.recorded_rows(fail)
    if fail >= 0:
        partial = result_of(lp, rec, rows, meta)
        last = partial.x[-1] if rows else np.asarray(x0)
        raise SimulationError(
            f"{plant.name}: simulation stopped near t = {lp.t[max(fail - 1, 0)]:.4g} s: the state became "
            f"non-finite after x = {np.round(last, 4).tolist()} (a closed chain reaching a singular or "
            f"non-closing configuration, or a diverging loop); the {rows} recorded samples before are in "
            ".partial", partial)
    return result_of(lp, rec, rows, meta)


def _block_keywords_doc() -> str:
    """The keywords of the registered blocks, as each declares it (``Block.keyword_doc``)."""
    out = []
    for b in REGISTRY:
        if b.keyword_doc and b.keyword not in ROLE_KEYWORDS:
            kind, text = b.keyword_doc
            out.append(f"{b.keyword} : {kind}\n" + textwrap.fill(text, 104, initial_indent=" " * 8,
                                                                  subsequent_indent=" " * 8))
    return "\n    ".join(out) + "\n"


simulate.__doc__ = simulate.__doc__.replace("{blocks}", _block_keywords_doc())
