"""Episodes as videos: frames drawn by `spikingsoft.render`, encoded as MP4 (H.264, by the ffmpeg binary that the
imageio-ffmpeg wheel ships: the `video` extra) or as an animated GIF (Pillow).

An episode trace (`evaluation._episode_trace`: body nodes (T, N+1, 3) in the lab frame at `body_time` (T,), s, at
100 Hz by default; torques (S, m) at `substep_time` (S,)) becomes one frame every 1 / fps s of sim time, k = 0 ...
floor(t_end · fps), the body linearly interpolated between its samples: the scene from above (body, head path,
target at its true radius, sim time, the time of the touch or "not reached in T s") over a strip of the segment
torques of the last `WINDOW` seconds (red +Γ, blue −Γ, full colour at the episode's largest |Γ|; a spiking
controller's spikes show as its stripes).

Every file is written as files.py writes: a temp file in the same folder, checked (the MP4's frame count read back
by ffmpeg), then renamed; a full disk, a quota or a file size limit ends in one sentence and leaves no file under
the final name.
"""

from __future__ import annotations

import errno
import io
import math
import signal
import subprocess
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from .errors import ConfigError
from .files import write_atomic, write_bytes
from .render import Artist, Canvas, scene_extent, top_camera, torque_colors

FPS = 25
"""Frames per second of sim time in evaluate.py's videos."""
WINDOW = 5.0
"""Seconds of torque history in a video's strip."""
EXTRA = "the video extra (imageio-ffmpeg, which ships ffmpeg), not installed: .venv/bin/pip install -e '.[video]'"


def ffmpeg_exe() -> str:
    """The ffmpeg binary inside the imageio-ffmpeg wheel; ConfigError (one sentence) without the extra."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ConfigError(f"writing videos needs {EXTRA}.") from None
    return imageio_ffmpeg.get_ffmpeg_exe()


def frame_times(t_end: float, fps: float) -> np.ndarray:
    """(K,) the frames' sim times, s: k / fps for k = 0 ... floor(t_end · fps)."""
    return np.arange(int(math.floor(t_end * fps + 1e-9)) + 1) / fps


