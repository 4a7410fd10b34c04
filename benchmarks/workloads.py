"""Issue 5 workloads W1-W4 against the baselines, side by side (same code as ``pendulab bench``).

Run: ``.venv/bin/python benchmarks/workloads.py [--quick]``; the hand-written limit kernel is
``pendulab.benchmarks.limit``, the baselines ``pendulab.benchmarks.baselines``.
"""

import sys

from pendulab.benchmarks.suite import run
from pendulab.sim.result import to_json

if __name__ == "__main__":
    quick = "--quick" in sys.argv
    print(to_json(run(repeat=5, w3_rollouts=1000 if quick else 10_000, baselines=not quick)))
