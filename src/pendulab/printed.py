"""The numbers the theses print, and the verdict on pendulab's number beside each.

One data file, ``pendulab/data/printed.toml``, holds every printed number a reproduction report
lists: per case, per quantity, the value as printed (a string: its digits are the precision the
thesis claims), where it is printed, and, where pendulab's number differs, the cause. A printed
number is only ever compared with: nothing pendulab computes reads this file.

A comparison's verdict is

- ``agrees``: pendulab's number rounds to the printed digits;
- ``explained``: it does not, and the cause holds. A cause may say what the thesis should have
  printed (``corrected``), may come with pendulab's computation of what the thesis did (the
  report's ``hypothesis``), and may bound the difference (``within``, relative; ``units``, in units
  of the last printed digit); the cause holds when the hypothesis (else pendulab's number) agrees
  with the corrected (else the printed) value to its digits, or within the bound. A cause with none
  of these is a statement the docs argue;
- ``unexplained``: it does not, and no cause holds.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from importlib import resources

import numpy as np

VERDICTS = ("agrees", "explained", "unexplained")


@dataclass(frozen=True)
class Cause:
    text: str
    corrected: str | None = None  # what the thesis should have printed
    within: float | None = None  # bound on |value − target| / |target|
    units: float | None = None  # bound on |value − target| in units of the target's last printed digit


@dataclass(frozen=True)
class Comparison:
    """One printed number beside pendulab's."""

    case: str
    quantity: str
    printed: str
    pendulab: float
    source: str
    unit: str = ""
    cause: Cause | None = None
    hypothesis: float | None = None  # pendulab's computation of what the cause says the thesis did

    @property
    def value(self) -> float:
        return float(self.printed)

    @property
    def relative(self) -> float | None:
        return None if self.value == 0 else abs(self.pendulab - self.value) / abs(self.value)

    @property
    def verdict(self) -> str:
        if agrees(self.printed, self.pendulab):
            return "agrees"
        c = self.cause
        if c is None:
            return "unexplained"
        if c.corrected is None and c.within is None and c.units is None and self.hypothesis is None:
            return "explained"
        target = c.corrected if c.corrected is not None else self.printed
        candidate = self.pendulab if self.hypothesis is None else self.hypothesis
        if c.within is not None:
            ok = abs(candidate - float(target)) <= c.within * abs(float(target))
        elif c.units is not None:
            ok = abs(candidate - float(target)) <= c.units * 10.0 ** (-decimals(target)) * (1 + 1e-9)
        else:
            ok = agrees(target, candidate)
        return "explained" if ok else "unexplained"


def decimals(printed: str) -> int:
    """Digits after the decimal point of a printed number (``"1.5e-3"``: 4)."""
    mantissa, _, exponent = printed.lower().partition("e")
    digits = len(mantissa.partition(".")[2])
    return digits - int(exponent or 0)


def agrees(printed: str, value: float) -> bool:
    """Whether ``value`` rounds to ``printed`` at its last printed digit."""
    half = 0.5 * 10.0 ** (-decimals(printed))
    return bool(abs(value - float(printed)) <= half * (1 + 1e-9))


@functools.cache
def _data() -> dict:
    return tomllib.loads(resources.files("pendulab.data").joinpath("printed.toml").read_text())


def cases() -> tuple[str, ...]:
    """The cases with printed numbers."""
    return tuple(_data())


def printed(case: str, quantity: str) -> dict:
    """The entry of ``quantity`` in ``case``: ``printed`` (a string, or rows of space-separated strings for a
    matrix), ``source``, ``unit``, ``label``, ``cause``, ``causes`` (per matrix entry ``"i,j"``, 1-based),
    ``structure`` (a matrix's zeros and ones are its structure, not numbers to compare)."""
    return _data()[case][quantity]


def has(case: str, quantity: str) -> bool:
    """Whether the thesis prints ``quantity`` for ``case``."""
    return quantity in _data().get(case, {})


def _cause(entry) -> Cause | None:
    return None if entry is None else Cause(entry["text"], entry.get("corrected"), entry.get("within"), entry.get("units"))


def compare(case: str, quantity: str, value, hypothesis=None, label: str | None = None) -> list[Comparison]:
    """``value`` (a number, or a matrix shaped as the printed one) beside the printed ``quantity`` of ``case``:
    one comparison per number (a matrix: per entry, zeros and ones of its structure left out). ``hypothesis``:
    pendulab's computation of the cause, shaped as ``value``."""
    e = printed(case, quantity)
    name = label or e.get("label", quantity)
    if isinstance(e["printed"], str):
        return [Comparison(case, name, e["printed"], float(value), e["source"], e.get("unit", ""), _cause(e.get("cause")),
                           None if hypothesis is None else float(hypothesis))]
    rows = [r.split() for r in e["printed"]]
    value = np.asarray(value, float).reshape(len(rows), len(rows[0]))
    hyp = None if hypothesis is None else np.asarray(hypothesis, float).reshape(value.shape)
    causes = e.get("causes", {})
    out = []
    for i, row in enumerate(rows):
        for j, text in enumerate(row):
            if e.get("structure") and float(text) in (0.0, 1.0):  # the matrix's structure, not a computed number
                continue
            cause = causes.get(f"{i + 1},{j + 1}", e.get("cause"))
            out.append(Comparison(case, f"{name}[{i + 1},{j + 1}]", text, float(value[i, j]), e["source"],
                                  e.get("unit", ""), _cause(cause), None if hyp is None else float(hyp[i, j])))
    return out


def tally(comparisons) -> dict[str, int]:
    """How many comparisons have each verdict."""
    counts = dict.fromkeys(VERDICTS, 0)
    for c in comparisons:
        counts[c.verdict] += 1
    return counts
