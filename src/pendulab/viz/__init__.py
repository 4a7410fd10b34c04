"""Plots (Matplotlib) and, later, 3D animation."""
