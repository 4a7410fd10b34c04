"""3D animation (issue 6): geometry from the model's kinematics, HTML player in headless Chromium, movies."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.viz.animation import frames, write_html, write_movie

ARTIFACTS = Path(__file__).parents[1] / "out" / "test-artifacts"


@pytest.fixture(scope="module")
def furuta_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drop")
    experiment.run("furuta-drop").result.save(folder)
    return folder


def test_frames_follow_the_kinematics(furuta_run):
    """Arm tip at distance l1 from the axis in the horizontal plane, pendulum of length l2."""
    fr = frames(furuta_run, fps=20)
    base, arm, tip = (fr.names.index(n) for n in ("base", "arm_tip", "pendulum_tip"))
    arm_len = np.linalg.norm(fr.points[:, arm] - fr.points[:, base], axis=1)
    pend_len = np.linalg.norm(fr.points[:, tip] - fr.points[:, arm], axis=1)
    assert np.allclose(arm_len, 0.1729) and np.allclose(pend_len, 0.24)
    assert np.allclose(fr.points[:, arm, 2], 0.0)
    assert fr.t[1] - fr.t[0] == pytest.approx(0.05)


def test_closed_chain_frames_keep_the_loop_closed(tmp_path):
    experiment.run("fivebar-spherical-lqr").result.save(tmp_path)
    fr = frames(tmp_path, fps=10)
    e1, e5, end = (fr.names.index(n) for n in ("elbow1", "elbow5", "end_effector"))
    assert np.allclose(np.linalg.norm(fr.points[:, end] - fr.points[:, e1], axis=1), 0.455, atol=1e-9)
    assert np.allclose(np.linalg.norm(fr.points[:, end] - fr.points[:, e5], axis=1), 0.499, atol=1e-9)


def test_gif_and_mp4_hold_every_frame_and_report_progress(furuta_run, tmp_path):
    """One movie frame per animation frame, the pendulum moving between them; progress counts every frame."""
    import imageio_ffmpeg
    from PIL import Image

    fr = frames(furuta_run, fps=2)
    seen = []
    gif = write_movie(fr, tmp_path / "a.gif", fps=2, progress=lambda done, total: seen.append((done, total)))
    mp4 = write_movie(fr, tmp_path / "a.mp4", fps=2)
    assert seen == [(k + 1, len(fr.t)) for k in range(len(fr.t))]
    assert gif.read_bytes()[:3] == b"GIF" and Image.open(gif).n_frames == len(fr.t)
    assert mp4.read_bytes()[4:8] == b"ftyp"
    reader = imageio_ffmpeg.read_frames(str(mp4))
    side = next(reader)["size"]
    images = [np.frombuffer(b, np.uint8).reshape(side[1], side[0], 3) for b in reader]
    assert len(images) == len(fr.t)
    moved = np.abs(images[0].astype(int) - images[-1].astype(int)).max(axis=2) > 64
    assert 100 < moved.sum() < 0.2 * moved.size  # the links moved, the axes did not
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4"]


def test_an_interrupted_movie_leaves_no_file(furuta_run, tmp_path):
    fr = frames(furuta_run, fps=2)

    def interrupt(done, total):
        if done == 3:
            raise KeyboardInterrupt

    for name in ("a.mp4", "a.gif"):
        with pytest.raises(KeyboardInterrupt):
            write_movie(fr, tmp_path / name, fps=2, progress=interrupt)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fps, rule", [(float("nan"), "finite number > 0"), (0.0, "finite number > 0"),
                                       (float("inf"), "finite number > 0"), (5000.0, "at most the run's 1000")])
def test_a_frame_rate_the_run_cannot_give_is_refused(furuta_run, fps, rule):
    with pytest.raises(ConfigError, match=rf"fps \(--fps\) = {fps!r}: .*{rule}"):
        frames(furuta_run, fps=fps)


def _chromium() -> str | None:
    return os.environ.get("PENDULAB_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.browser
def test_html_player_renders_and_the_slider_moves_the_pendulum(furuta_run, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("headless Chromium not found (Debian package 'chromium'; .ci/run installs it)")
    from playwright.sync_api import sync_playwright

    page_file = write_html(frames(furuta_run, fps=20), tmp_path / "anim.html")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        page = browser.new_page()
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(page_file.as_uri())
        inked = """() => { const c = document.getElementById('view'); const d = c.getContext('2d')
                     .getImageData(0, 0, c.width, c.height).data; let n = 0;
                     for (let i = 0; i < d.length; i += 4) if (d[i] < 200 || d[i + 1] < 200) n++; return n; }"""
        assert page.evaluate(inked) > 500, "the canvas is blank"
        tip0 = page.evaluate("() => window.pendulab.point(0, 2)")
        last = page.evaluate("() => window.pendulab.frames") - 1
        page.eval_on_selector("#slider", f"(s) => {{ s.value = {last}; s.dispatchEvent(new Event('input')); }}")
        assert page.inner_text("#time") == "t = 10.00 s"
        tip1 = page.evaluate(f"() => window.pendulab.point({last}, 2)")
        assert np.hypot(tip1[0] - tip0[0], tip1[1] - tip0[1]) > 20, "moving the slider did not move the pendulum"
        page.screenshot(path=str(ARTIFACTS / "animation.png"))
        page.evaluate("() => window.pendulab.show(0)")
        page.click("#play")
        assert page.inner_text("#play") == "pause"
        page.wait_for_function("() => parseInt(document.getElementById('slider').value) > 0", timeout=10_000)  # it plays
        browser.close()
    assert not errors, errors


def test_animate_keeps_a_file_that_exists_unless_told(furuta_run, tmp_path):
    from test_cli import cli

    movie = tmp_path / "a.gif"
    movie.write_bytes(b"mine")
    out = cli("animate", str(furuta_run), "--gif", str(movie), "--fps", "2", check=False)
    assert out.returncode == 2 and f"--gif = '{movie}': exists; give --overwrite" in out.stderr
    assert movie.read_bytes() == b"mine"
    out = cli("animate", str(furuta_run), "--gif", str(tmp_path), check=False)
    assert out.returncode == 2 and "is a folder" in out.stderr
    cli("animate", str(furuta_run), "--gif", str(movie), "--fps", "2", "--overwrite")
    assert movie.read_bytes()[:3] == b"GIF"
