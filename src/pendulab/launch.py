"""The ``pendulab`` command's entry point.

:mod:`pendulab.cli` imports Typer, Rich and NumPy before its ``main`` can catch anything: an
interrupt in that half second would print a traceback. Here Ctrl-C while the CLI loads is one
line and exit code 130, as it is once a command runs.
"""

import sys

INTERRUPTED = 130  # 128 + SIGINT, the shell's convention (as pendulab.cli)


def main() -> None:
    try:
        from pendulab.cli import main as run  # deferred: an interrupt during the import must be caught here
    except KeyboardInterrupt:
        print("pendulab: interrupted while starting", file=sys.stderr, flush=True)
        sys.exit(INTERRUPTED)
    run()
