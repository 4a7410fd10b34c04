"""Mechanics core: kinematics, Euler–Lagrange models, code generation with a disk cache."""
