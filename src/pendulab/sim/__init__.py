"""Simulation: sampled-data closed loop (compiled kernel), sensors, results."""

from pendulab.sim.closed_loop import Encoder, simulate
from pendulab.sim.result import SimulationResult

__all__ = ["Encoder", "simulate", "SimulationResult"]
