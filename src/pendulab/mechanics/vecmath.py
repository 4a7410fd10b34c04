"""Sine and cosine for compiled kernels, several arguments per call, from glibc's libmvec.

Batch rollouts advance in lock-step (the generated ``lanes`` of pendulab.sim.assemble): their angles sit side by side,
and one SIMD call gives the sines of ``WIDTH`` of them. A single rollout calls the same
vector routine with its one angle in lane 0, so a rollout gives bit-for-bit the same result
alone or in a batch: every lane of libmvec is computed from its own argument only.

libmvec (glibc ≥ 2.22, x86-64) is accurate to 4 ulp rather than glibc's scalar ≤ 1 ulp.
The AVX2 routines (4 lanes) are used when Numba compiles for a host with AVX2, the SSE
ones (2 lanes) otherwise; without libmvec (another libc or architecture) the functions
fall back to ``math.sin``/``math.cos``, one argument at a time (``WIDTH`` = 1), as they
do with ``PENDULAB_SINCOS=scalar`` in the environment. :data:`PYTHON` holds those scalar
versions as plain Python, for generated code run uncompiled (``codegen.interpreted``).
"""

from __future__ import annotations

import ctypes.util
import math
import os
import platform

from numba import njit, types
from numba.extending import intrinsic


def _choose() -> tuple[int, str]:
    """(lanes per call, libmvec ISA letter), or (1, "") without libmvec or with
    ``PENDULAB_SINCOS=scalar`` in the environment."""
    if (platform.machine() not in ("x86_64", "AMD64") or platform.system() != "Linux"
            or os.environ.get("PENDULAB_SINCOS") == "scalar"):
        return 1, ""
    import llvmlite.binding as llvm  # deferred: only on x86-64 Linux, where libmvec exists
    from numba.core import config  # deferred: only on x86-64 Linux, where libmvec exists

    lib = ctypes.util.find_library("mvec")
    try:
        llvm.load_library_permanently(lib or "libmvec.so.1")
    except RuntimeError:
        return 1, ""
    # 4-lane arguments travel in AVX registers only if the kernels are compiled for AVX2 hosts
    host = config.CPU_NAME is None and config.CPU_FEATURES is None
    return (4, "d") if host and "+avx2" in llvm.get_host_cpu_features().flatten() else (2, "b")


WIDTH, _ISA = _choose()


def _libmvec(name):
    from llvmlite import ir  # deferred: only on x86-64 Linux, where libmvec exists

    vec = ir.VectorType(ir.DoubleType(), WIDTH)
    fnty = ir.FunctionType(vec, [vec])
    symbol = f"_ZGV{_ISA}N{WIDTH}v_{name}"

    def call(builder, arg):
        fn = builder.module.globals.get(symbol) or ir.Function(builder.module, fnty, symbol)
        return builder.call(fn, [arg])

    return vec, call


if WIDTH > 1:
    from llvmlite import ir

    _VEC, _vsin = _libmvec("sin")
    _, _vcos = _libmvec("cos")
    _I32 = ir.IntType(32)

    @intrinsic
    def sincos(typingctx, a):
        """``(sin a, cos a)``, computed in lane 0 of the vector routines."""
        sig = types.UniTuple(types.float64, 2)(types.float64)

        def codegen(context, builder, signature, args):
            v = builder.insert_element(ir.Constant(_VEC, [0.0] * WIDTH), args[0], ir.Constant(_I32, 0))
            s = builder.extract_element(_vsin(builder, v), ir.Constant(_I32, 0))
            c = builder.extract_element(_vcos(builder, v), ir.Constant(_I32, 0))
            return context.make_tuple(builder, signature.return_type, [s, c])

        return sig, codegen

    @intrinsic
    def sincos4(typingctx, a0, a1, a2, a3):
        """``(sin a0, …, sin a3, cos a0, …, cos a3)`` in 4 / ``WIDTH`` calls of the vector routines."""
        sig = types.UniTuple(types.float64, 8)(types.float64, types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            sines, cosines = [], []
            for g in range(0, 4, WIDTH):
                v = ir.Constant(_VEC, [0.0] * WIDTH)
                for j in range(WIDTH):
                    v = builder.insert_element(v, args[g + j], ir.Constant(_I32, j))
                s, c = _vsin(builder, v), _vcos(builder, v)
                sines += [builder.extract_element(s, ir.Constant(_I32, j)) for j in range(WIDTH)]
                cosines += [builder.extract_element(c, ir.Constant(_I32, j)) for j in range(WIDTH)]
            return context.make_tuple(builder, signature.return_type, sines + cosines)

        return sig, codegen

    @intrinsic
    def _sincos_block(typingctx, A, ia, T, isin, icos):
        """``T[isin + j] = sin A[ia + j]``, ``T[icos + j] = cos A[ia + j]`` for j < WIDTH (contiguous 1-D arrays)."""
        sig = types.void(A, ia, T, isin, icos)

        def codegen(context, builder, signature, args):
            a = context.make_array(signature.args[0])(context, builder, args[0])
            t = context.make_array(signature.args[2])(context, builder, args[2])
            ptr = _VEC.as_pointer()
            x = builder.load(builder.bitcast(builder.gep(a.data, [args[1]]), ptr), align=8)
            builder.store(_vsin(builder, x), builder.bitcast(builder.gep(t.data, [args[3]]), ptr), align=8)
            builder.store(_vcos(builder, x), builder.bitcast(builder.gep(t.data, [args[4]]), ptr), align=8)
            return context.get_dummy_value()

        return sig, codegen

    @njit(cache=True, inline="always", error_model="numpy")
    def sincos_lanes(A, ia, T, isin, icos, n):
        """``T[isin + j] = sin A[ia + j]``, ``T[icos + j] = cos A[ia + j]`` for j < n, n a multiple of ``WIDTH``."""
        for j in range(0, n, WIDTH):
            _sincos_block(A, ia + j, T, isin + j, icos + j)


def _sincos(a):
    """``(sin a, cos a)``."""
    return math.sin(a), math.cos(a)


def _sincos4(a0, a1, a2, a3):
    """``(sin a0, …, sin a3, cos a0, …, cos a3)``."""
    return (math.sin(a0), math.sin(a1), math.sin(a2), math.sin(a3),
            math.cos(a0), math.cos(a1), math.cos(a2), math.cos(a3))


def _sincos_lanes(A, ia, T, isin, icos, n):
    """``T[isin + j] = sin A[ia + j]``, ``T[icos + j] = cos A[ia + j]`` for j < n."""
    for j in range(n):
        T[isin + j] = math.sin(A[ia + j])
        T[icos + j] = math.cos(A[ia + j])


PYTHON = {"sincos": _sincos, "sincos4": _sincos4, "sincos_lanes": _sincos_lanes}  # for uncompiled evaluation

if WIDTH == 1:
    sincos, sincos4, sincos_lanes = (njit(cache=True, inline="always", error_model="numpy")(f)
                                     for f in (_sincos, _sincos4, _sincos_lanes))
