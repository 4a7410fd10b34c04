"""The numeric kernels the docs' numbers are printed with, the same on every x86-64 CPU with AVX2.

OpenBLAS (built with DYNAMIC_ARCH, in NumPy's and SciPy's wheels) and NumPy's own loops pick their
kernels by CPU when they load, and the kernels differ in the last bit. Most numbers in these docs
never notice; the five-bar observer loops amplify a last-bit difference in their gains and
matrix products into a different oscillation (docs/observers.md gives the spread). Importing this
module before NumPy pins the kernels to the AVX2 ones, so that a page prints the same numbers on an
AMD EPYC and on an AVX-512 Xeon. An environment that already sets these variables wins.
"""

import os
import platform

PINNED = {"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}

if platform.machine().lower() in ("x86_64", "amd64"):
    for name, value in PINNED.items():
        os.environ.setdefault(name, value)
