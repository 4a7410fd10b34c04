"""Derivations shipped with pendulab: the generated source of the Python systems' models, so that their first
use on a cold cache skips SymPy (the spherical five-bar's trigonometric simplification takes 15 CPU-s).

Each file ``NAME-KEY.txt`` holds what :func:`pendulab.mechanics.codegen.mechanical_source` or
``constrained_source`` wrote for one system, variant and options, after a line ``# key KEY``: a SHA-256 of the
model's definition (:meth:`pendulab.systems.base.System.material`: the system's module and the mechanics it
uses), the generator (``mechanics/codegen.py``) and SymPy's version, every input of that text. A change to any
of them gives another key, and the model is derived again, as it always was without a shipped file.

:func:`pendulab.systems.write_derivations` (``make derivations``) derives every Python system's parameter-set
variants and rewrites the files; ``tests/test_derived.py`` checks that they are current, and (slow) that a
derivation from scratch writes them byte for byte.
"""

from __future__ import annotations

import hashlib
from importlib import metadata, resources
from pathlib import Path

FOLDER = Path(str(resources.files("pendulab.systems"))) / "derived"


def key(material: str) -> str:
    """The key of the generated source of the model ``material`` defines."""
    h = hashlib.sha256(material.encode())
    h.update((Path(__file__).parents[2] / "mechanics" / "codegen.py").read_bytes())
    h.update(metadata.version("sympy").encode())
    return h.hexdigest()


def source(material: str) -> str | None:
    """The shipped model source for ``material``, or None (then it is derived)."""
    k = key(material)
    for path in FOLDER.glob(f"*-{k[:20]}.txt"):
        head, _, text = path.read_text().partition("\n")
        if head == f"# key {k}":
            return text
    return None


def write(system, variant: str, options: dict) -> Path:
    """Derive one model from scratch and write its file."""
    material = system.material(variant, options)
    text = system.compiled_class.SOURCE(system.build(variant, **options))
    k = key(material)
    path = FOLDER / f"{system.id}-{variant}-{k[:20]}.txt"
    path.write_text(f"# key {k}\n{text}")
    return path
