"""The structure of the package (issue 13): one-way dependencies, no import cycles, deferred imports
only with a reason, a public vocabulary at the top level, every module importable on its own."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import pendulab

SRC = Path(pendulab.__file__).parent

# Layers from the bottom up: a module may import its own layer and the ones below, never one above.
LAYERS = [
    ("pendulab.version", "pendulab.errors"),
    ("pendulab.io",),
    ("pendulab.mechanics",),
    ("pendulab.actuators",),
    ("pendulab.plants",),
    ("pendulab.analysis",),
    ("pendulab.control",),
    ("pendulab.estimation",),
    ("pendulab.identification.motor", "pendulab.identification.excitation"),
    ("pendulab.params", "pendulab.printed"),
    ("pendulab.systems",),
    ("pendulab.sim",),
    ("pendulab.identification",),  # friction from a recorded run: it runs the loop's compiled observer
    ("pendulab.experiment",),
    ("pendulab.export",),  # the controller as C: it builds experiments' loops
    ("pendulab.rig",),  # the board <-> host protocol, and what will run a rig with it
    ("pendulab.viz",),
    ("pendulab.reproduce", "pendulab.demo", "pendulab.benchmarks"),
    ("pendulab.cli",),
    ("pendulab",),  # the package face: the public vocabulary, loaded on first use
]


def modules() -> dict[str, Path]:
    out = {}
    for f in SRC.rglob("*.py"):
        if "templates" in f.parts:  # source text for generated modules, never imported
            continue
        parts = f.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Every pendulab module each module imports, at module level or inside functions."""
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                subs = [f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in mods]
                targets = subs if len(subs) == len(node.names) else [node.module, *subs]
            else:
                continue
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != m:
                    graph[m].add(t)
    return graph


def layer_of(module: str) -> int:
    best, depth = None, -1
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > depth:
                best, depth = i, len(p)
    assert best is not None, f"{module} is in no layer"
    return best


def test_no_import_cycles():
    graph = imports(modules())
    state = {}

    def visit(m, path):
        state[m] = "open"
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(t):] + [t]))
            if t not in state:
                visit(t, path + [t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_dependencies_point_down_the_layers():
    graph = imports(modules())
    up = [f"{m} (layer {layer_of(m)}) imports {t} (layer {layer_of(t)})"
          for m, ts in graph.items() for t in ts if layer_of(t) > layer_of(m)]
    assert not up, "\n".join(up)


def test_imports_inside_functions_say_why():
    missing = []
    for m, f in modules().items():
        lines = f.read_text().splitlines()
        for fn in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)) and "# deferred: " not in lines[node.lineno - 1]:
                        missing.append(f"{f.relative_to(SRC.parent)}:{node.lineno}")
    assert not missing, "function-level imports without '# deferred: <reason>': " + ", ".join(missing)


def test_every_module_imports_in_a_fresh_interpreter():
    names = sorted(modules())
    code = "import importlib, sys\nfor n in sys.argv[1:]:\n    importlib.import_module(n)\n"
    subprocess.run([sys.executable, "-c", code, *names], check=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(modules()))
def test_each_module_imports_alone(name):
    subprocess.run([sys.executable, "-c", f"import {name}"], check=True)


def test_public_vocabulary():
    for name in pendulab.__all__:
        value = getattr(pendulab, name)
        assert value is not None and (name == "__version__" or value.__doc__), name
    assert pendulab.sliding_mode.__name__ == "sliding_mode_observer"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        pendulab.nope  # noqa: B018


def test_package_docstrings_name_their_modules():
    """A package's docstring mentions each of its modules (so it says what is in it)."""
    for init in SRC.rglob("__init__.py"):
        if init.parent == SRC or "experiments" in init.parts or "templates" in init.parts:
            continue
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        for mod in init.parent.glob("*.py"):
            if mod.name != "__init__.py":
                assert mod.stem in doc or mod.stem.replace("_", " ") in doc, f"{init.parent.name}: {mod.stem}"


def test_generated_names_are_declared_and_exist():
    """The templates and kernels read names that only generated code defines (issue 33): each is declared in
    pendulab.mechanics.generated, and each declared name exists in a generated model module (an open chain with
    a motor, a closed chain), a loop, or a user block's compiled functions: the declarations cannot go stale."""
    import typing

    import pendulab.mechanics.generated as declared
    from pendulab.sim.blocks.user import UserControllerBlock, UserObserverBlock
    from pendulab.systems import resolve

    names = set(typing.get_type_hints(declared)) | {n for n, v in vars(declared).items()
                                                    if callable(v) and v.__module__ == declared.__name__}
    defined = set()
    for name, parameter_set in (("furuta", "unam2020"), ("fivebar", "cicese2020")):
        defined |= set(vars(resolve(name, parameter_set).code))
    defined |= {"NY"} | {cls.key for cls in (UserControllerBlock, UserObserverBlock)}  # a loop's; a user's code
    assert names - defined == set(), "declared in pendulab.mechanics.generated but defined by no generated code"

    found = subprocess.run([sys.executable, "-m", "ruff", "check", str(SRC), "--output-format", "concise"],
                           capture_output=True, text=True, cwd=SRC.parents[1])
    assert found.returncode == 0, f"ruff check src/ (pyproject.toml's rules):\n{found.stdout}{found.stderr}"


def test_a_generated_loop_passes_the_same_lint(tmp_path):
    """The generated code is lintable too (issue 33): the loop modules of a balancing loop with an observer and of
    a supervised swing-up, and a host's step, pass `ruff check` with the project's rules: explicit imports of
    what they read, no scratch nothing reads."""
    import dataclasses

    from pendulab import experiment
    from pendulab.sim import assemble
    from pendulab.sim.loop import prepare

    sources = {}
    for name in ("furuta-lqr", "furuta-swingup"):
        cfg = experiment.load(name)
        cfg.get("swing_up", {}).setdefault("rho", 80.0)
        setup = experiment.build(cfg)
        loop = prepare(setup.sim_plant, **setup.loop)
        sources[name] = assemble.module_source(loop.config)
        board = tuple(b for b in loop.blocks if b.placement == "board")
        sources[name + "-host"] = assemble.module_source(dataclasses.replace(
            loop.config, blocks=board, host=True, friction=False, nxp=loop.plant.nx, decimated=False))
    for name, text in sources.items():
        (tmp_path / f"{name.replace('-', '_')}.py").write_text(text)
    found = subprocess.run([sys.executable, "-m", "ruff", "check", str(tmp_path), "--config",
                            str(SRC.parents[1] / "pyproject.toml"), "--output-format", "concise"],
                           capture_output=True, text=True)
    assert found.returncode == 0, found.stdout + found.stderr
