"""Simulation: the sampled-data closed loop built from blocks, its compiled and reference drivers, results.

- :func:`prepare` (:mod:`.loop`): a loop description (:class:`LoopSpec`, simulate's keywords, typed) turned
  into blocks; :func:`simulate` (:mod:`.rollout`): one rollout; :func:`simulate_batch` (:mod:`.batch`): many,
  on every core; :func:`simulate_reference` (:mod:`.reference`): the Python oracle, its blocks' kernels run
  as Python (:mod:`.interpreted`);
  :func:`observe` (:mod:`.replay`): a model-copy observer over a recorded run;
- :mod:`.blocks`: sensors, observers, supervisor, controllers, actuators, disturbance;
  :mod:`.schedule`: the order of a sample, which every back-end walks; :mod:`.integrators`: Runge–Kutta
  tableaus; :mod:`.assemble`: the generated loop, from the blocks' hooks and the shared :mod:`.kernels`;
- :class:`SimulationResult` (:mod:`.result`): signals, metrics, files.
"""

from pendulab.sim.batch import BatchMetric, BatchResult, simulate_batch
from pendulab.sim.blocks import Encoder, Link, UserController, UserObserver
from pendulab.sim.loop import LoopSpec, prepare
from pendulab.sim.reference import simulate_reference
from pendulab.sim.replay import observe
from pendulab.sim.result import SimulationResult
from pendulab.sim.rollout import simulate

__all__ = ["BatchMetric", "BatchResult", "Encoder", "Link", "LoopSpec", "SimulationResult", "UserController", "UserObserver", "observe",
           "prepare", "simulate", "simulate_batch", "simulate_reference"]
