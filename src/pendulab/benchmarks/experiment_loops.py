"""Median seconds of the simulation of shipped experiments, and a checksum of what they computed.

    python -m pendulab.benchmarks.experiment_loops furuta-swingup fivebar-friction-id-dahl [--save DIR]

Times ``simulate`` of each experiment as ``pendulab`` runs it (its plant, initial state, seed and
loop), after one call that compiles or loads the loop; ``--save DIR`` writes each run's
``[x, u]`` as ``DIR/NAME.npy``, to compare two versions of the code bit for bit.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from pendulab.experiment import runner
from pendulab.sim import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="+", help="shipped experiment names or TOML files")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--save", type=Path, help="folder for each run's [x, u] as NAME.npy")
    args = ap.parse_args()
    out = {}
    for name in args.names:
        s = runner.build(runner.load(name))
        run = lambda: simulate(s.sim_plant, s.x0, seed=s.seed, **s.loop)  # noqa: E731
        result = run()
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run()
            times.append(time.perf_counter() - t0)
        out[name] = {"median_s": float(np.median(times)), "sum_abs_x": float(np.abs(result.x).sum())}
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            np.save(args.save / f"{Path(name).stem}.npy", np.hstack([result.x, result.u]))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
