"""Videos of episodes (spikingsoft.video) and the evaluate.py options that play named targets and film them:
frames counted and sized by hand, MP4s read back by ffmpeg, a write past a file size limit ending in one sentence
with no file under its final name."""

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spikingsoft.errors import ConfigError
from spikingsoft.evaluate_cmd import named_targets, outside_disk, validate
from spikingsoft.video import (episode_frames, frame_shape, frame_times, interpolate, mp4_frames, write_gif,
                               write_mp4)

pytest.importorskip("imageio_ffmpeg")
ROOT = Path(__file__).resolve().parent.parent


def size_of(path) -> tuple[int, int]:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    gen.close()
    return tuple(meta["size"])


def test_frame_times_and_interpolation():
    t = frame_times(18.488, 25)
    assert len(t) == 463 and t[-1] == 18.48  # floor(18.488 · 25) + 1 frames, k / 25 s
    times = np.array([0.01, 0.02, 0.03])
    values = np.array([[0.0, 1.0], [1.0, 3.0], [3.0, 3.0]])
    np.testing.assert_allclose(interpolate(np.array([0.0, 0.015, 0.025, 0.04]), times, values),
                               [[0, 1], [0.5, 2], [2, 3], [3, 3]])  # held at the ends


def trace(seconds=1.0, success=False, m=3):
    """A made-up episode: a straight 10-node body crawling along +x, torques switching sign."""
    tb = np.arange(1, int(seconds * 100) + 1) / 100
    x = np.zeros((len(tb), 10, 3))
    x[:, :, 0] = np.linspace(0, -6, 10)[None] + 0.5 * tb[:, None]
    ts = tb.copy()
    torque = 0.1 * np.sign(np.sin(ts[:, None] * 7 + np.arange(m)))
    return {"body_time": tb, "node_positions": x, "substep_time": ts, "torque": torque,
            "target": np.array([9.0, -4.0]), "success": success, "controller": "dts"}


def test_episode_frames_count_size_and_the_touch():
    frames = list(episode_frames(trace(1.0), width=96, fps=10))
    assert len(frames) == 11 and frames[0].shape == frame_shape(96, 3) == (126, 96, 3)  # 96 + 3·6 + 6 + 6
    assert frames[0].dtype == np.uint8 and not np.array_equal(frames[0], frames[-1])
    ep = trace(1.0, success=True) | {"game_time": 0.62}
    touched = list(episode_frames(ep, width=96, fps=10))
    assert len(touched) == 7  # ends at the touch: 0, 0.1, ..., 0.6 s
    corner = (slice(0, 12), slice(48, 96))  # the top right, where the last frame says "touched at 0.62 s"
    assert (touched[-1][corner] != touched[-2][corner]).any() and (frames[-1][corner] != frames[-2][corner]).any()
    assert np.array_equal(touched[-2][corner], touched[-3][corner])


def test_write_mp4_reads_back_its_frames_and_size(tmp_path):
    frames = list(episode_frames(trace(0.5), width=96, fps=20))
    path, n = write_mp4(tmp_path / "a.mp4", frames, fps=20)
    assert n == 11 and mp4_frames(path) == 11 and size_of(path) == (96, 126)
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]  # no temp file left
    gif, k = write_gif(tmp_path / "a.gif", frames[:5], fps=10)
    from PIL import Image

    with Image.open(gif) as im:
        assert (im.n_frames, im.size, k) == (5, (96, 126), 5)


def test_a_video_past_a_file_size_limit_ends_in_one_sentence_and_leaves_no_file(tmp_path):
    script = ("import sys, numpy as np\n"
              "from spikingsoft.errors import WriteError\n"
              "from spikingsoft.video import write_mp4\n"
              "rng = np.random.default_rng(0)\n"
              "frames = (rng.integers(0, 256, (128, 128, 3), dtype=np.uint8) for _ in range(40))\n"
              "try:\n"
              f"    write_mp4({str(tmp_path / 'v.mp4')!r}, frames, fps=10)\n"
              "except WriteError as e:\n"
              "    sys.exit(f'error: {e}')\n")

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       preexec_fn=limit)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == (f"error: could not write {tmp_path / 'v.mp4'}: the file would "
                                                 "exceed the file size limit (File too large).")
    assert list(tmp_path.iterdir()) == []  # neither the video nor its temp file


