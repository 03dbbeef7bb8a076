"""Rerun recordings (spikingsoft/recording.py) of synthetic episodes shaped like evaluation._episode_trace's: file
size, `rerun rrd verify`, the head path and the blueprint's Y ranges, without training or simulating."""

import os
import subprocess
import time

import numpy as np
import pytest

from spikingsoft.recording import APP_ID, Recorder, head_path, panel_ranges, rerun_cli

SEGMENTS, NODES = 3, 10  # the 3x3 snake: 3 segments of 3 elements, 10 nodes


def synthetic_episode(seconds=50.0, controller="dts", seed=0, dt=1e-3, substeps=500, record_every=10,
                      signal_every=10, target=(8.0, 3.0)):
    """An episode trace with _episode_trace's keys, shapes and dtypes (float32 task, 2 Hz control, 1 ms substeps):
    node_positions (T, N+1, 3) at body_time (T,), per-segment signals (S, m) at substep_time (S,), head_distance and
    reward (steps,) at step_time (steps,). The head swerves from the origin to the target."""
    rng = np.random.default_rng(seed)
    steps = int(round(seconds / (substeps * dt)))
    body_sub = np.arange(record_every, substeps + 1, record_every)
    sig_sub = np.arange(signal_every, substeps + 1, signal_every)
    body_t = np.concatenate([(i * substeps + body_sub) * dt for i in range(steps)])
    sig_t = np.concatenate([(i * substeps + sig_sub) * dt for i in range(steps)])
    T, S = len(body_t), len(sig_t)
    tgt = np.asarray(target, dtype=np.float32)
    s = body_t / seconds
    head = np.stack([tgt[0] * s + 0.3 * np.sin(2 * np.pi * body_t), tgt[1] * s ** 2, np.zeros(T)], axis=1)
    x = head[:, None, :] - np.array([0.1, 0.0, 0.0]) * np.arange(NODES)[None, :, None]
    x = (x + 1e-3 * rng.standard_normal(x.shape)).astype(np.float32)
    spikes = np.where(rng.random((S, SEGMENTS)) < 0.1, rng.choice([-1.0, 1.0], (S, SEGMENTS)), 0.0).astype(np.float32)
    step_time = (np.arange(steps) + 1) * substeps * dt
    head_distance = np.hypot(*(np.interp(step_time, body_t, head[:, k]) - tgt[k] for k in range(2)))
    ep = {"substep_time": sig_t, "body_time": body_t, "node_positions": x, "step_time": step_time,
          "reward": -head_distance + rng.standard_normal(steps), "head_distance": head_distance,
          "target": tgt, "success": True, "controller": controller, "torque": (0.1 * spikes).astype(np.float32)}
    if controller == "dts":
        ep["membrane"] = (1.5 * np.sin(3 * sig_t[:, None] + np.arange(SEGMENTS))
                          + 0.05 * rng.standard_normal((S, SEGMENTS))).astype(np.float32)
        ep["spikes"] = spikes
        ep["u_n"] = np.repeat(-1.0 - rng.random((steps, SEGMENTS)), len(sig_sub), axis=0).astype(np.float32)
        ep["u_p"] = np.repeat(1.0 + rng.random((steps, SEGMENTS)), len(sig_sub), axis=0).astype(np.float32)
    else:
        for key in ("cpg_extensor", "cpg_flexor"):
            ep[key] = (0.5 + 0.5 * np.sin(2 * np.pi * sig_t[:, None] + rng.random(SEGMENTS))).astype(np.float32)
    return ep


def write(folder, *episodes):
    """The Recorder's files for these episodes (indices 0, 1, ...), in episode order."""
    rec = Recorder(folder, "synthetic")
    for i, ep in enumerate(episodes):
        rec.add(i, ep)
    return rec.close()


def entity_rows(store, entity):
    """(times in s, component column as Python lists) of an entity's temporal rows, in time order."""
    times, values = [], []
    for ch in store.stream().to_chunks():
        if ch.entity_path == entity and not ch.is_static:
            rb = ch.to_record_batch()
            data = [n for n in rb.schema.names if ":" in n]
            assert len(data) == 1, data
            times += list(rb.column("sim_time").cast("int64").to_numpy() / 1e9)  # duration[ns]
            values += rb.column(data[0]).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


