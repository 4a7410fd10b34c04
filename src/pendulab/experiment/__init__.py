"""Experiments: files that describe plant, design, loop and checks (:mod:`.runner`, their format declared in
:mod:`.schema`), and what reruns them over ensembles: Monte Carlo robustness (:mod:`.montecarlo`), its sweep over
experiment keys (:mod:`.sweep`) and Q/R tuning (:mod:`.tuning`)."""

from pendulab.experiment.runner import (
                                       Check,
                                       ExperimentRun,
                                       Setup,
                                       build,
                                       load,
                                       run,
                                       run_setup,
                                       shipped_experiments,
)

__all__ = ["Check", "ExperimentRun", "Setup", "build", "load", "run", "run_setup",
           "shipped_experiments"]
