"""3D animation of a saved run: a self-contained HTML player, or an MP4/GIF movie.

The geometry is the model's own compiled kinematics (``CompiledModel.points``, the same
generated code family as the dynamics), evaluated at every frame of ``trajectory.csv``,
so the picture cannot disagree with the simulation. The HTML needs no network and no
library: one canvas, a perspective projection, a time slider and play/pause; drag to orbit.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.outputs import atomic_write
from pendulab.io.records import split_header
from pendulab.systems import resolve


@dataclass
class Frames:
    """Named 3D points per frame (m), the polylines that connect them, and the frame times (s)."""

    t: np.ndarray
    points: np.ndarray  # (frames, points, 3)
    names: tuple[str, ...]
    polylines: list[list[int]]
    title: str


def load_run(folder):
    """``(plant, t, x)`` of a result folder written by ``SimulationResult.save``."""
    folder = Path(folder)
    summary, traj = folder / "summary.json", folder / "trajectory.csv"
    for f in (summary, traj):
        if not f.exists():
            raise ConfigError(f"{folder}: no {f.name}; pass a folder written by `pendulab simulate --out` or reproduce")
    meta = json.loads(summary.read_text())["setup"]
    drawn = meta.get("plant_parameters")  # a perturbed plant records every value it used
    plant = resolve(meta["model"], None if drawn else meta.get("parameter_set"))
    if not hasattr(plant, "compiled"):
        raise ConfigError(f"{meta['model']} is a linear model: there is no geometry to animate")
    if drawn:
        plant = plant.model.plant(plant.params.with_values(**drawn))
    header = [split_header(h)[0] for h in traj.open().readline().strip().split(",")]
    data = np.loadtxt(traj, delimiter=",", skiprows=1, ndmin=2)
    missing = [n for n in plant.state_names if n not in header]
    if missing:
        raise ConfigError(f"{traj}: missing state columns {missing}")
    x = data[:, [header.index(n) for n in plant.state_names]]
    return plant, data[:, header.index("t")], x, meta


def frames(folder, fps: float = 30.0) -> Frames:
    """The run in ``folder`` sampled at ``fps`` frames per second."""
    plant, t, x, meta = load_run(folder)
    return frames_of(plant, t, x, f"{meta.get('name', plant.name)} — {plant.describe()}", fps)


def frames_of(plant, t, x, title: str, fps: float = 30.0) -> Frames:
    """Frames of the states ``x`` (rows at times ``t``) of ``plant``, at ``fps`` frames per second."""
    rate = 1.0 / (t[1] - t[0]) if t.size > 1 else np.inf  # the run's samples per second
    if not 0 < fps < np.inf:
        raise ConfigError(f"fps (--fps) = {fps!r}: must be a finite number > 0")
    if fps > rate * (1 + 1e-9):
        raise ConfigError(f"fps (--fps) = {fps!r}: at most the run's {rate:.6g} samples per second")
    step = max(1, round(rate / fps)) if t.size > 1 else 1
    idx = np.arange(0, t.size, step)
    points = plant.compiled.interpreted.points  # a few hundred frames: as Python, sooner than compiling them
    P = np.array([points(x[k], plant.p) for k in idx])
    names = plant.compiled.point_names
    skeleton = plant.model.system.skeleton or (tuple(names),)
    lines = [[names.index(n) for n in line] for line in skeleton]
    return Frames(t[idx], P, names, lines, title)


def player_html(fr: Frames) -> str:
    """The self-contained player page for ``fr``."""
    payload = {"t": np.round(fr.t, 6).tolist(), "p": np.round(fr.points, 6).tolist(), "lines": fr.polylines,
               "names": list(fr.names), "title": fr.title}
    return _PLAYER.replace("__DATA__", json.dumps(payload)).replace("__TITLE__", fr.title)


def write_html(fr: Frames, path) -> Path:
    """Self-contained player: canvas, slider, play/pause; plays offline. Written whole (beside, then renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = player_html(fr).encode()
    atomic_write(path, lambda f: f.write(text))
    return path


def write_movie(fr: Frames, path, fps: float = 30.0, progress=None) -> Path:
    """MP4 (H.264, ffmpeg from imageio-ffmpeg) or GIF (Pillow) by the file suffix, via Matplotlib 3D.

    The axes are drawn once; each frame restores them and draws only the links and the time
    (blitting), and its pixels go straight to the encoder. ``progress(done, total)`` is called
    after each frame. The file appears only when complete (written beside it, then renamed).
    """
    path = Path(path)
    if path.suffix not in (".mp4", ".gif"):
        raise ConfigError(f"{path}: the movie must be .mp4 or .gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        images = _rendered(fr, progress)
        if path.suffix == ".gif":
            _write_gif(images, partial, fps)
        else:
            _write_mp4(images, partial, fps)
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)
    return path


_MOVIE_PIXELS = 500  # square frame side; even, as H.264's yuv420p needs


def _rendered(fr: Frames, progress=None):
    """RGB frames (``_MOVIE_PIXELS`` square, uint8) of ``fr``, drawn with blitting on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # deferred: Matplotlib loads only for movies
    from matplotlib.figure import Figure  # deferred: Matplotlib loads only for movies

    fig = Figure(figsize=(5, 5), dpi=_MOVIE_PIXELS / 5)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    lo, hi = fr.points.reshape(-1, 3).min(0), fr.points.reshape(-1, 3).max(0)
    c, r = (lo + hi) / 2, max((hi - lo).max() / 2, 1e-3) * 1.1
    for i, lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        lim(c[i] - r, c[i] + r)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    links = [ax.plot([], [], [], "o-", lw=3, ms=4, animated=True)[0] for _ in fr.polylines]
    clock = fig.text(0.5, 0.94, "", ha="center", fontsize=12, animated=True)
    canvas.draw()  # axes, panes, ticks and the projection the links are drawn with: once
    background = canvas.copy_from_bbox(fig.bbox)
    for k in range(len(fr.t)):
        canvas.restore_region(background)
        for link, line in zip(links, fr.polylines):
            pts = fr.points[k, line]
            link.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            ax.draw_artist(link)
        clock.set_text(f"t = {fr.t[k]:.2f} s")
        fig.draw_artist(clock)
        yield np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        if progress is not None:
            progress(k + 1, len(fr.t))


def _write_mp4(images, path: Path, fps: float) -> None:
    import imageio_ffmpeg  # deferred: ffmpeg loads only for movies

    side = (_MOVIE_PIXELS, _MOVIE_PIXELS)
    encoder = imageio_ffmpeg.write_frames(str(path), side, fps=fps, pix_fmt_in="rgb24", quality=7,
                                          macro_block_size=1, ffmpeg_log_level="error")
    encoder.send(None)  # starts ffmpeg
    try:
        for image in images:
            encoder.send(image)
    finally:
        encoder.close()


def _write_gif(images, path: Path, fps: float) -> None:
    from PIL import Image  # deferred: Pillow loads only for movies

    first, *rest = (Image.fromarray(image).quantize(colors=64) for image in images)
    first.save(path, format="GIF", save_all=True, append_images=rest, duration=round(1000 / fps), loop=0)


_PLAYER = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>
body { font: 14px sans-serif; margin: 12px; background: #fafafa; }
#view { background: #fff; border: 1px solid #ccc; cursor: grab; }
#bar { display: flex; gap: 10px; align-items: center; width: 720px; margin-top: 6px; }
#slider { flex: 1; }
</style></head><body>
<div id="title"></div>
<canvas id="view" width="720" height="540"></canvas>
<div id="bar"><button id="play">play</button><input id="slider" type="range" min="0" value="0" step="1">
<span id="time">t = 0.00 s</span></div>
<script>
const D = __DATA__;
const cv = document.getElementById("view"), g = cv.getContext("2d");
const slider = document.getElementById("slider"), btn = document.getElementById("play");
document.getElementById("title").textContent = D.title;
slider.max = D.t.length - 1;
let az = 0.9, el = 0.45, frame = 0, playing = false, last = null, clock = 0;
const all = D.p.flat(); const lo = [0, 1, 2].map(i => Math.min(...all.map(p => p[i])));
const hi = [0, 1, 2].map(i => Math.max(...all.map(p => p[i])));
const ctr = [0, 1, 2].map(i => (lo[i] + hi[i]) / 2);
const R = Math.max(1e-3, ...[0, 1, 2].map(i => hi[i] - lo[i])) * 0.75;
function project(p) {  // orbit camera about the scene centre, z up
  const x = p[0] - ctr[0], y = p[1] - ctr[1], z = p[2] - ctr[2];
  const xr = x * Math.cos(az) - y * Math.sin(az), yr = x * Math.sin(az) + y * Math.cos(az);
  const depth = yr * Math.cos(el) + z * Math.sin(el), up = -yr * Math.sin(el) + z * Math.cos(el);
  const s = 300 / (3 * R - depth) * R * 1.2;
  return [cv.width / 2 + s * xr / R * 1.0, cv.height / 2 - s * up / R * 1.0];
}
function draw() {
  g.fillStyle = "#ffffff"; g.fillRect(0, 0, cv.width, cv.height);
  g.strokeStyle = "#dddddd"; g.lineWidth = 1;  // floor grid at the lowest point
  for (let i = -4; i <= 4; i++) {
    const a = project([ctr[0] + i * R / 4, ctr[1] - R, lo[2]]), b = project([ctr[0] + i * R / 4, ctr[1] + R, lo[2]]);
    const c = project([ctr[0] - R, ctr[1] + i * R / 4, lo[2]]), d = project([ctr[0] + R, ctr[1] + i * R / 4, lo[2]]);
    g.beginPath(); g.moveTo(...a); g.lineTo(...b); g.moveTo(...c); g.lineTo(...d); g.stroke();
  }
  const P = D.p[frame];
  const colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];
  D.lines.forEach((line, k) => {
    g.strokeStyle = colors[k % colors.length]; g.lineWidth = 6; g.lineCap = "round";
    g.beginPath(); line.forEach((i, j) => { const q = project(P[i]); j ? g.lineTo(...q) : g.moveTo(...q); }); g.stroke();
    g.fillStyle = "#333"; line.forEach(i => { const q = project(P[i]); g.beginPath(); g.arc(q[0], q[1], 4, 0, 6.3); g.fill(); });
  });
  document.getElementById("time").textContent = "t = " + D.t[frame].toFixed(2) + " s";
}
function show(k) { frame = Math.max(0, Math.min(D.t.length - 1, k)); slider.value = frame; draw(); }
slider.addEventListener("input", () => show(parseInt(slider.value)));
btn.addEventListener("click", () => { playing = !playing; btn.textContent = playing ? "pause" : "play"; last = null;
  clock = D.t[frame]; if (playing) requestAnimationFrame(tick); });
function tick(ts) {  // real-time playback: a clock advanced by the frame timestamps
  if (!playing) return;
  if (last === null) last = ts;
  clock += (ts - last) / 1000; last = ts;
  let k = frame; while (k < D.t.length - 1 && D.t[k + 1] <= clock) k++;
  show(k); if (k >= D.t.length - 1) { playing = false; btn.textContent = "play"; return; }
  requestAnimationFrame(tick);
}
let drag = null;
cv.addEventListener("mousedown", e => drag = [e.clientX, e.clientY, az, el]);
window.addEventListener("mouseup", () => drag = null);
window.addEventListener("mousemove", e => { if (!drag) return;
  az = drag[2] + (e.clientX - drag[0]) * 0.01; el = Math.max(-1.5, Math.min(1.5, drag[3] + (e.clientY - drag[1]) * 0.01)); draw(); });
window.pendulab = { show, frames: D.t.length, point: (k, i) => project(D.p[k][i]) };
draw();
</script></body></html>
"""
