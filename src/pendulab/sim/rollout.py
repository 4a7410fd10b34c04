"""One rollout of the sampled-data loop: :func:`simulate`.

The loop's compiled ``run`` (:mod:`pendulab.sim.assemble`) records every sample; a loop with
a user block written in plain Python runs in the reference loop instead.
"""

from __future__ import annotations

import warnings

import numpy as np

from pendulab.errors import SimulationError
from pendulab.sim.loop import check_seed, loop_doc, loop_signature, prepare, result_of, vector
from pendulab.sim.reference import simulate_reference
from pendulab.sim.result import SimulationResult


def simulate(plant, x0, *, seed: int | None = None, **loop) -> SimulationResult:
    """Simulate ``plant`` (a Plant or LinearModel) from ``x0`` in the sampled-data loop.

    Parameters
    ----------
    seed : int, optional
        Seed of the measurement noise and of every random draw of the blocks.
    {loop}

    The keywords are :class:`pendulab.sim.loop.LoopSpec`'s: the loop's own, then each registered block's
    (:mod:`pendulab.sim.blocks`, as it declares it).

    A user block written in plain Python runs in the reference loop (slowly, with a
    warning); everything else in the compiled one.
    """
    lp = prepare(plant, **loop)
    if lp.reference_only:
        warnings.warn("a user block is a plain Python function: running the reference loop in Python (about a thousand "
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


simulate.__doc__ = simulate.__doc__.replace("{loop}", loop_doc())
simulate.__signature__ = loop_signature(simulate)