def test_named_targets_are_checked_in_one_sentence():
    assert named_targets([[9, -4], [12.5, 5]]) == [(9.0, -4.0), (12.5, 5.0)]
    assert named_targets(None) is None
    for bad, why in (([[9, -4], [12.5]], "[12.5] is not an [x,y] pair of finite numbers"),
                     ([9, -4], "9 is not an [x,y] pair"), ("abc", "it is not a list of targets"),
                     ([], "it is not a list of targets"), ([[1, float("nan")]], "[1,nan] is not an [x,y] pair"),
                     ([[True, 1]], "[True,1] is not")):
        with pytest.raises(ConfigError, match=r"^targets=.* is not valid: " + __import__("re").escape(why)):
            named_targets(bad)
    assert outside_disk([(9.0, -4.0), (12.5, 5.0)], (4.0, 0.0), 8.0) == [(12.5, 5.0)]  # 6.4 and 9.9 m out
    base = {"episodes": 2, "policy": "trained"}
    for key, value, needle in (("video", 3, "video=3 is not valid: it must be a whole number between 0 and "
                                           "episodes=2"), ("video", -1, "video=-1 is not valid"),
                               ("video_fps", 0, "video_fps=0 is not valid"), ("video_size", 97, "video_size=97")):
        with pytest.raises(ConfigError, match=__import__("re").escape(needle)):
            validate(base | {key: value})


def test_evaluate_plays_the_named_targets_and_films_them(tmp_path):
    out = tmp_path / "eval"
    args = ["checkpoint=pretrained/dts_3x3", "targets=[[9,-4],[12.5,5]]", "video=2", "video_size=96",
            "env.time_limit=2.0", "threads=1", f"hydra.run.dir={out}"]
    r = subprocess.run([sys.executable, "evaluate.py", *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "note: (12.5, 5) lies outside the training disk of radius 8 m around (4, 0)." in r.stdout
    rows = (out / "episodes_dts_3x3_seed2.csv").read_text().splitlines()[1:]
    assert [tuple(map(float, row.split(",")[1:3])) for row in rows] == [(9.0, -4.0), (12.5, 5.0)]
    m = json.loads((out / "metrics.json").read_text())
    assert m["episodes"] == 2 and m["targets"] == [[9.0, -4.0], [12.5, 5.0]]
    videos = sorted(out.glob("video_*.mp4"))
    assert [v.name for v in videos] == ["video_dts_3x3_seed2_episode_00000.mp4",
                                        "video_dts_3x3_seed2_episode_00001.mp4"]
    for v in videos:  # neither is reached in 2 s: 2 s at 25 frames/s, from 0 to 2 s
        assert mp4_frames(v) == 51 and size_of(v) == (96, 126)
    assert "targets given: (9, -4), (12.5, 5)" in (out / "table.md").read_text()
    bad = subprocess.run([sys.executable, "evaluate.py", "checkpoint=pretrained/dts_3x3", "targets=[[9,-4],[12.5]]",
                          f"hydra.run.dir={tmp_path / 'bad'}"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120, env={**os.environ, "HYDRA_FULL_ERROR": "0"})
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines()[-1] == (
        "error: targets=[[9,-4],[12.5]] is not valid: [12.5] is not an [x,y] pair of finite numbers; give a list "
        "of [x,y] pairs in metres, e.g. targets=[[9,-4],[12.5,5]].")


def test_without_the_extra_videos_are_refused_in_one_sentence(monkeypatch):
    from spikingsoft.video import ffmpeg_exe

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"^writing videos needs the video extra \(imageio-ffmpeg, which ships "
                                          r"ffmpeg\), not installed: \.venv/bin/pip install -e '\.\[video\]'\.$"):
        ffmpeg_exe()
