"""Typed errors. Every message names the field, the offending value and the rule.

The CLI turns any :class:`PendulabError` into one readable line and exit code 2.
"""

from __future__ import annotations

import difflib
from contextlib import contextmanager


class PendulabError(Exception):
    """Base class of every error pendulab raises on purpose."""


class ParameterError(PendulabError, ValueError):
    """A physical parameter violates its rule (mass <= 0, inertia not physical, ...)."""


class ConfigError(PendulabError, ValueError):
    """An experiment file or command-line value is malformed or unknown."""


class EquilibriumError(PendulabError, ValueError):
    """A point used as an equilibrium does not satisfy f(x, u) = 0."""


class DesignError(PendulabError, ValueError):
    """A controller or observer design request is ill-posed (non-PSD Q, uncontrollable pair, ...)."""


class SimulationError(PendulabError, RuntimeError):
    """A simulation left the admissible state set; ``partial`` holds the samples computed before."""

    def __init__(self, message: str, partial=None):
        super().__init__(message)
        self.partial = partial


class ModelError(PendulabError, ValueError):
    """A model, system or parameter set is unknown or inconsistent."""


def unknown_key_error(
    cls: type[PendulabError], where: str, key: str, allowed: list[str] | tuple[str, ...]
) -> PendulabError:
    """Error for an unknown key, with a "did you mean" hint from ``allowed``."""
    hint = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.5)
    suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
    return cls(f"{where}: unknown key {key!r}{suggestion} (allowed: {', '.join(sorted(allowed))})")


@contextmanager
def named(field: str, value):
    """Errors raised while one entry of a file or command line is used name it as the user wrote it:
    ``FIELD = VALUE: what the library said``, unless the message already begins with the field or the value
    (a file's errors begin with its path)."""
    try:
        yield
    except PendulabError as e:
        if str(e).startswith(field) or (str(value) and str(e).startswith(str(value))) or isinstance(e, SimulationError):
            raise
        raise type(e)(f"{field} = {value!r}: {e}") from e
