"""The cost of a user's own mechanism on a cold cache: ``pendulab linearize FILE --at upright`` for an
n-link pendulum on a cart, in CPU seconds of a new process with an empty code cache.

:func:`write_chain` writes the mechanism file (a cart on a rail, ``n − 1`` slender links in a vertical
plane, viscous friction on every joint) and its parameter set; :func:`run` times the command for each
size. The targets (issue 29): 4 DOF ≤ 20 CPU-s, 6 DOF ≤ 60 CPU-s.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

TARGETS = {4: 20.0, 6: 60.0}  # degrees of freedom -> CPU seconds


def write_chain(folder, dof: int) -> Path:
    """``folder/cartDOF.toml``: a cart and ``dof − 1`` links (upright at 0), with the parameter set ``default``."""
    folder = Path(folder)
    links = range(1, dof)
    text = [f'id = "cart{dof}"', f'title = "{dof - 1}-link pendulum on a cart"', 'gravity = [0, 0, "-g"]',
            'inputs = { F = "x" }', "", "[parameters]", 'mc = { unit = "kg", description = "cart mass" }',
            'g = { unit = "m/s^2" }', 'bc = { unit = "N s/m", rule = "nonnegative", description = "cart friction" }']
    for k in links:
        text += [f'm{k} = {{ unit = "kg" }}', f'l{k} = {{ unit = "m", description = "half-length of link {k}" }}',
                 f'I{k} = {{ unit = "kg m^2" }}', f'b{k} = {{ unit = "N m s/rad", rule = "nonnegative" }}']
    text += ["", "[[joints]]", 'name = "x"', 'type = "prismatic"', "axis = [1, 0, 0]", 'friction = "bc"']
    for k in links:
        text += ["", "[[joints]]", f'name = "th{k}"', 'type = "revolute"', "axis = [0, 1, 0]", f'friction = "b{k}"']
        text += [f'origin = [0, 0, "2*l{k - 1}"]'] if k > 1 else []
    text += ["", "[[bodies]]", 'name = "cart"', 'joint = "x"', 'mass = "mc"', "com = [0, 0, 0]", "inertia = [0, 0, 0]"]
    for k in links:
        text += ["", "[[bodies]]", f'name = "link{k}"', f'joint = "th{k}"', f'mass = "m{k}"', f'com = [0, 0, "l{k}"]',
                 f'inertia = ["I{k}", "I{k}", 0]']
    text += ["", "[equilibria]", "upright = {}", "", "[parameter_sets]", f'default = "cart{dof}-default.toml"']
    values = ['description = "links of decreasing size"', "[parameters]", 'mc = { value = 1.0, unit = "kg" }',
              'g = { value = 9.81, unit = "m/s^2" }', 'bc = { value = 0.1, unit = "N s/m" }']
    for k in links:
        m, half = 0.3 / k, 0.25 / k
        values += [f'm{k} = {{ value = {m!r}, unit = "kg" }}', f'l{k} = {{ value = {half!r}, unit = "m" }}',
                   f'I{k} = {{ value = {m * (2 * half) ** 2 / 12!r}, unit = "kg m^2" }}',
                   f'b{k} = {{ value = 0.001, unit = "N m s/rad" }}']
    (folder / f"cart{dof}-default.toml").write_text("\n".join(values) + "\n")
    path = folder / f"cart{dof}.toml"
    path.write_text("\n".join(text) + "\n")
    return path


def cpu_seconds(args: list[str], cache: str, module: bool = True) -> float:
    """User + system CPU seconds of ``pendulab ARGS`` (``module=False``: ``python ARGS``) in a new process
    using the code cache ``cache``."""
    before = os.times()
    subprocess.run([sys.executable, *(["-m", "pendulab.cli"] if module else []), *args],
                   env={**os.environ, "PENDULAB_CACHE_DIR": cache}, capture_output=True, check=True)
    after = os.times()
    return (after.children_user - before.children_user) + (after.children_system - before.children_system)


SYMBOLIC = r"""
import sys
from pendulab.analysis.linearize import linearize
from pendulab.systems import get_system
linearize(get_system(sys.argv[1]).model(derivation="symbolic").plant("default"), "upright")
"""


def run(sizes=range(2, 9), symbolic_sizes=(2, 3, 4), progress=None) -> dict:
    """CPU seconds of a cold ``pendulab linearize`` of the chain of each size (degrees of freedom), and of
    the same linearization on the symbolic route (``derivation="symbolic"``, a new process) for the
    ``symbolic_sizes`` (it grows about sevenfold per joint: 5 DOF took five minutes here)."""
    say = progress or (lambda s: None)
    out, symbolic = {}, {}
    with tempfile.TemporaryDirectory() as folder:
        for dof in sorted(set(sizes) | set(symbolic_sizes)):
            path = write_chain(folder, dof)
            if dof in sizes:
                say(f"derivation: {dof}-DOF chain, cold")
                with tempfile.TemporaryDirectory() as cache:
                    out[str(dof)] = cpu_seconds(["linearize", str(path), "--set", "default", "--at", "upright"], cache)
            if dof in symbolic_sizes:
                say(f"derivation: {dof}-DOF chain, cold, symbolic route")
                with tempfile.TemporaryDirectory() as cache:
                    symbolic[str(dof)] = cpu_seconds(["-c", SYMBOLIC, str(path)], cache, module=False)
    return {"linearize_cold_cpu_s": out, "symbolic_linearize_cold_cpu_s": symbolic,
            "targets_cpu_s": {str(k): v for k, v in TARGETS.items()}}
