"""From design to firmware: the loop's digital controller as C99 (:mod:`.controller`, translated by
:mod:`.ctranslate`), the same code run from Python and in the loop (:mod:`.sil`), and inside the board's
runtime for a port (:mod:`.firmware`, ``pendulab export firmware``)."""

from __future__ import annotations

from pendulab import experiment
from pendulab.export import controller
from pendulab.export.controller import CExport
from pendulab.export.ctranslate import ExportError
from pendulab.export.sil import CLibrary, software_in_the_loop
from pendulab.sim.loop import Loop, prepare

__all__ = ["CExport", "CLibrary", "ExportError", "export_c", "software_in_the_loop"]


def export_c(source, *, prefix: str = "pl", real: str = "double") -> CExport:
    """The C99 export of an experiment's controller: ``source`` is a shipped experiment's name, an
    experiment file, its dict, a built :class:`pendulab.experiment.runner.Setup` or a prepared
    :class:`pendulab.sim.loop.Loop`. ``real`` is the code's default precision ("double" or
    "float"); ``prefix`` starts every C name (``pl_controller_step``). ``.write(folder)`` writes
    ``controller.h``, ``controller.c`` and ``README.md``."""
    if isinstance(source, Loop):
        return controller.export_c(source, experiment=source.meta["name"], prefix=prefix, real=real)
    setup = source if isinstance(source, experiment.Setup) else experiment.build(source)
    return controller.export_c(prepare(setup.plant, **setup.loop), experiment=setup.name, prefix=prefix, real=real)
