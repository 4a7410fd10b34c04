"""Software in the loop: an exported controller built as a shared library and run from Python or in the loop.

:func:`build` compiles ``DIR/controller.c`` with the system's C compiler (``$CC``, else
``gcc`` or ``cc``) into the cache (``$PENDULAB_CACHE_DIR/sil``, one library per source), and
:class:`CLibrary` calls it through ctypes. :func:`pendulab.sim.blocks.foreign.ForeignController`
runs the same library as a block of the compiled loop.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from pendulab.export.ctranslate import ExportError
from pendulab.mechanics import vecmath
from pendulab.mechanics.codegen import cache_root
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.blocks.foreign import ForeignController

log = logging.getLogger("pendulab")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2"]
BOARD_MATH = ("pl_math.h", "pl_math.c")  # a firmware folder's trigonometry (pendulab/firmware/runtime/pl_math.h)
BOARD_MATH_FLAGS = ["-DPL_SIN=pl_sinf", "-DPL_COS=pl_cosf", "-DPL_ATAN2=pl_atan2f", "-include", "pl_math.h"]


def compiler() -> str | None:
    """The C compiler to use: ``$CC``, ``gcc`` or ``cc`` on the PATH (None without one)."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def read_export(folder) -> tuple[str, str, dict]:
    """The exported header and source in ``folder`` and the constants the header defines."""
    folder = Path(folder)
    if not folder.is_dir():
        what = "is a file: give the folder that holds it" if folder.exists() else "no such folder"
        raise ExportError(f"--controller-from {folder}: {what} (write one with `pendulab export c`)")
    texts = []
    for name in ("controller.h", "controller.c"):
        path = folder / name
        if not path.is_file():
            raise ExportError(f"--controller-from {folder}: {name} is missing (write it with `pendulab export c`)")
        texts.append(path.read_text())
    header = texts[0]
    m = re.search(r"#define (\w+)_NY (\d+)", header)
    if m is None:
        raise ExportError(f"{folder / 'controller.h'}: not a pendulab export (no _NY definition)")
    prefix = m.group(1)
    values = {k: float(v) for k, v in re.findall(rf"#define {prefix}_(NY|NU|NX) (\d+)", header)}
    dt = re.search(rf"#define {prefix}_DT \(?([-+0-9.eE]+)\)?", header)
    resolution = re.search(rf"#define {prefix}_RESOLUTION \{{([^}}]*)\}}", header)
    experiment = re.search(r"from experiment '([^']*)'", header)
    model = re.search(r"\(model (.*), parameter set ", header)
    return header, texts[1], {"prefix": prefix.lower(), "ny": int(values["NY"]), "nu": int(values["NU"]),
                              "nx": int(values["NX"]), "dt": float(dt.group(1)) if dt else None,
                              "experiment": experiment.group(1) if experiment else None,
                              "model": model.group(1) if model else None,
                              "float": bool(re.search(rf"#define {prefix}_REAL_FLOAT 1", header)),
                              "resolution": [float(v.strip(" ()")) for v in resolution.group(1).split(",")]
                              if resolution else None}


def build(folder, real: str | None = None, simulation_trig: bool = True) -> Path:
    """The shared library of the export in ``folder`` (compiled once per source and precision).

    ``simulation_trig`` binds the code's vector sines (``PL_VSIN``) to the simulation's own
    (libmvec, where the simulation uses it), so that the code in the loop computes what the
    simulated controller computes to the last bit; without it the library is the board's code
    as it is, with the C library's ``sin`` and ``cos`` (a few ulp apart). A firmware folder's float code
    uses the board runtime's own trigonometry (``pl_math.c``), as the firmware does."""
    header, source, meta = read_export(folder)
    real = real or ("float" if meta["float"] else "double")
    cc = compiler()
    if cc is None:
        raise ExportError("no C compiler on this machine (set CC, or install gcc): --controller-from needs one")
    flags = FLAGS + (["-DPL_REAL_FLOAT", f"-D{meta['prefix'].upper()}_REAL_FLOAT"] if real == "float" else [])
    shim = simulation_trig and real != "float" and "PL_VSIN" in source and vecmath.WIDTH > 1
    board_math = [Path(folder) / n for n in BOARD_MATH if (Path(folder) / n).is_file()]  # a firmware folder's
    board_math = board_math if len(board_math) == len(BOARD_MATH) and real == "float" else []
    texts = [p.read_text() for p in board_math]
    if board_math:
        flags += BOARD_MATH_FLAGS
    key = hashlib.sha256("\n".join([header, source, *texts, *flags, str(shim)]).encode()).hexdigest()[:20]
    lib = cache_root() / "sil" / key / "controller.so"
    if lib.exists():
        return lib
    work = lib.parent
    work.mkdir(parents=True, exist_ok=True)
    (work / "controller.h").write_text(header)
    (work / "controller.c").write_text(source)
    for path, text in zip(board_math, texts):
        (work / path.name).write_text(text)
    tmp = work / f"controller.so.{os.getpid()}.tmp"
    objects, extra = ([str(work / "pl_math.c"), "-I", str(work)] if board_math else []), []
    if shim:
        objects, extra = _simulation_trig(cc, work)
    _compile(cc, [*flags, *extra, "-fPIC", "-shared", "-o", str(tmp), str(work / "controller.c"), *objects, "-lm"],
             f"{folder}/controller.c", tmp, shown=(work, folder))
    os.replace(tmp, lib)
    return lib


