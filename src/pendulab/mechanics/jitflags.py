"""Compile options for hot-path functions that only borrow arrays.

Numba's runtime counts the references to every array a function holds, with atomic
instructions, and prunes the pairs only in simple control flow (numba/numba#2350): a
right-hand side with loops and branches paid ~20 atomic increments and decrements per call,
a third of the five-bar's right-hand side. A function that neither allocates nor returns an
array (it reads and writes arrays its caller owns, through views or not) needs no counting;
``@njit(..., **BORROWED)`` compiles it without (Numba's ``_nrt`` flag). Numba refuses to
compile an allocation or a returned view under that flag, so a misuse fails loudly.

Numba compiles a function first called from a borrowing one with the caller's flag, so a
function that allocates its own scratch says ``**COUNTED`` (the flag set the other way): it
counts its own arrays wherever it is called from, and borrowing code may call it. With a
Numba that has no such flag, both are empty and every function counts as usual.
"""

from __future__ import annotations


def _has_flag() -> bool:
    try:
        from numba.core.cpu import CPUTargetOptions  # deferred: a private module, checked once
    except ImportError:
        return False
    return hasattr(CPUTargetOptions, "_nrt")


BORROWED = {"_nrt": False} if _has_flag() else {}
COUNTED = {"_nrt": True} if BORROWED else {}
