"""The performance record: ``pendulab bench --json`` of each release in ``record/VERSION.json`` beside this
module, its ratios plotted over the versions into ``docs/img/performance-history.png`` (docs/performance.md).

Record a release: ``.venv/bin/pendulab bench --json > src/pendulab/benchmarks/record/$(.venv/bin/python -c
"import pendulab; print(pendulab.__version__)").json``, then ``.venv/bin/python -m pendulab.benchmarks.history``
(in the repository: it writes the docs' figure). Ratios, not times: absolute times move between machines and
with their load.
"""

import json
import sys
from pathlib import Path

RECORD = Path(__file__).parent / "record"
FIGURE = Path(__file__).parents[3] / "docs" / "img" / "performance-history.png"  # in the repository
RATIOS = {  # ratio -> its label; lower is better for every one
    "W2_bare_vs_limit": "W2 bare / limit kernel",
    "W3_engine_per_rollout_vs_single_limit_per_core": "W3 per rollout / (limit / cores)",
    "W3_cli_vs_limit_kernel": "W3 command / limit kernel on every core",
    "W2_mechanism_file_vs_python_system": "W2 mechanism file / Python system",
}


def records(folder: Path = RECORD) -> list[tuple[str, dict]]:
    """``(version, bench output)`` of every recorded release, oldest first."""
    def key(path):
        return tuple(int(p) if p.isdigit() else p for p in path.stem.replace("-", ".").split("."))

    return [(p.stem, json.loads(p.read_text())) for p in sorted(folder.glob("*.json"), key=key)]


def plot(out: Path = FIGURE) -> Path:
    import matplotlib  # deferred: only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: after the backend is chosen

    data = records()
    versions = [v for v, _ in data]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for key, label in RATIOS.items():
        values = [d["workloads"]["ratios"].get(key, float("nan")) for _, d in data]
        ax.plot(versions, values, "o-", label=label)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set_xlabel("pendulab version")
    ax.set_ylabel("ratio (lower is better)")
    ax.set_title("pendulab bench, ratios measured within each run")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(plot(Path(sys.argv[1]) if len(sys.argv) > 1 else FIGURE))
