"""Registry of the shipped systems (:mod:`.furuta`, :mod:`.fivebar`, :mod:`.pendulum`, declared with
:mod:`.base`; the mechanism files of ``pendulab/mechanisms/``, read by :mod:`.mechanism`) and the named
linear models; :func:`resolve` gives a plant by name or by the path of a user's mechanism file."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from pendulab.errors import ModelError, named, unknown_key_error
from pendulab.params import linear_model_names, load_linear_model, variant_of
from pendulab.plants import Plant
from pendulab.systems.base import Model, ParamSpec, System
from pendulab.systems.fivebar import FIVEBAR, FIVEBAR_COMPOUND, FIVEBAR_SPHERICAL
from pendulab.systems.furuta import SYSTEM as FURUTA
from pendulab.systems.mechanism import is_mechanism_file, load_mechanism
from pendulab.systems.pendulum import SYSTEM as PENDULUM

MECHANISMS = Path(str(resources.files("pendulab.mechanisms")))
SYSTEMS: dict[str, System] = {s.id: s for s in (
    FURUTA, FIVEBAR, FIVEBAR_COMPOUND, FIVEBAR_SPHERICAL, PENDULUM,
    *(load_mechanism(f, registered=True) for f in sorted(MECHANISMS.glob("*/mechanism.toml"))))}
_FILES: dict[tuple[str, str], System] = {}  # (resolved path, text) -> the user's mechanism, checked once


def get_system(name: str) -> System:
    """The registered system ``name`` (e.g. ``"furuta"``), or the mechanism described by the file at path
    ``name`` (docs/mechanisms.md)."""
    if name in SYSTEMS:
        return SYSTEMS[name]
    path = Path(name)
    if path.is_dir() or (is_mechanism_file(name) and not path.exists()):
        raise ModelError(f"model = {name!r}: {'a directory' if path.is_dir() else 'no such file'}; give a system's "
                         "name (pendulab models) or the path of a mechanism file")
    if is_mechanism_file(name):
        key = (str(path.resolve()), path.read_text())
        if key not in _FILES:
            _FILES[key] = load_mechanism(path)
        return _FILES[key]
    raise unknown_key_error(ModelError, "model (a system's name, or the path of a mechanism file)", name,
                            list(SYSTEMS) + linear_model_names())


CLI_LABELS = {"name": "model", "parameter_set": "--set", "variant": "variant"}  # as the command line names them


def resolve(name: str, parameter_set: str | None = None, variant: str | None = None, labels: dict = CLI_LABELS,
            **options):
    """A plant by name: a system bound to a parameter set (a shipped set's name or the path of a parameter
    file; model options passed on), or a shipped linear model. An error names the entry it comes from as
    ``labels`` spell them (``name``, ``parameter_set``, ``variant``, each option; default: the command line's)."""
    if name in linear_model_names():
        if parameter_set is not None:
            raise ModelError(f"{labels['parameter_set']} = {parameter_set!r}: {name} is a printed linear model and "
                             "has no parameter sets")
        return load_linear_model(name)
    with named(labels["name"], name):
        system = get_system(name)
    for key, value in options.items():
        if key not in system.options:
            raise ModelError(f"{labels.get(key, key)} = {value!r}: {system.id} has no such option "
                             f"(its options: {', '.join(system.options) or 'none'})")
    if parameter_set is None:
        with named(labels["variant"], variant):
            return system.model(variant, **options).plant(None)
    with named(labels["parameter_set"], parameter_set):
        variant = variant or variant_of(system, parameter_set)
    with named(labels["variant"], variant):
        model = system.model(variant, **options)
    with named(labels["parameter_set"], parameter_set):
        return model.plant(parameter_set)


__all__ = ["SYSTEMS", "System", "Model", "Plant", "ParamSpec", "get_system", "resolve", "load_mechanism"]


def shipped_derivations() -> list:
    """``(system, variant, options)`` of every derivation pendulab ships (:mod:`.derived`): each Python system's
    parameter-set variants with their default options (a mechanism file derives in seconds: none of those)."""
    return [(s, variant, dict(s.options)) for s in SYSTEMS.values() if not s.file
            for variant in dict.fromkeys(s.parameter_sets.values())]


def write_derivations() -> list:
    """Derive every shipped derivation from scratch and rewrite its file; the stale ones are removed."""
    from pendulab.systems import derived  # deferred: a maintainer's command

    files = [derived.write(*entry) for entry in shipped_derivations()]
    for old in set(derived.FOLDER.glob("*.txt")) - set(files):
        old.unlink()
    return files