def _compile(cc: str, args: list, what: str, tmp: Path | None = None, shown: tuple | None = None) -> None:
    """Run the compiler; a failure is one line: the first error, with the build folder shown as ``shown[1]``."""
    run = subprocess.run([cc, *args], capture_output=True, text=True)
    if run.returncode != 0:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        lines = [ln for ln in run.stderr.splitlines() if "error" in ln] or run.stderr.strip().splitlines() or ["?"]
        first = lines[0].replace(str(shown[0]), str(shown[1])) if shown else lines[0]
        raise ExportError(f"{what} does not compile with {Path(cc).name} {' '.join(FLAGS)}: {first}")


def _simulation_trig(cc: str, work: Path) -> tuple[list, list]:
    """An object giving the exported code the simulation's own vector sine and cosine (glibc's
    libmvec, lane 0, as :mod:`pendulab.mechanics.vecmath` calls them), and the flags that bind
    ``PL_VSIN``/``PL_VCOS`` to it: the two loops then compute the same numbers to the last bit."""
    lanes, isa = vecmath.WIDTH, vecmath._ISA
    vec = f"typedef double pl_v __attribute__((vector_size({8 * lanes})));"
    names = {f: f"_ZGV{isa}N{lanes}v_{f}" for f in ("sin", "cos")}
    body = [vec] + [f"pl_v {n}(pl_v);" for n in names.values()]
    for f, n in names.items():
        body.append(f"double pl_sim_{f}(double x) {{ pl_v v = {{x}}; return {n}(v)[0]; }}")
    (work / "sim_trig.c").write_text("\n".join(body) + "\n")
    (work / "sim_trig.h").write_text("double pl_sim_sin(double x);\ndouble pl_sim_cos(double x);\n")
    obj = work / f"sim_trig.{os.getpid()}.o"
    _compile(cc, ["-O2", "-fPIC", *(["-mavx2"] if lanes == 4 else []), "-c", "-o", str(obj), str(work / "sim_trig.c")],
             "the simulation's trigonometry shim")
    return [str(obj), "-lmvec"], ["-include", str(work / "sim_trig.h"), "-DPL_VSIN=pl_sim_sin", "-DPL_VCOS=pl_sim_cos"]


