"""Registry of the shipped systems (:mod:`.furuta`, :mod:`.fivebar`, :mod:`.pendulum`, declared with
:mod:`.base`) and the named linear models; :func:`resolve` gives a plant by name."""

from __future__ import annotations

from pendulab.errors import ModelError, unknown_key_error
from pendulab.params import linear_model_names, load_linear_model
from pendulab.plants import Plant
from pendulab.systems.base import Model, ParamSpec, System
from pendulab.systems.fivebar import FIVEBAR, FIVEBAR_COMPOUND, FIVEBAR_SPHERICAL
from pendulab.systems.furuta import SYSTEM as FURUTA
from pendulab.systems.pendulum import SYSTEM as PENDULUM

SYSTEMS: dict[str, System] = {s.id: s for s in (FURUTA, FIVEBAR, FIVEBAR_COMPOUND, FIVEBAR_SPHERICAL, PENDULUM)}


def get_system(name: str) -> System:
    """The registered system ``name`` (e.g. ``"furuta"``)."""
    if name not in SYSTEMS:

        raise unknown_key_error(ModelError, "model", name, list(SYSTEMS) + linear_model_names())
    return SYSTEMS[name]


def resolve(name: str, parameter_set: str | None = None, variant: str | None = None, **options):
    """A plant by name: a system bound to a parameter set (model options passed on), or a shipped linear model."""
    if name in linear_model_names():
        if parameter_set is not None:
            raise ModelError(f"--set = {parameter_set!r}: {name} is a printed linear model and has no parameter sets")
        return load_linear_model(name)
    system = get_system(name)
    if parameter_set is not None and variant is None:
        if parameter_set not in system.parameter_sets:
            raise unknown_key_error(ModelError, f"parameter set of {name}", parameter_set, list(system.parameter_sets))
        variant = system.parameter_sets[parameter_set]
    return system.model(variant, **options).plant(parameter_set)


__all__ = ["SYSTEMS", "System", "Model", "Plant", "ParamSpec", "get_system", "resolve"]
