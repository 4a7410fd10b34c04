"""pendulab: from equations to verified controllers for underactuated pendulum mechanisms.

``import pendulab as pl`` gives the vocabulary of the toolkit (each name documented where it
is defined, see the API reference):

- plants: :func:`resolve` (a :class:`Plant`: a system bound to a parameter set, or a shipped
  :class:`LinearModel`), :func:`get_system` (the system itself: its equations, parameter sets and variants);
- analysis: :func:`linearize`, :func:`controllability`, :func:`observability`, :func:`estimate_roa`;
- design: :func:`lqr`, :func:`dlqr`, :func:`place`, :func:`pfl`, :func:`energy_swing_up`,
  :func:`supervisor`, :func:`luenberger`, :func:`sliding_mode`, :func:`nonlinear_luenberger` (the linear
  designs take a :class:`LinearModel` or a continuous ``control.StateSpace``);
- simulation: :func:`simulate`, :func:`simulate_batch`, :func:`simulate_reference`,
  :func:`observe`, :class:`LoopSpec` (the loop's keywords, typed), :class:`Encoder`, :class:`Link`,
  :class:`BatchMetric`, :class:`UserController`, :class:`UserObserver`;
- experiments: :func:`run_experiment` (a file, a shipped name or a dict; the module ``pendulab.experiment``
  loads, builds and runs them step by step);
- firmware: :func:`export_c` (the controller as C99), :class:`CLibrary` (that C, built and called);
- the rig: :class:`HostLoop` (the host's decisions, ``step(y) -> command``) and the module ``pl.rig``;
- results: :class:`SimulationResult`, :class:`BatchResult`, :class:`ExperimentRun`,
  :class:`StateFeedback`, :class:`LuenbergerObserver`, :class:`ModelObserver`.

The names are loaded on first use, so ``import pendulab`` stays fast.
"""

from __future__ import annotations

import importlib
import typing

from pendulab.version import __version__

API = {
    "resolve": "pendulab.systems", "get_system": "pendulab.systems", "Plant": "pendulab.plants",
    "LinearModel": "pendulab.plants", "linearize": "pendulab.analysis.linearize",
    "controllability": "pendulab.analysis.lti", "observability": "pendulab.analysis.lti",
    "estimate_roa": "pendulab.analysis.roa", "lqr": "pendulab.control.statefeedback",
    "dlqr": "pendulab.control.statefeedback", "place": "pendulab.control.statefeedback",
    "StateFeedback": "pendulab.control.statefeedback", "pfl": "pendulab.control.pfl",
    "energy_swing_up": "pendulab.control.swingup", "supervisor": "pendulab.control.swingup",
    "luenberger": "pendulab.estimation.luenberger", "LuenbergerObserver": "pendulab.estimation.luenberger",
    "sliding_mode": ("pendulab.estimation.model_observer", "sliding_mode_observer"),
    "nonlinear_luenberger": "pendulab.estimation.model_observer", "ModelObserver": "pendulab.estimation.model_observer",
    "simulate": "pendulab.sim", "simulate_batch": "pendulab.sim", "simulate_reference": "pendulab.sim",
    "observe": "pendulab.sim", "Encoder": "pendulab.sim", "Link": "pendulab.sim", "LoopSpec": "pendulab.sim", "BatchMetric": "pendulab.sim", "BatchResult": "pendulab.sim",
    "SimulationResult": "pendulab.sim", "UserController": "pendulab.sim", "UserObserver": "pendulab.sim",
    "run_experiment": ("pendulab.experiment", "run"),
    "ExperimentRun": "pendulab.experiment", "export_c": "pendulab.export", "CLibrary": "pendulab.export",
    "HostLoop": "pendulab.rig", "rig": ("pendulab.rig", None),
}

__all__ = ["__version__", *API]

if typing.TYPE_CHECKING:  # for editors and type checkers; at run time the names load on first use
    from pendulab.analysis.linearize import linearize
    from pendulab.analysis.lti import controllability, observability
    from pendulab.analysis.roa import estimate_roa
    from pendulab.control.pfl import pfl
    from pendulab.control.statefeedback import StateFeedback, dlqr, lqr, place
    from pendulab.control.swingup import energy_swing_up, supervisor
    from pendulab.estimation.luenberger import LuenbergerObserver, luenberger
    from pendulab.estimation.model_observer import ModelObserver, nonlinear_luenberger
    from pendulab.estimation.model_observer import sliding_mode_observer as sliding_mode
    from pendulab.experiment import ExperimentRun
    from pendulab.experiment import run as run_experiment
    from pendulab.export import CLibrary, export_c
    from pendulab import rig
    from pendulab.plants import LinearModel, Plant
    from pendulab.rig import HostLoop
    from pendulab.sim import (
        BatchMetric,
        BatchResult,
        Encoder,
        Link,
        LoopSpec,
        SimulationResult,
        UserController,
        UserObserver,
        observe,
        simulate,
        simulate_batch,
        simulate_reference,
    )
    from pendulab.systems import get_system, resolve


def __getattr__(name: str):
    if name not in API:
        raise AttributeError(f"module 'pendulab' has no attribute {name!r}")
    module, attr = API[name] if isinstance(API[name], tuple) else (API[name], name)
    value = importlib.import_module(module) if attr is None else getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