class CLibrary:
    """An exported controller loaded with ctypes: ``init()`` (the exported parameters and the initial state),
    ``restart()`` (the initial state, the parameters kept), ``step(y) -> u``, ``estimate()``, and its tunable
    ``parameters`` (read, and set with :meth:`set_parameters`), ``code_id`` and ``real_bytes``."""

    def __init__(self, folder, real: str | None = None, simulation_trig: bool = True):
        _, _, meta = read_export(folder)
        self.meta = meta
        self.path = build(folder, real, simulation_trig)
        self.lib = ctypes.CDLL(str(self.path))
        p = meta["prefix"]
        self._step = getattr(self.lib, f"{p}_controller_step")
        self._init = getattr(self.lib, f"{p}_controller_init")
        self._estimate = getattr(self.lib, f"{p}_controller_estimate")
        self._restart = getattr(self.lib, f"{p}_controller_restart")
        self._parameters = getattr(self.lib, f"{p}_controller_parameters")
        for f, n in ((self._step, 3), (self._init, 1), (self._estimate, 2), (self._restart, 1), (self._parameters, 2)):
            f.argtypes = [ctypes.c_void_p] * n
            f.restype = None
        self._set = getattr(self.lib, f"{p}_controller_set_parameters")
        self._set.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p]
        self._set.restype = ctypes.c_int
        count, code = getattr(self.lib, f"{p}_controller_parameter_count"), getattr(self.lib, f"{p}_controller_code_id")
        count.restype, code.restype = ctypes.c_uint, ctypes.c_ulong
        self.parameter_count, self.code_id = int(count()), int(code()) & 0xFFFFFFFF
        nbytes = getattr(self.lib, f"{p}_controller_bytes")
        nbytes.restype = ctypes.c_uint
        real_bytes = getattr(self.lib, f"{p}_controller_real_bytes")
        real_bytes.restype = ctypes.c_uint
        self.real_bytes = int(real_bytes())
        self.real = np.float32 if self.real_bytes == 4 else np.float64
        self._from_counts = None
        if meta["resolution"] is not None:  # the board's conversion of encoder counts (C long) to y
            self._from_counts = getattr(self.lib, f"{p}_measurement_from_counts")
            self._from_counts.argtypes = [ctypes.c_void_p] * 2
            self._from_counts.restype = None
        self.state = np.zeros(-(-nbytes() // 8))  # 8-byte aligned storage for the struct
        self.init()

    def init(self):
        self._init(self.state.ctypes.data)

    def restart(self):
        self._restart(self.state.ctypes.data)

    @property
    def parameters(self) -> np.ndarray:
        """The tunable parameters the controller holds (``c->parameters``, as the header lays them out)."""
        out = np.zeros(max(self.parameter_count, 1), self.real)
        self._parameters(self.state.ctypes.data, out.ctypes.data)
        return out[:self.parameter_count].astype(float)

    def set_parameters(self, values, first: int = 0) -> None:
        """``parameters[first:first + len(values)] = values`` (in the controller's reals)."""
        v = np.ascontiguousarray(values, dtype=self.real).ravel()
        if first < 0 or self._set(self.state.ctypes.data, first, v.size, v.ctypes.data) != 0:
            raise ExportError(f"parameters [{first}, {first + v.size}): the controller has {self.parameter_count}")

    def step(self, y) -> np.ndarray:
        yv = np.ascontiguousarray(y, dtype=self.real)
        if yv.shape != (self.meta["ny"],):
            raise ExportError(f"y has shape {yv.shape}: the controller reads {self.meta['ny']} measurements")
        u = np.zeros(self.meta["nu"], self.real)
        self._step(self.state.ctypes.data, yv.ctypes.data, u.ctypes.data)
        return u.astype(float)

    def measurement_from_counts(self, counts) -> np.ndarray:
        """``y`` of encoder ``counts`` as the code converts them (``pl_measurement_from_counts``)."""
        if self._from_counts is None:
            raise ExportError(f"{self.path}: the export reads no encoders (no {self.meta['prefix']}_RESOLUTION)")
        c = np.ascontiguousarray(counts, dtype=np.int64) if ctypes.sizeof(ctypes.c_long) == 8 else \
            np.ascontiguousarray(counts, dtype=np.int32)
        y = np.zeros(self.meta["ny"], self.real)
        self._from_counts(c.ctypes.data, y.ctypes.data)
        return y

    def estimate(self) -> np.ndarray:
        x = np.zeros(self.meta["nx"], self.real)
        self._estimate(self.state.ctypes.data, x.ctypes.data)
        return x.astype(float)

    def controller(self, **loop) -> ForeignController:
        """The library as the loop's controller (``simulate(..., observer=...)``), with the parameters it holds;
        ``loop`` gives the exported loop's ``C``, ``x_eq``, ``u_eq`` and ``wrap`` (:class:`ForeignController`)."""
        self.restart()
        counts = {} if self._from_counts is None or ctypes.sizeof(ctypes.c_long) != 8 else {
            "from_counts": self._from_counts, "resolution": np.array(self.meta["resolution"])}
        return ForeignController(self._step, self._estimate, self.state.copy(), self.meta["ny"], self.meta["nu"],
                                 self.meta["nx"], self.real == np.float32, self.meta["dt"], str(self.path), **loop,
                                 **counts)


def software_in_the_loop(setup, folder, real: str | None = None):
    """``setup`` (:class:`pendulab.experiment.runner.Setup`) with the exported controller in ``folder``
    running in place of its observer, supervisor, controller and saturation."""
    from pendulab.sim.loop import prepare  # deferred: only here

    original = prepare(setup.sim_plant, **setup.loop)
    _, _, meta = read_export(folder)
    if meta["model"] not in (None, original.meta["model"]):
        raise ExportError(f"--controller-from {folder}: exported for model {meta['model']}, but experiment "
                          f"{setup.name!r} simulates {original.meta['model']}: export it from this experiment")
    lib = CLibrary(folder, real)
    if lib.meta["experiment"] not in (None, setup.name):
        log.warning("%s was exported from experiment %r, running it in %r", folder, lib.meta["experiment"], setup.name)
    return in_the_loop(setup, lambda **loop: lib.controller(**loop), "exported C"), lib


def in_the_loop(setup, controller, what: str):
    """``setup`` with ``controller(**loop)`` (a :class:`ForeignController`, given the exported loop's ``C``,
    ``x_eq``, ``u_eq``, ``wrap`` and ``u_limits``) in place of its board-side blocks (its filter, observer,
    supervisor, controller and saturation); ``what`` names it in the run."""
    from dataclasses import replace  # deferred: only here

    from pendulab.sim.loop import prepare  # deferred: only here

    original = prepare(setup.sim_plant, **setup.loop)
    L = original.L
    limits = None
    if "u_limits" in setup.loop:  # the exported code saturates as the experiment's loop does
        limits = (original.meta["u_min"], original.meta["u_max"])
    fc = controller(C=L.Cm, x_eq=L.x_ref, u_eq=L.u_ref, wrap=L.wrap if original.meta["wrap"] is not None else None,
                    u_limits=limits)
    board = {b.keyword for b in REGISTRY if b.placement == "board"} | {"feedback", "compensate", "xhat0"}
    loop = {k: v for k, v in setup.loop.items() if k not in board}
    loop.update(observer=fc, feedback="estimate", name=f"{setup.name} ({what})")
    return replace(setup, loop=loop)
