"""Symbolic rigid-body kinematics: homogeneous transforms and Denavit–Hartenberg rows.

Conventions: right-handed frames, angles in radians, standard (distal) DH:
``T = Rz(theta) · Tz(d) · Tx(a) · Rx(alpha)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


def rot_x(a) -> sp.Matrix:
    """Homogeneous rotation by ``a`` about X."""
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_y(a) -> sp.Matrix:
    """Homogeneous rotation by ``a`` about Y."""
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])


def rot_z(a) -> sp.Matrix:
    """Homogeneous rotation by ``a`` about Z."""
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def translation(x=0, y=0, z=0) -> sp.Matrix:
    """Homogeneous translation by ``(x, y, z)``."""
    return sp.Matrix([[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z], [0, 0, 0, 1]])


@dataclass(frozen=True)
class DHRow:
    """One row of a standard Denavit–Hartenberg table (lengths in m, angles in rad)."""

    a: sp.Expr
    d: sp.Expr
    alpha: sp.Expr
    theta: sp.Expr

    def transform(self) -> sp.Matrix:
        """Transform from the previous frame to this row's frame."""
        return rot_z(self.theta) * translation(z=self.d) * translation(x=self.a) * rot_x(self.alpha)


def dh_chain(rows: list[DHRow]) -> list[sp.Matrix]:
    """Base-to-frame transforms ``[T_0^1, T_0^2, ...]`` of a serial DH chain."""
    frames, T = [], sp.eye(4)
    for row in rows:
        T = T * row.transform()
        frames.append(T)
    return frames
