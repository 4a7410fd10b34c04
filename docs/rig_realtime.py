"""Record what real time this machine gives a rig: `pendulab rig run furuta-rig` against `pendulab rig emulate`,
10 s at 1 kHz and at 500 Hz, on an idle machine and with two processes burning both cores.

Run: ``.venv/bin/python docs/rig_realtime.py`` (about a minute) writes docs/rig_realtime.json;
``docs/rig_numbers.py`` prints its table into docs/rig.md. The runs depend on the machine and its load:
the JSON records which machine, and the page says so beside the table.
"""

import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

RUN = Path(__file__).with_name("rig_realtime.json")
SHIPPED = Path(__file__).parents[1] / "src" / "pendulab" / "experiments" / "furuta-rig.toml"
BURN = "while True: pass"


def one_run(rate: int, loaded: bool, folder: Path, seconds: float = 10.0) -> dict:
    """The host's summary of one run of furuta-rig at ``rate`` Hz (``loaded``: two busy processes beside it)."""
    exp = folder / f"furuta-rig-{rate}.toml"
    exp.write_text(SHIPPED.read_text().replace("sample_rate = 1000.0", f"sample_rate = {rate:.1f}"))
    cli = [sys.executable, "-m", "pendulab.cli", "rig"]
    burners = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(2 if loaded else 0)]
    emulator = subprocess.Popen([*cli, "emulate", str(exp), "--pty"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    try:
        device = emulator.stdout.readline().split()[1]
        out = subprocess.run([*cli, "run", str(exp), "--port", device, "--duration", str(seconds), "--json", "--out",
                              str(folder / f"run-{rate}-{loaded}")], capture_output=True, text=True)
        summary = json.loads(out.stdout)
        emulator.wait(timeout=30)
    finally:
        for p in [emulator, *burners]:
            p.kill()
    keys = ("rate_hz", "achieved_rate_hz", "on_time", "deadline_misses", "late_samples", "lost_commands",
            "dropped_measurements", "worst_gap_s", "samples", "success", "ended")
    return {"loaded": loaded, **{k: summary[k] for k in keys}}


def record() -> dict:
    from pendulab.benchmarks.loading import _cpu_model
    from pendulab.version import __version__

    with tempfile.TemporaryDirectory() as folder:
        runs = [one_run(rate, loaded, Path(folder)) for rate in (1000, 500) for loaded in (False, True)]
    return {"machine": {"cpu": _cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
                        "pendulab": __version__}, "runs": runs}


if __name__ == "__main__":
    RUN.write_text(json.dumps(record(), indent=1) + "\n")
    print(f"wrote {RUN}")