@pytest.mark.parametrize("controller", ["dts", "cpg"])
def test_synthetic_episode_has_the_keys_shapes_and_dtypes_of_a_played_one(controller):
    """The synthetic episodes these tests record stand for what evaluate.py records: a real 1 s episode of the 3x3
    snake (a random policy, the target out of reach, traced as evaluate.py's defaults do) has the same keys, and
    every array the same shape and dtype."""
    import torch

    from spikingsoft.config import build_task
    from spikingsoft.evaluation import random_policy, run_episodes

    cfg = {"controller": {"name": controller}, "snake": {"segments": 3, "nodes": 3}, "env": {"time_limit": 1.0},
           "dtype": "float32", "device": "cpu"}
    task = build_task(cfg, num_envs=1, seed=0)
    traces = []
    run_episodes(task, random_policy(task, 0), torch.tensor([[8.0], [3.0]], dtype=torch.float64), record=1,
                 on_record=lambda i, ep: traces.append(ep), trace_every=10, signal_every=10)
    (played,) = traces
    synthetic = synthetic_episode(seconds=1.0, controller=controller)
    assert sorted(played) == sorted(synthetic)
    for k, v in played.items():
        w = synthetic[k]
        if isinstance(v, np.ndarray):
            assert (v.shape, v.dtype) == (w.shape, w.dtype), k
            if k.endswith("time"):
                np.testing.assert_allclose(v, w, rtol=0, atol=1e-12, err_msg=k)
        else:
            assert type(v) is type(w), k
    assert played["node_positions"].shape == (100, NODES, 3) and played["step_time"].tolist() == [0.5, 1.0]


