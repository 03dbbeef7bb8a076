"""The renderer (spikingsoft.render) against hand computations, and the pictures the envs give: gymnasium's
render_mode="rgb_array" filmed by RecordVideo (single and vector env) and the TorchRL env's pixels recorded by
VideoRecorder into a CSV logger, each video read back."""

import math

import numpy as np
import pytest
import torch

from spikingsoft.errors import ConfigError
from spikingsoft.render import (BODY, TARGET, Artist, Canvas, diagonal_camera, scene_extent, text_bitmap,
                                top_camera)

FAST = {"control_hz": 20.0, "time_limit": 0.5}
"""10 env steps of 50 substeps an episode."""


def test_top_camera_maps_the_extent_onto_the_picture():
    cam = top_camera((-2.0, 8.0, -3.0, 2.0), width=200)
    assert (cam.width, cam.height, cam.scale) == (200, 100, 20.0)
    uv, k = cam.project(np.array([[-2.0, 2.0, 0.3], [8.0, -3.0, 0.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(uv, [[0, 0], [200, 100], [40, 40]])  # x right, y up, z ignored
    np.testing.assert_allclose(k, 20.0)


def test_diagonal_camera_looks_at_the_centre_in_perspective():
    cam = diagonal_camera((0.0, 10.0, -5.0, 5.0), width=300)
    uv, k = cam.project(np.array([[5.0, 0.0, 0.0]]))
    np.testing.assert_allclose(uv, [[150, 150]], atol=1e-9)
    eye = np.array(cam.eye)
    near, far = eye + 0.3 * (np.array([5.0, 0, 0]) - eye), eye + 0.9 * (np.array([5.0, 0, 0]) - eye)
    _, ks = cam.project(np.stack((near, far)))
    np.testing.assert_allclose(ks[0] / ks[1], 3.0)  # px per metre falls as 1 / depth
    assert eye[2] > 0 and eye[0] < 5.0  # above and behind the centre


def test_scene_extent_holds_the_points_and_the_disk_at_the_aspect():
    x0, x1, y0, y1 = scene_extent(np.array([[12.5, 5.0], [-6.0, 0.0]]), margin=1.0, disk=(4.0, 0.0, 8.0))
    assert (x0, x1) == (-7.0, 13.5) and math.isclose(y1 - y0, x1 - x0) and y0 < -9.0 and y1 > 9.0


def test_a_disc_covers_the_integer_points_within_its_radius():
    c = Canvas(40, 30, background=(0.0, 0.0, 0.0))
    c.discs(np.array([[10.0, 12.0]]), 3.0, (1.0, 1.0, 1.0))
    img = c.to_uint8()
    expect = {(12 + dy, 10 + dx) for dy in range(-4, 5) for dx in range(-4, 5) if dx * dx + dy * dy <= 9.25}
    got = {tuple(p) for p in np.argwhere(img[..., 0] == 255)}
    assert got == expect and len(expect) == 29


def test_supersampling_averages_the_subpixels():
    c = Canvas(4, 4, supersample=2, background=(0.0, 0.0, 0.0))
    c.rect(0.5, 0, 1, 1, (1.0, 1.0, 1.0))  # the right half of pixel (0, 0)
    assert c.img.shape == (8, 8, 3) and c.to_uint8()[0, 0, 0] == 128 and c.to_uint8()[0, 1, 0] == 0


def test_a_frame_draws_the_body_and_the_target_at_its_true_radius():
    cam = top_camera((-7.0, 13.0, -10.0, 10.0), width=400)  # 20 px/m
    art = Artist(cam)
    art.target((9.0, -4.0), 0.25)
    nodes = np.stack((np.linspace(0.0, -6.0, 10), np.zeros(10), np.zeros(10)), -1)
    img = art.frame(nodes, time=1.5, torque=np.array([0.1, -0.1, 0.0]))
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    red = np.all(img == np.round(np.array(TARGET) * 255).astype(np.uint8), axis=-1)
    assert red[int((10 + 4.0) * 20), int((9.0 + 7.0) * 20)]  # the target's centre: row (y1 - y) s, column (x - x0) s
    assert abs(red.sum() / (math.pi * (0.25 * 20) ** 2) - 1) < 0.2  # a disc of radius 0.25 m = 5 px
    purple = np.all(img == np.round(np.array(BODY) * 255).astype(np.uint8), axis=-1)
    rows, cols = np.nonzero(purple)
    assert abs((rows.max() - rows.min() + 1) - 2 * 0.25 * 20) <= 2  # the tube is the rod's diameter thick
    assert abs(cols.min() - (-6.0 + 7.0) * 20) <= 6 and abs(cols.max() - 7.0 * 20) <= 6
    assert text_bitmap("t =  1.50 s", 11).max() > 0.9


def gym_video_frames(path) -> tuple[int, tuple[int, int]]:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    return sum(1 for _ in gen), tuple(meta["size"])


def test_gymnasium_record_video_films_an_episode(tmp_path):
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    import spikingsoft.gym_env  # noqa: F401

    env = gym.make("SpikingSoft/Snake-v0", render_mode="rgb_array", render_size=64, env_params=FAST)
    assert env.metadata["render_modes"] == ["rgb_array"] and env.metadata["render_fps"] == 20.0
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda e: True)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
    steps, done = 0, False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        steps, done = steps + 1, term or trunc
    captured = len(env.recorded_frames)
    env.close()
    assert (steps, captured) == (10, 11)  # 0.5 s at 20 Hz; the reset's frame and one a step
    (video,) = tmp_path.glob("*.mp4")
    n, size = gym_video_frames(video)
    assert size == (64, 64) and n == captured - 1  # moviepy 2.2's writer leaves out a clip's last frame


def test_gymnasium_vector_record_video_films_every_snake(tmp_path):
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("moviepy")
    from gymnasium.wrappers.vector import RecordVideo

    import spikingsoft.gym_env  # noqa: F401

    envs = gym.make_vec("SpikingSoft/Snake-v0", num_envs=2, render_mode="rgb_array", render_size=64,
                        env_params=FAST)
    assert envs.metadata["render_fps"] == 20.0
    frames = envs.render()
    assert len(frames) == 2 and frames[0].shape == (64, 64, 3)
    envs = RecordVideo(envs, str(tmp_path), episode_trigger=lambda e: e == 0)
    envs.reset(seed=0)
    for _ in range(11):  # the 10 steps of the episode, then the autoreset step that starts the next one
        envs.step(envs.action_space.sample())
    envs.close()
    (video,) = tmp_path.glob("*episode-0.mp4")
    n, size = gym_video_frames(video)
    assert size == (128, 64) and n == 10  # both snakes side by side; 11 frames less moviepy's last


def test_rendering_refuses_other_modes_in_one_sentence():
    import gymnasium as gym

    from spikingsoft.gym_env import SingleSnakeEnv, SnakeVectorEnv

    with pytest.raises(ConfigError, match=r"render_mode='ansi' is not supported; accepted: None, 'rgb_array'\."):
        SingleSnakeEnv(render_mode="ansi")
    with pytest.raises(ConfigError, match=r"render_size=7 is not valid: it must be a whole number of pixels"):
        SnakeVectorEnv(2, render_mode="rgb_array", render_size=7)
    env = gym.make("SpikingSoft/Snake-v0", env_params=FAST)
    env.reset(seed=0)
    assert env.unwrapped._painter is None and env.unwrapped.render() is None  # nothing drawn or kept


def test_torchrl_pixels_are_recorded_by_video_recorder(tmp_path):
    from torchrl.envs import TransformedEnv
    from torchrl.envs.utils import check_env_specs
    from torchrl.record import VideoRecorder
    from torchrl.record.loggers.csv import CSVLogger

    from spikingsoft.env import SnakeEnv
    from spikingsoft.gym_env import make_task

    env = SnakeEnv(make_task(2, "torque", "3x3", env_params=FAST), from_pixels=True, pixels_size=48)
    assert env.observation_spec["pixels"].shape == (2, 48, 48, 3)
    check_env_specs(env)
    logger = CSVLogger("run", log_dir=str(tmp_path), video_format="pt")
    env = TransformedEnv(env, VideoRecorder(logger, tag="snake", in_keys=["pixels"], make_grid=False))
    td = env.rollout(4, break_when_any_done=False)
    env.transform.dump()
    (saved,) = (tmp_path / "run" / "videos").glob("snake_*.pt")
    video = torch.load(saved)
    assert video.shape == (1, 2 * 5, 3, 48, 48) and video.dtype == torch.uint8  # (reset + 4 steps) x 2 snakes
    torch.testing.assert_close(video[0, 2 * 4 + 1], td["next", "pixels"][1, 3].permute(2, 0, 1))  # last, snake 1
    assert not torch.equal(video[0, 0], video[0, 8])  # the snake moved
    plain = SnakeEnv(make_task(2, "torque", "3x3", env_params=FAST))
    assert "pixels" not in plain.observation_spec.keys() and plain.painter is None


def crawl(seconds=4.0, target=(9.0, -4.0), success=True):
    """A made-up traced episode: a straight 10-node body crawling along +x at 1 m/s, 100 Hz."""
    tb = np.arange(1, int(seconds * 100) + 1) / 100
    x = np.zeros((len(tb), 10, 3))
    x[:, :, 0] = np.linspace(0, -6, 10)[None] + tb[:, None]
    return {"body_time": tb, "node_positions": x, "target": np.array(target), "success": success,
            "game_time": seconds, "destroyed": False}


def test_afterimages_fade_from_the_first_body_to_the_opaque_last():
    from spikingsoft.render import BACKGROUND, afterimages

    cam = top_camera((-7.0, 13.0, -10.0, 10.0), width=200)  # 10 px/m
    ep = crawl(4.0)
    img = afterimages(cam, ep["node_positions"], ep["body_time"], 4.0, ep["target"], every=2.0, supersample=1,
                      faint=0.2)
    row = 100  # y = 0
    col = lambda x: int(round((x + 7.0) * 10))  # noqa: E731
    bg, body = np.round(np.array(BACKGROUND) * 255), np.round(np.array(BODY) * 255)
    # bodies at t = 0, 2 (faded) and 4 s (opaque): x = -6 ... 0, -4 ... 2, -2 ... 4; only the first covers x = -5.5
    first = img[row, col(-5.5)].astype(float)
    np.testing.assert_allclose(first, 0.8 * bg + 0.2 * body, atol=1.5)
    np.testing.assert_array_equal(img[row, col(3.5)], body)  # the last body only
    assert np.all(img[row, col(3.5) + 12] == np.round(np.array(BACKGROUND) * 255))  # ahead of the head: ground


def test_figure_panels_and_the_commands_one_sentence(tmp_path):
    from PIL import Image

    from spikingsoft.figures import draw_episodes, main, outcome

    a, b = crawl(4.0), crawl(3.0, target=(12.5, 5.0), success=False)
    assert (outcome(a), outcome(b)) == ("touched at 4.00 s", "not reached in 3 s")
    path = draw_episodes([[(a, "top"), (a, "diagonal")], [(b, "top"), (b, "diagonal")]], ["one", "two"],
                         tmp_path / "f.png", "test")
    with Image.open(path) as im:
        w, h = im.size
    assert 600 < w < 800 and 650 < h < 900  # 2 x 2 panels of 3.2 x 3.35 in (+ title) at 110 dpi
    with pytest.raises(SystemExit, match=r"^error: --every 0 is not valid: it must be a positive number of "):
        main(["figure6", "--every", "0", "--out", str(tmp_path)])


@pytest.mark.slow
def test_figure5_command_draws_the_shipped_policy(tmp_path):
    """The whole command on the shipped dts_3x3 (about 10 s: run by hand with -m slow)."""
    import subprocess
    import sys
    from pathlib import Path

    from PIL import Image

    r = subprocess.run([sys.executable, "-m", "spikingsoft.figures", "figure5", "--out", str(tmp_path)],
                       cwd=Path(__file__).resolve().parent.parent, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("dts_3x3 (") == 4 and f"wrote {tmp_path / 'figure5.png'}" in r.stdout
    with Image.open(tmp_path / "figure5.png") as im:
        assert im.size[0] > 1200 and im.size[1] > 700  # 2 x 4 panels
