"""Linearization with exact derivatives; returns a :class:`~pendulab.plants.LinearModel`.

``δẋ = A δx + B δu``, ``y = C x`` about ``(x_eq, u_eq)``. A point that is not an
equilibrium is refused unless ``affine=True``; the affine form then carries the
drift ``f0 = f(x0, u0)``: ``ẋ ≈ f0 + A δx + B δu``.
"""

from __future__ import annotations

import numpy as np

from pendulab.analysis.lti import weakest_mode
from pendulab.plants import LinearModel, check_equilibrium


def linearize(plant, at="upright", *, affine: bool = False, C: np.ndarray | None = None) -> LinearModel:
    """Linearize ``plant`` at a named equilibrium, a state vector, or a ``(x, u)`` pair.

    Jacobians come from the generated derivative code, not finite differences (closed
    chains: exact at rest, see :class:`~pendulab.mechanics.compiled.ConstrainedCompiledModel`).
    Raises :class:`~pendulab.errors.EquilibriumError` at a non-equilibrium point
    unless ``affine=True``.
    """
    if isinstance(plant, LinearModel):
        return plant
    plant = plant.interpreted  # one evaluation at one point: no compilation
    if isinstance(at, tuple) and len(at) == 2:
        x0, u0 = (np.asarray(v, float) for v in at)
        plant.check_state(x0)
        if not affine:
            check_equilibrium(plant, x0, u0)
    elif affine and not isinstance(at, str):
        x0, u0 = np.asarray(at, float), np.zeros(plant.nu)
        plant.check_state(x0)
    else:
        x0, u0 = plant.equilibrium(at)
    f0 = plant.rhs(x0, u0) if affine else None
    A, B = plant.jacobians(x0, u0)
    C = plant.C if C is None else np.asarray(C, float)
    return LinearModel(
        A=A, B=B, C=C, D=np.zeros((C.shape[0], B.shape[1])), x_eq=x0, u_eq=u0,
        state_names=plant.state_names, input_names=plant.input_names,
        name=f"{plant.name}@{at if isinstance(at, str) else 'x0'}", source=f"linearization of {plant.describe()}",
        system=plant.name, f0=f0, params=getattr(plant, "params", None), plant=plant,
        angles=tuple(np.flatnonzero(plant.angular[: plant.nx // 2])) if plant.nx % 2 == 0 else (),
        state_units=plant.state_units, input_units=plant.input_units,
    )


def controllability_elasticities(plant, x, u) -> list[tuple[str, float, float]]:
    """How the reach of the input into ``plant``'s weakest mode at ``(x, u)`` depends on each parameter:
    ``(name, value, e)`` with ``reach ∝ value^e`` (the PBH measure of :func:`pendulab.analysis.lti.weakest_mode`),
    from the reach at the value and at 2 and 4 times it. Parameters that are 0 are left out, and so is
    every parameter whose two estimates of ``e`` disagree; none is given for a reach at the rounding
    level (a mode out of reach structurally, which no parameter value helps: the pendubot with its
    first link horizontal)."""
    plant = plant.interpreted
    code = plant.compiled
    raw = np.asarray(plant.params.vector(plant.model), float)

    def reach(p):
        with np.errstate(all="ignore"):
            return weakest_mode(*code.jacobians(x, u, code.extend(p)))[2]

    base = reach(raw)
    if not base > 10 * np.finfo(float).eps:  # at the rounding level: no value of a parameter helps
        return []
    out = []
    for k, name in enumerate(code.param_names):
        if raw[k] == 0:
            continue
        r2, r4 = (reach(np.where(np.arange(raw.size) == k, raw * f, raw)) for f in (2.0, 4.0))
        if not (np.isfinite(r2) and np.isfinite(r4) and r2 > 0 and r4 > 0):
            continue
        e2, e4 = np.log2(r2 / base), np.log2(r4 / base) / 2
        if abs(e2 - e4) < 0.25:
            out.append((name, float(raw[k]), float(e4)))
    return out


def parameter_behind(plant, x, u) -> str:
    """A sentence naming the parameter that leaves ``plant`` numerically uncontrollable at ``(x, u)``, or "".

    Among the parameters the controllability depends on (``|e| ≥ 0.5``, :func:`controllability_elasticities`),
    the one whose value is furthest, in decades, from the other parameters of its unit (a 1e-9 kg
    pendulum beside a 1 kg cart); without such an outlier, the dependence itself."""
    units = getattr(plant.params, "units", {})
    values = dict(zip(plant.compiled.param_names, plant.params.vector(plant.model)))
    found = [(n, v, e) for n, v, e in controllability_elasticities(plant, x, u) if abs(e) >= 0.5]
    if not found:
        return ""

    def decades(name, value):
        peers = [abs(w) for m, w in values.items() if m != name and w != 0 and units.get(m) == units.get(name)]
        return abs(np.log10(abs(value)) - np.mean(np.log10(peers))) if peers and units.get(name) else 0.0

    name, value, e = max(found, key=lambda f: decades(f[0], f[1]))
    unit = f" {units[name]}" if units.get(name) else ""
    if decades(name, value) >= 2:
        return (f"{name} = {value:.3g}{unit}, {decades(name, value):.0f} decades from the other {units[name]} "
                f"parameters, is what leaves it so (the input's reach grows as {name}^{e:.1f})")
    grows = ", ".join(f"{n}^{e:.1f}" for n, _, e in sorted(found, key=lambda f: -abs(f[2]))[:4])
    return f"the input's reach into that mode grows as {grows}"
