"""Explicit Runge–Kutta integrators as data: Butcher tableaus, and the one stepper that reads them.

A :class:`Tableau` holds ``c``, ``A`` and the weights ``b`` (as integers over a common
divisor when they have one, so that the classical RK4 step is written
``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``), plus, for an embedded pair, the error weights ``e``
(``b − b̂``). Every compiled path of the loop (single rollout, batch, lock-step lanes, the
offline observer) is generated from a tableau by :func:`fixed_step_lines` and
:func:`adaptive_interval_source`; the reference path interprets the same tableau with NumPy
(:func:`rk_step`, :func:`adaptive_interval`). Stage ``j`` evaluates the derivative at
``x + Σ_l (a_jl h) k_l`` (terms with ``a_jl = 0`` left out, the others summed left to
right) and at time ``τ + c_j h``.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np


@dataclass(frozen=True)
class Tableau:
    """Butcher tableau of an explicit Runge–Kutta method.

    ``weights / divisor`` are the solution weights ``b``; with ``fsal`` the solution is the
    last stage's argument (``b`` equals the last row of ``A``: Dormand–Prince). ``error``
    holds ``b − b̂`` of the embedded lower-order solution, or is ``None`` for a fixed-step
    method.
    """

    name: str
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]  # row j holds a_j0 .. a_j(j-1)
    weights: tuple[float, ...]
    divisor: float = 1.0
    order: int = 4
    fsal: bool = False
    error: tuple[float, ...] | None = None

    @property
    def stages(self) -> int:
        return len(self.c)

    @property
    def b(self) -> np.ndarray:
        return np.asarray(self.weights, float) / self.divisor


def _fractions(rows) -> tuple:
    return tuple(tuple(float(Fraction(v)) for v in row) for row in rows)


RK4 = Tableau("rk4", (0.0, 0.5, 0.5, 1.0), ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1.0, 2.0, 2.0, 1.0), 6.0, 4)

_DP_A = _fractions([
    [],
    ["1/5"],
    ["3/40", "9/40"],
    ["44/45", "-56/15", "32/9"],
    ["19372/6561", "-25360/2187", "64448/6561", "-212/729"],
    ["9017/3168", "-355/33", "46732/5247", "49/176", "-5103/18656"],
    ["35/384", "0", "500/1113", "125/192", "-2187/6784", "11/84"],
])
DOPRI5 = Tableau(
    "dopri5", (0.0, 0.2, 0.3, 0.8, 8 / 9, 1.0, 1.0), _DP_A, _DP_A[6] + (0.0,), 1.0, 5, fsal=True,
    error=(35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
           -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40),
)  # Dormand & Prince (1980), FSAL; error = b5 − b4

TABLEAUS = {t.name: t for t in (RK4, DOPRI5)}


# --- compiled code, generated from a tableau ---------------------------------------------


def _scaled(a: float, h: str) -> str:
    """``a h`` as the loop writes it (``h`` when ``a`` is 1)."""
    return h if a == 1.0 else f"{a!r} * {h}"


def stage_argument(tableau: Tableau, j: int, x: str, k: str, i: str = "i", h: str = "h") -> str | None:
    """Source of element ``i`` of stage ``j``'s argument ``x + Σ (a_jl h) k_l`` (``k`` a format
    string of the stage index, e.g. ``"kx{}"``), or None when it is ``x`` itself."""
    terms = [f"{_scaled(a, h)} * {k.format(l + 1)}[{i}]" for l, a in enumerate(tableau.a[j]) if a != 0.0]
    return f"{x}[{i}] + " + " + ".join(terms) if terms else None


def solution_update(tableau: Tableau, x: str, k: str, i: str = "i") -> str:
    """Source of ``x[i] += h/divisor Σ weight_l k_l[i]`` (fixed-step methods)."""
    terms = []
    for l, wgt in enumerate(tableau.weights):
        if wgt != 0.0:
            kl = f"{k.format(l + 1)}[{i}]"
            terms.append(kl if wgt == 1.0 else f"{wgt!r} * {kl}")
    scale = "h" if tableau.divisor == 1.0 else f"h / {tableau.divisor!r}"
    return f"{x}[{i}] += {scale} * ({' + '.join(terms)})"


def fixed_step_lines(tableau: Tableau, states, derivative) -> list[str]:
    """Source lines of one step of length ``h`` of ``tableau`` (no indentation).

    ``states``: ``(name, size, stage_name, k_name)`` per integrated vector, e.g.
    ``("x", "NX", "xt", "kx{}")``; ``derivative(j, args, ks, tau)`` returns the line that
    evaluates stage ``j`` (0-based) at the vectors ``args`` into ``ks`` at time ``tau``.
    Stage 0 is evaluated at the states themselves.
    """
    if tableau.error is not None or tableau.fsal:
        raise ValueError(f"{tableau.name} is an adaptive pair: use adaptive_interval_source")
    lines = []
    for j in range(tableau.stages):
        args = []
        for name, size, stage, k in states:
            arg = stage_argument(tableau, j, name, k)
            if arg is None:
                args.append(name)
            else:
                lines += [f"for i in range({size}):", f"    {stage}[i] = {arg}"]
                args.append(stage)
        tau = "tau" if tableau.c[j] == 0.0 else f"tau + {_scaled(tableau.c[j], 'h')}"
        lines.append(derivative(j, args, [k.format(j + 1) for _, _, _, k in states], tau))
    for name, size, _, k in states:
        lines += [f"for i in range({size}):", f"    {solution_update(tableau, name, k)}"]
    return lines


def adaptive_interval_source(tableau: Tableau, name: str, derivative: str, args: str) -> str:
    """An ``@njit`` function ``name(x, T, h, rtol, atol, <args>, K1..Ks, xt)`` integrating
    over ``[0, T]`` with the embedded pair ``tableau`` (FSAL), landing exactly on ``T``.

    ``derivative`` is the call evaluating the right-hand side at ``{x}`` into ``{k}``;
    ``h`` the step to try first; the function returns the step to try next. Error norm: RMS
    of ``e_i / (atol + rtol max(|x_i|, |x_new_i|))``; a step is accepted at norm ≤ 1 (or
    when ``h`` < 1e-14), and the next one is ``h · min(5, max(0.2, 0.9 err^(−1/order)))``.
    """
    if not tableau.fsal or tableau.error is None:
        raise ValueError(f"{tableau.name}: the adaptive driver needs an FSAL embedded pair")
    s = tableau.stages
    ks = ", ".join(f"K{j + 1}" for j in range(s))
    expo = -1.0 / tableau.order
    lines = [
        '@njit(cache=True, error_model="numpy")',
        f"def {name}(x, T, h, rtol, atol, {args}, {ks}, xt):",
        f'    """Adaptive {tableau.name} over [0, T] (generated from its tableau by pendulab.sim.integrators)."""',
        "    n = x.size",
        "    t = 0.0",
        "    first = True  # stage 1 (the derivative at x) only on entry: FSAL reuses the last stage afterwards",
        "    while t < T:",
        "        last = False",
        "        if t + h >= T * (1.0 - 1e-12):",
        "            hh = T - t",
        "            last = True",
        "        else:",
        "            hh = h",
        "        if first:",
        "            " + derivative.format(x="x", k="K1"),
        "            first = False",
    ]
    for j in range(1, s):
        arg = stage_argument(tableau, j, "x", "K{}", h="hh")
        lines += ["        for i in range(n):", f"            xt[i] = {arg}",
                  "        " + derivative.format(x="xt", k=f"K{j + 1}")]
    err_terms = " + ".join(f"{e!r} * K{j + 1}[i]" for j, e in enumerate(tableau.error) if e != 0.0)
    lines += [
        "        err = 0.0",
        "        for i in range(n):",
        f"            e = {err_terms}",
        "            sc = atol + rtol * max(abs(x[i]), abs(xt[i]))",
        "            err += (hh * e / sc) ** 2",
        "        err = math.sqrt(err / n)",
        "        if err <= 1.0 or hh < 1e-14:",
        "            t = T if last else t + hh",
        "            for i in range(n):",
        "                x[i] = xt[i]",
        f"                K1[i] = K{s}[i]",
        "            if not last:  # a step clipped to land on T keeps the proposal it was cut from",
        f"                h = hh * (5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** {expo!r})))",
        "        else:",
        f"            h = hh * max(0.2, 0.9 * err ** {expo!r})",
        "            if not np.isfinite(err):",
        "                for i in range(n):",
        "                    x[i] = np.nan",
        "                return h",
        "    return h",
    ]
    return "\n".join(lines) + "\n"


# --- the reference path: the same tableaus, interpreted with NumPy --------------------------


def rk_step(f, x: np.ndarray, h: float, tableau: Tableau = RK4, tau: float = 0.0) -> np.ndarray:
    """One step of ``ẋ = f(τ, x)`` from time ``tau`` (fixed-step ``tableau``)."""
    ks = []
    for j in range(tableau.stages):
        xt = x
        for l, a in enumerate(tableau.a[j]):
            if a != 0.0:
                xt = xt + a * h * ks[l]
        ks.append(f(tau + tableau.c[j] * h, xt))
    acc = 0.0
    for wgt, k in zip(tableau.weights, ks):
        if wgt != 0.0:
            acc = acc + wgt * k
    return x + h / tableau.divisor * acc


def adaptive_interval(f, x: np.ndarray, T: float, h: float, rtol: float, atol: float,
                      tableau: Tableau = DOPRI5) -> tuple[np.ndarray, float]:
    """Integrate ``ẋ = f(x)`` over ``[0, T]`` with the embedded pair; returns ``(x(T), next h)``
    (the control of :func:`adaptive_interval_source`)."""
    t = 0.0
    s = tableau.stages
    ks = [f(x)] + [None] * (s - 1)
    while t < T:
        last = t + h >= T * (1.0 - 1e-12)
        hh = T - t if last else h
        for j in range(1, s):
            xt = x
            for l, a in enumerate(tableau.a[j]):
                if a != 0.0:
                    xt = xt + a * hh * ks[l]
            ks[j] = f(xt)
        e = hh * sum(ej * ks[j] for j, ej in enumerate(tableau.error) if ej != 0.0)
        sc = atol + rtol * np.maximum(np.abs(x), np.abs(xt))
        err = float(np.sqrt(np.mean((e / sc) ** 2)))
        if err <= 1.0 or hh < 1e-14:
            t = T if last else t + hh
            x = xt
            ks[0] = ks[s - 1]
            if not last:
                h = hh * (5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** (-1.0 / tableau.order))))
        else:
            h = hh * max(0.2, 0.9 * err ** (-1.0 / tableau.order))
            if not np.isfinite(err):
                return np.full_like(x, np.nan), h
    return x, h
