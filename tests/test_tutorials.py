"""The user guide (issue 6): tutorial code blocks run as written; the site with its API reference builds."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "tutorials" / page).read_text(), re.S)


@pytest.mark.parametrize("page", [pytest.param("furuta.md", marks=pytest.mark.slow), pytest.param("fivebar.md", marks=pytest.mark.slow),
                                  pytest.param("blocks.md", marks=pytest.mark.slow), "firmware.md",
                                  pytest.param("board.md", marks=pytest.mark.slow),
                                  "cartpole.md",
                                  "acrobot.md", "pendubot.md", "reaction-wheel.md",
                                  pytest.param("qube-servo2.md", marks=pytest.mark.slow)])
def test_tutorial_runs(page, tmp_path, monkeypatch):
    if page in ("firmware.md", "board.md") and shutil.which("gcc") is None:
        pytest.skip("the firmware tutorial compiles C: it needs gcc (CI has it)")
    monkeypatch.chdir(tmp_path)
    code = blocks(page)
    assert len(code) >= 5
    namespace = {}
    for i, block in enumerate(code):
        exec(compile(block, f"{page} block {i + 1}", "exec"), namespace)
    if page in ("furuta.md", "fivebar.md"):
        assert list(tmp_path.glob("out/*/animation.html"))


@pytest.mark.slow  # builds the whole site
def test_site_builds_with_api_reference(tmp_path):
    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent))
    if mkdocs is None:
        pytest.skip("mkdocs is not installed (it comes with the test extra)")
    subprocess.run([mkdocs, "build", "--strict", "-q", "-d", str(tmp_path / "site")], cwd=ROOT, check=True)
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("sliding_mode_observer", "energy_swing_up", "simulate_batch", "run_case", "JointFriction"):
        assert name in api
    assert (tmp_path / "site" / "tutorials" / "furuta" / "index.html").exists()


def test_readme_python_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(code) == 1
    namespace = {}
    exec(compile(code[0], "README.md", "exec"), namespace)
    assert (tmp_path / "out" / "mine" / "trajectory.csv").exists()
    assert namespace["lin"].closed_loop(namespace["ctrl"], namespace["obs"]).ss().nstates == 8