def test_fifty_second_episode_is_small_and_verifies_quickly(tmp_path):
    (path,) = write(tmp_path, synthetic_episode())
    size = os.path.getsize(path)
    assert size < 5e6, f"{size / 1e6:.1f} MB"
    env = {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "warn"}
    t0 = time.perf_counter()
    r = subprocess.run([*rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, env=env,
                       timeout=60)
    took = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr[-2000:]
    assert took < 30, f"rrd verify took {took:.1f} s"


def test_head_path_grows_to_the_final_head_and_blueprint_is_saved(tmp_path):
    from rerun.chunk import RrdReader

    ep = synthetic_episode()
    rrd = RrdReader(write(tmp_path, ep)[0])
    assert [b.application_id for b in rrd.blueprints()] == [APP_ID]
    (rec,) = rrd.recordings()
    store = rrd.store(store=rec)
    t, strips = entity_rows(store, "/world/snake/head_path")
    head = ep["node_positions"][:, 0]
    assert len(t) == 100 and t[-1] == pytest.approx(ep["body_time"][-1])  # one update per 0.5 s, the last at the end
    np.testing.assert_allclose(strips[-1][0][-1], head[-1], atol=1e-6)  # ends at the final head
    np.testing.assert_allclose(strips[-1][0][0], head[0], atol=1e-6)  # starts where the head started
    lengths = [len(s[0]) for s in strips]
    assert all(np.diff(lengths) > 0) and lengths[-1] == 501  # a point per 0.1 s, plus the first and the current head
    assert sum(lengths) < 30_000  # O(T) per update, not O(T) per body frame
    for ti, s in zip(t[::10], strips[::10]):  # each update ends at the head of that frame
        i = int(np.argmin(abs(ep["body_time"] - ti)))
        np.testing.assert_allclose(s[0][-1], head[i], atol=1e-6)
    tb, bodies = entity_rows(store, "/world/snake/body")
    assert len(tb) == 5000 and len(bodies[-1][0]) == NODES


def test_panel_ranges_contain_their_signals():
    ep = synthetic_episode(seconds=5.0)
    r = panel_ranges(ep)

    def inside(key, *signals):
        v = np.concatenate([np.ravel(ep[s]) for s in signals])
        lo, hi = r[key]
        assert lo <= v.min() and v.max() <= hi, (key, r[key], v.min(), v.max())

    inside("membrane_and_thresholds", "membrane", "u_n", "u_p")
    inside("torque", "torque")
    inside("head_distance", "head_distance")
    inside("reward", "reward")
    inside("spikes", "spikes")
    assert r["head_distance"] == (0.0, pytest.approx(1.05 * ep["head_distance"].max()))
    assert r["spikes"] == (-1.2, 1.2) and r["torque"][0] == -r["torque"][1] == pytest.approx(-0.11)
    assert r["reward"][1] - r["reward"][0] < 1.2 * np.ptp(ep["reward"])  # fitted, not a fixed wide range
    assert "cpg" not in r
    cpg = panel_ranges(synthetic_episode(seconds=2.0, controller="cpg"))
    assert set(cpg) == {"cpg", "torque", "head_distance", "reward"} and 0 < cpg["cpg"][1] - cpg["cpg"][0] < 1.2
    # several episodes: the union; non-finite values are ignored; a silent episode still gets a torque range
    far = synthetic_episode(seconds=2.0, target=(-10.0, 5.0), seed=1)
    far["membrane"][3] = np.nan
    far["torque"][:] = 0.0
    both = panel_ranges(ep, far)
    assert both["head_distance"][1] >= far["head_distance"].max() and np.isfinite(both["membrane_and_thresholds"]).all()
    assert panel_ranges(far)["torque"][1] > 0


def test_recorder_writes_one_file_per_episode_sharing_one_layout(tmp_path):
    """One recording per file (the viewer loads one recording of a file that holds several), named by run label and
    episode index; every file's blueprint has the same ranges, covering all the run's episodes, since the viewer
    shares one layout among the recordings open at once; no temporary file is left."""
    from rerun.chunk import RrdReader

    a, b = synthetic_episode(seconds=2.0), synthetic_episode(seconds=2.0, target=(-10.0, 5.0), seed=1)
    rec = Recorder(tmp_path, "dts_3x3_seed0")
    rec.add(3, b)
    rec.add(0, a)
    paths = rec.close()
    assert [p.name for p in paths] == ["recording_dts_3x3_seed0_episode_00000.rrd",
                                       "recording_dts_3x3_seed0_episode_00003.rrd"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [p.name for p in paths]
    expected = panel_ranges(a, b)
    assert panel_ranges(a)["head_distance"] != expected["head_distance"]
    for path, rid, ep in zip(paths, ("dts_3x3_seed0_episode_00000", "dts_3x3_seed0_episode_00003"), (a, b)):
        rrd = RrdReader(path)
        assert [r.recording_id for r in rrd.recordings()] == [rid] and len(rrd.blueprints()) == 1
        got = []
        for ch in rrd.store(store=rrd.blueprints()[0]).stream().to_chunks():
            if ch.entity_path.endswith("/ScalarAxis"):
                got += ch.to_record_batch().column("ScalarAxis:range").to_pylist()
        assert sorted(tuple(g[0]) for g in got) == sorted(expected.values())
        t, _ = entity_rows(rrd.store(store=rrd.recordings()[0]), "/signals/reward")
        np.testing.assert_allclose(t, ep["step_time"], atol=1e-6)  # each file holds its own episode


def test_head_path_of_a_short_or_coarse_trace():
    t = np.array([0.25, 0.5])
    head = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    rows, strips = head_path(t, head)
    assert list(rows) == [1] and strips[0].tolist() == [[0, 0, 0], [1, 0, 0]]
    rows, strips = head_path(np.arange(1, 6) * 1.0, np.arange(15.0).reshape(5, 3))  # a frame per second
    assert list(rows) == [0, 1, 2, 3, 4] and [len(s) for s in strips] == [1, 2, 3, 4, 5]
    assert head_path(np.zeros(0), np.zeros((0, 3)))[1] == []


def test_screenshot_refuses_a_file_of_several_episodes(tmp_path):
    """docs/screenshot.py: the viewer loads one recording of a several-episode file, so the script stops first, in
    one sentence naming the file and how to record one episode (before any viewer starts)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("screenshot", Path(__file__).parent.parent / "docs" / "screenshot.py")
    shot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shot)
    parts = write(tmp_path, synthetic_episode(seconds=2.0), synthetic_episode(seconds=2.0, seed=1))
    rrd = tmp_path / "rec.rrd"  # both episodes in one file, as `rerun rrd merge` (or our recordings before) made it
    env = {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "warn"}
    subprocess.run([*rerun_cli(), "rrd", "merge", *map(str, parts), "-o", str(rrd)], check=True, env=env,
                   capture_output=True)
    with pytest.raises(ValueError, match=r"rec\.rrd holds 2 recorded episodes; .*record=1"):
        shot.screenshot(str(rrd), str(tmp_path / "out.png"))
    assert not (tmp_path / "out.png").exists()
