"""Progress of a long derivation on the ``pendulab`` log (one line on stderr at the command line).

The work reports its stages with :func:`stage`; inside :func:`reporting` a watcher thread says nothing
for the first ``after`` seconds (most derivations are done by then), then names the current stage
each time it changes, and again every ``every`` seconds while one stage lasts. Outside
:func:`reporting`, :func:`stage` does nothing.
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import contextmanager

log = logging.getLogger("pendulab")

_active: list = []  # the innermost reporting() of this process: [what, stage, time started]


def stage(text: str) -> None:
    """The stage the work in progress has reached (e.g. ``"simplifying M (3/10)"``)."""
    if _active:
        _active[-1][1] = text


@contextmanager
def reporting(what: str, after: float = 2.0, every: float = 5.0):
    """Report the stages of ``what`` (e.g. ``"deriving the cart6 model"``) once it has run ``after`` s."""
    entry = [what, "starting", time.monotonic()]
    _active.append(entry)
    done = threading.Event()

    def watch():
        said, last = None, 0.0
        while not done.wait(0.25):
            elapsed = time.monotonic() - entry[2]
            if elapsed >= after and (entry[1] != said or elapsed - last >= every):
                said, last = entry[1], elapsed
                log.info("%s: %s (%.0f s so far)", what, said, elapsed)
        if said is not None:
            log.info("%s: done in %.1f s", what, time.monotonic() - entry[2])

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
        _active.remove(entry)
