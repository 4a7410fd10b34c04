"""Foundation benchmark: Furuta model load (cold, warm) and the 10 s LQR balance at 1 kHz.

Run: ``.venv/bin/python benchmarks/furuta_w2.py`` (same code as ``pendulab bench``).
Prints JSON with medians; quote medians and ratios from one run, with the machine.
"""

from pendulab.benchmarks.loading import run
from pendulab.sim.result import to_json

if __name__ == "__main__":
    print(to_json(run(repeat=9)))
