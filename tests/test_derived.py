"""The derivations shipped with pendulab (systems/derived): current for the code as it is, and what a derivation
from scratch writes, byte for byte."""

import os
import subprocess
import sys

import pytest

from pendulab.systems import derived, shipped_derivations


def test_every_python_system_ships_its_current_derivation():
    """A change to a system, the mechanics or the generator needs `make derivations` (the models would still be
    derived, on first use: correct, only slower)."""
    keys = set()
    for system, variant, options in shipped_derivations():
        material = system.material(variant, options)
        assert derived.source(material) is not None, f"{system.id} {variant}: run `make derivations`"
        keys.add(derived.key(material)[:20])
    stale = [p.name for p in derived.FOLDER.glob("*.txt") if p.stem.rsplit("-", 1)[1] not in keys]
    assert not stale, f"stale shipped derivations {stale}: run `make derivations`"


def test_a_shipped_derivation_is_used_instead_of_sympy(tmp_path):
    """On an empty cache the Furuta model loads from its shipped derivation: SymPy is never imported."""
    code = ("import sys; from pendulab.systems import get_system; get_system('furuta').model('thesis'); "
            "print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PENDULAB_CACHE_DIR": str(tmp_path)},
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.slow
@pytest.mark.parametrize("entry", shipped_derivations(), ids=lambda e: f"{e[0].id}-{e[1]}")
def test_a_derivation_from_scratch_writes_the_shipped_source(entry):
    system, variant, options = entry
    assert system.compiled_class.SOURCE(system.build(variant, **options)) == derived.source(
        system.material(variant, options))