def interpolate(t: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (T, ...) sampled at times (T,), linearly interpolated at t (K,) (held at the ends): (K, ...)."""
    i = np.clip(np.searchsorted(times, t, side="right"), 1, len(times) - 1)
    t0, t1 = times[i - 1], times[i]
    w = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[i - 1] * (1 - w) + values[i] * w


def episode_end(ep: dict) -> float:
    """The sim time, s, the episode's pictures end at: its touch (`game_time`, when the trace carries it: the
    snake is frozen from then on), else its last body sample."""
    t_last = float(ep["body_time"][-1])
    return min(float(ep["game_time"]), t_last) if ep.get("success") and "game_time" in ep else t_last


def outcome_text(ep: dict) -> str:
    """'touched at 18.49 s', 'not reached in 50 s' or 'destroyed at 3.5 s' for a traced episode."""
    t = episode_end(ep)
    if ep.get("destroyed"):
        return f"destroyed at {t:.1f} s"
    return f"touched at {t:.2f} s" if ep["success"] else f"not reached in {t:.0f} s"


def episode_frames(ep: dict, width: int = 480, fps: float = FPS, title: str | None = None,
                   extent: tuple[float, float, float, float] | None = None, supersample: int = 1,
                   success_radius: float = 0.25) -> Iterator[np.ndarray]:
    """The frames (H, width, 3) uint8 of one episode trace (module docstring), H = width + the torque strip, both
    even (H.264's 4:2:0 wants even sizes). `extent` (x0, x1, y0, y1), m: the ground shown (default: the training
    disk, the start body, the target and the path)."""
    width += width % 2
    x, t_body = np.asarray(ep["node_positions"], dtype=np.float64), np.asarray(ep["body_time"], dtype=np.float64)
    target = np.asarray(ep["target"], dtype=np.float64)
    if extent is None:
        extent = scene_extent(np.concatenate((x[0, :, :2], x[:, 0, :2], target[None])))
    art = Artist(top_camera(extent, width, width), supersample=supersample)
    art.target(target, success_radius)
    layer = art.base.copy()  # the head's path so far is drawn into it, a piece per frame
    torque = np.asarray(ep["torque"], dtype=np.float64)
    t_sig = np.asarray(ep["substep_time"], dtype=np.float64)
    scale = float(np.abs(torque).max()) or 1.0
    m = torque.shape[1]
    row, strip_h = strip_rows(width, m)
    label = f"torque, last {WINDOW:g} s (red +, blue -, full at {scale:.3g} N m)"
    columns = np.arange(width) / width * WINDOW - WINDOW  # each strip column's time before the frame, s
    last = 0
    times = frame_times(episode_end(ep), fps)
    for t in times:
        nodes = interpolate(np.array([t]), t_body, x)[0]
        upto = int(np.searchsorted(t_body, t, side="right"))
        pts = np.concatenate((x[max(last - 1, 0):upto, 0, :2], nodes[None, 0, :2]))
        art.path(layer, pts)
        last = upto
        c = layer.copy()
        art.body(c, nodes)
        art.overlay(c, time=t, title=title, note=outcome_text(ep) if t == times[-1] else None)
        scene = c.to_uint8()
        yield np.concatenate((scene, torque_strip(t + columns, t_sig, torque, scale, width, strip_h, row, label)))


def strip_rows(width: int, segments: int) -> tuple[int, int]:
    """(px per segment row, the strip's height in px, even) of a `width`-pixel video of a snake of `segments`: a
    row of max(6, width // 40) px per segment, one more for the label, 6 px of margin."""
    row = max(6, width // 40)
    h = segments * row + row + 6
    return row, h + h % 2


def frame_shape(width: int, segments: int) -> tuple[int, int, int]:
    """(H, W, 3) of a video frame: the square scene (width made even) over the torque strip."""
    width += width % 2
    return width + strip_rows(width, segments)[1], width, 3


def torque_strip(times: np.ndarray, t_sig: np.ndarray, torque: np.ndarray, scale: float, width: int, height: int,
                 row: int, label: str) -> np.ndarray:
    """(height, width, 3) uint8: one row of `row` px per segment, each column the torque (S, m) sampled at t_sig
    (S,) nearest before `times` (width,), s (blank before the episode), coloured by `torque_colors`; the label
    above."""
    c = Canvas(width, height, background=(1.0, 1.0, 1.0))
    c.text(label, 4, 1, size=row * 0.9, color=(0.35, 0.35, 0.35))
    idx = np.searchsorted(t_sig, times, side="right") - 1
    colors = torque_colors(torque[np.clip(idx, 0, len(t_sig) - 1)], scale)  # (width, m, 3)
    colors[idx < 0] = 1.0
    band = np.repeat((colors.transpose(1, 0, 2) * 255 + 0.5).astype(np.uint8), row, axis=0)  # (m·row, width, 3)
    band[row - 1::row] = 190  # a grey line under each segment's row
    c.image(0, height - band.shape[0] - 2, band)
    return c.to_uint8()


# --- encoding ------------------------------------------------------------------------------------------------------
_FFMPEG_ERRORS = (("No space left", errno.ENOSPC), ("File too large", errno.EFBIG), ("quota", errno.EDQUOT),
                  ("Read-only file system", errno.EROFS), ("Permission denied", errno.EACCES))


def _ffmpeg_failure(stderr: str) -> Exception:
    """ffmpeg's complaint as an OSError with the errno it names (a full disk, a file size limit, ...), which
    files.write_atomic turns into its one sentence; any other failure as a RuntimeError (a bug, shown as such)."""
    for needle, code in _FFMPEG_ERRORS:
        if needle.lower() in stderr.lower():
            return OSError(code, f"ffmpeg: {stderr.strip().splitlines()[-1]}")
    return RuntimeError(f"ffmpeg failed: {stderr.strip()[-500:]}")


def encode_mp4(path: str | Path, frames: Iterable[np.ndarray], fps: float) -> int:
    """Encode frames (H, W, 3) uint8 (H and W even) into the MP4 file `path` (H.264, yuv420p); returns the count."""
    exe = ffmpeg_exe()
    it = iter(frames)
    first = next(it)
    h, w = first.shape[:2]
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{fps:g}",
           "-i", "-", "-an", "-c:v", "libx264", "-preset", "veryfast", "-crf", "26", "-pix_fmt", "yuv420p",
           "-movflags", "+faststart", "-f", "mp4", str(path)]
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    n = 0
    try:
        for f in _chain(first, it):
            p.stdin.write(np.ascontiguousarray(f).tobytes())
            n += 1
    except BrokenPipeError:
        pass  # ffmpeg stopped: its stderr says why
    finally:
        try:
            p.stdin.close()
        except BrokenPipeError:
            pass
        err = p.stderr.read().decode(errors="replace")
        rc = p.wait()
    if rc == -signal.SIGXFSZ:  # subprocess restores SIGXFSZ's default in the child: it dies at a file size limit
        raise OSError(errno.EFBIG, "ffmpeg was stopped by the file size limit")
    if rc != 0:
        raise _ffmpeg_failure(err or f"exit status {rc}")
    return n


def _chain(first, rest):
    yield first
    yield from rest


def mp4_frames(path: str | Path) -> int:
    """The number of frames in the video file `path`, read back by ffmpeg (imageio-ffmpeg)."""
    ffmpeg_exe()
    import imageio_ffmpeg

    return int(imageio_ffmpeg.count_frames_and_secs(str(path))[0])


def write_mp4(path: str | Path, frames: Iterable[np.ndarray], fps: float = FPS) -> tuple[Path, int]:
    """frames into the MP4 `path` atomically: encoded into a temp file beside it, its frame count read back, then
    renamed (files.write_atomic; a full disk raises WriteError, one sentence). Returns (path, frames)."""
    count = {}

    def write(tmp: str) -> None:
        count["n"] = encode_mp4(tmp, frames, fps)

    def verify(tmp: str) -> None:
        got = mp4_frames(tmp)
        if got != count["n"]:
            raise ValueError(f"ffmpeg reads {got} frames back of the {count['n']} written")

    return write_atomic(path, write, verify), count["n"]


def write_gif(path: str | Path, frames: Iterable[np.ndarray], fps: float = 10.0, colors: int = 64) -> tuple[Path, int]:
    """frames as an animated GIF (looping, `fps` frames per second of playback, an adaptive palette of `colors`
    shared by all frames), encoded by Pillow in memory and written atomically. Returns (path, frames)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    palette = images[len(images) // 2].quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    quantized = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    buf = io.BytesIO()
    quantized[0].save(buf, format="GIF", save_all=True, append_images=quantized[1:], duration=round(1000 / fps),
                      loop=0, optimize=False, disposal=1)
    return write_bytes(path, buf.getvalue()), len(quantized)


def video_file(label: str, index: int | None = None) -> str:
    """`video_<label>_episode_<index, 5 digits>.mp4` (index None: the glob of all of them), beside the recordings."""
    return f"video_{label}_episode_{'*' if index is None else f'{index:05d}'}.mp4"


class VideoWriter:
    """Collects a run's filmed episodes (`add`, as evaluation.run_episodes hands them over) and writes one MP4 each
    into `folder` with `close()`, named by `video_file`."""

    def __init__(self, folder: str | Path, label: str, fps: float = FPS, width: int = 480, title: str | None = None,
                 success_radius: float = 0.25):
        ffmpeg_exe()  # refused before any episode is played
        self.folder, self.label, self.fps, self.width = Path(folder), label, fps, width
        self.title, self.success_radius = title, success_radius
        self.episodes: list[tuple[int, dict]] = []

    def add(self, index: int, ep: dict) -> None:
        self.episodes.append((index, ep))

    def close(self, game_time: np.ndarray | None = None) -> list[Path]:
        """Write the videos in episode order (`game_time` (E,), s, the evaluation's per episode: a success's video
        ends at its touch); returns their paths. A failed write raises WriteError; the files written before it
        stay, each whole."""
        out = []
        episodes, self.episodes = sorted(self.episodes, key=lambda e: e[0]), []
        for index, ep in episodes:
            if game_time is not None:
                ep = {**ep, "game_time": float(game_time[index])}
            t = ep["target"]
            title = f"{self.title or self.label}, target ({t[0]:.1f}, {t[1]:.1f})"
            frames = episode_frames(ep, self.width, self.fps, title, success_radius=self.success_radius)
            out.append(write_mp4(self.folder / video_file(self.label, index), frames, self.fps)[0])
        return out
