"""Command-line interface: thin over the library; parses, calls, prints.

Errors raised on purpose (:class:`pendulab.errors.PendulabError`) become one
line on stderr and exit code 2; failed experiment checks exit with code 1; an
interrupted command (Ctrl-C) exits with 130 after writing what it finished.
Progress and notices (compiling, long runs) go to stderr, never to stdout.
Every command that writes a folder follows :class:`pendulab.io.outputs.OutputFolder`.

One module per family of commands, each registering them on the one app of :mod:`.common` (the
options, the output folder, progress and JSON printing they share): :mod:`.design` (models,
params, linearize, lqr, schema, experiments), :mod:`.run` (simulate, demo, animate, reproduce),
:mod:`.ensemble` (montecarlo, tune), :mod:`.export` (export c, export firmware), :mod:`.rig` (rig
emulate, hil, run), :mod:`.maintenance` (bench, cache) and :mod:`.identify` (identify, validate).
``python -m pendulab.cli`` runs :func:`main` (:mod:`.__main__`).
"""

from __future__ import annotations

import importlib
import logging
import signal
import sys
import threading
import warnings

from pendulab.cli.common import app, err_console
from pendulab.errors import PendulabError

__all__ = ["app", "main"]

COMMANDS = ("design", "run", "ensemble", "export", "rig", "maintenance", "identify")  # `--help` lists them so
for _module in COMMANDS:  # each registers its commands on app
    importlib.import_module(f"pendulab.cli.{_module}")


class _Notices(logging.Handler):
    """pendulab's notices (compiling, a rebuilt cache) as ``pendulab: ...`` lines on the current stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"pendulab: {record.getMessage()}", file=sys.stderr, flush=True)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A Python warning as one line on stderr, without the source line it came from."""
    print(f"pendulab: warning: {message}", file=sys.stderr, flush=True)


def main() -> None:
    """Entry point: run the app; pendulab errors become one line and exit code 2 (Typer turns Ctrl-C into 130)."""
    log = logging.getLogger("pendulab")
    if not any(isinstance(h, _Notices) for h in log.handlers):
        log.addHandler(_Notices())
        log.setLevel(logging.INFO)
    warnings.showwarning = _show_warning
    previous = signal.signal(signal.SIGTERM, _terminated) if threading.current_thread() is threading.main_thread() \
        else None
    try:
        app()
    except PendulabError as e:
        err_console.print(f"error: {e}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _terminated(sig, frame):
    """SIGTERM stops a command as Ctrl-C does: what is finished is kept, no staging folder is left (exit 130)."""
    raise KeyboardInterrupt
