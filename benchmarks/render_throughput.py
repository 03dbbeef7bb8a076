"""Frames per second of the renderer (spikingsoft.render) at the snake sizes 3x3 and 5x3: evaluate.py's video
frames (480 px, the torque strip, from a real episode of the shipped policy), the same encoded into an MP4, the
envs' live frames (256 px, `render.LivePainter`), and for comparison matplotlib's Agg redrawing one reused figure
of the same picture (the alternative the renderer was measured against).

    python benchmarks/render_throughput.py [--seconds 20] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def matplotlib_fps(ep: dict, frames: int = 60) -> float:
    """Agg, one figure reused: body line, head path, target, grid, a time label; canvas.draw() + buffer copy."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    fig = Figure(figsize=(4.8, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(-7, 13.5)
    ax.set_ylim(-10, 10)
    ax.grid(True)
    ax.add_patch(Circle((4, 0), 8, fill=False))
    ax.add_patch(Circle(tuple(ep["target"]), 0.25, color="r"))
    body, = ax.plot([], [], lw=6, color="purple", solid_capstyle="round")
    path, = ax.plot([], [], lw=1, color="k")
    text = ax.text(-6.5, 9, "")
    x = ep["node_positions"]
    t0 = time.perf_counter()
    for k in range(frames):
        i = min(k * 4, len(x) - 1)
        body.set_data(x[i, :, 0], x[i, :, 1])
        path.set_data(x[:i + 1, 0, 0], x[:i + 1, 0, 1])
        text.set_text(f"t = {ep['body_time'][i]:5.2f} s")
        fig.canvas.draw()
        np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="sim seconds of the episode filmed")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from spikingsoft.evaluate_cmd import traced_episodes
    from spikingsoft.gym_env import make_task
    from spikingsoft.render import LivePainter
    from spikingsoft.video import FPS, episode_frames, write_mp4

    for size in ("3x3", "5x3"):
        _, (ep,) = traced_episodes(f"dts_{size}", [(12.5, 5.0)], time_limit=args.seconds)
        ep = {**ep, "success": False}  # film the whole traced time
        t0 = time.perf_counter()
        n = sum(1 for _ in episode_frames(ep, 480, FPS))
        frame_fps = n / (time.perf_counter() - t0)
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            _, n = write_mp4(Path(d) / "v.mp4", episode_frames(ep, 480, FPS), FPS)
            mp4_s = time.perf_counter() - t0
        task = make_task(1, "dts", size)
        live = LivePainter(task, 256)
        live.update()
        t0 = time.perf_counter()
        for _ in range(200):
            live.frame(0)
        live_fps = 200 / (time.perf_counter() - t0)
        print(f"{size}: video frames 480 px {frame_fps:.0f} frames/s; MP4 of {n} frames ({ep['body_time'][-1]:.1f} s "
              f"at {FPS} frames/s) {mp4_s:.2f} s = {mp4_s * 50 / ep['body_time'][-1]:.1f} s per 50 s episode; "
              f"live env frames 256 px {live_fps:.0f} frames/s; matplotlib Agg 480 px {matplotlib_fps(ep):.0f} "
              "frames/s")


if __name__ == "__main__":
    main()
