"""Fig. 4 (training reward against frames, mean ± std across seeds) from hand-written fake run folders."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from spikingsoft import figures
from spikingsoft.figures import draw_figure4, find_runs, main, reward_curves, smoothed

PNG = b"\x89PNG\r\n\x1a\n"


def fake_run(folder, controller, snake, seed, frames, rewards):
    """A run folder: checkpoint.pt (identity + config + an empty actor) and the two scalar CSVs.

    frames: {iteration: cumulative frames}; rewards: {iteration: episode reward} (None: no CSV at all).
    """
    seg, nodes = (int(n) for n in snake.split("x"))
    folder.mkdir(parents=True)
    torch.save({"format": 1,
                "identity": {"controller": controller, "snake": snake, "obs_dim": 23, "action_dim": 6},
                "config": {"seed": seed, "controller": {"name": controller},
                           "snake": {"segments": seg, "nodes": nodes}},
                "actor": {}}, folder / "checkpoint.pt")
    csv = folder / "logs" / "csv" / "scalars"
    csv.mkdir(parents=True)
    (csv / "frames.csv").write_text("".join(f"{i},{f}\n" for i, f in frames.items()))
    if rewards is not None:
        (csv / "episode_reward.csv").write_text("".join(f"{i},{r}\n" for i, r in rewards.items()))
    return folder


@pytest.fixture
def runs(tmp_path):
    root = tmp_path / "multirun"
    # dts 3x3, two seeds; seed 0 has no finished episode at iteration 3, seed 1 stops at 200 frames
    fake_run(root / "0_dts_3x3_seed0", "dts", "3x3", 0, {1: 100, 2: 200, 3: 300, 4: 400}, {1: 0, 2: 10, 4: 30})
    fake_run(root / "1_dts_3x3_seed1", "dts", "3x3", 1, {1: 100, 2: 200}, {1: 20, 2: 20})
    fake_run(root / "2_torque_3x3_seed0", "torque", "3x3", 0, {1: 100, 2: 200}, {1: -5, 2: -7})
    fake_run(root / "3_dts_5x3_seed0", "dts", "5x3", 0, {1: 100, 2: 200}, {1: 1, 2: 3})
    fake_run(root / "4_cpg_3x3_seed0", "cpg", "3x3", 0, {1: 100, 2: 200}, None)  # no episode ever finished
    return root


def test_smoothing_is_a_trailing_mean_over_logged_values():
    assert np.allclose(smoothed(np.array([0.0, 10.0, 30.0]), 2), [0.0, 5.0, 20.0])
    assert np.allclose(smoothed(np.array([0.0, 10.0, 30.0]), 10), [0.0, 5.0, 40.0 / 3])
    assert np.allclose(smoothed(np.array([4.0, 8.0]), 1), [4.0, 8.0])


def test_torque_at_another_bound_is_a_curve_of_its_own(runs):
    big = fake_run(runs / "5_torque50_3x3_seed0", "torque", "3x3", 0, {1: 100, 2: 200}, {1: -50, 2: -30})
    ck = torch.load(big / "checkpoint.pt", weights_only=False)
    ck["config"]["controller"]["torque_limit"] = 50.0
    torch.save(ck, big / "checkpoint.pt")
    curves = reward_curves(find_runs([runs]), "method", smooth=1)
    assert list(curves) == ["dts", "torque", "torque50"]
    assert np.allclose(curves["torque"].mean, np.interp(curves["torque"].frames, [100, 200], [-5, -7]))
    assert np.allclose(curves["torque50"].mean, np.interp(curves["torque50"].frames, [100, 200], [-50, -30]))


def test_curves_by_method_match_a_hand_computation(runs, capsys):
    curves = reward_curves(find_runs([runs]), "method", smooth=1)
    assert "cpg" not in curves and "4_cpg_3x3_seed0" in capsys.readouterr().out  # skipped with a note
    assert list(curves) == ["dts", "torque"]  # the paper's order; the 5x3 run is not in the 3x3 comparison
    dts = curves["dts"]
    assert dts.n_seeds == 2 and sorted(dts.ends) == [200.0, 400.0]
    f = dts.frames
    assert len(f) == figures.GRID_POINTS and f[0] == 0 and f[-1] == 200  # to the shorter seed's last frame
    seed0 = np.clip((f - 100) / 10, 0, None)  # 0 up to 100 frames (held), then 0 -> 10 at 200 frames
    seed1 = np.full_like(f, 20.0)
    assert np.allclose(dts.mean, (seed0 + seed1) / 2)
    assert np.allclose(dts.std, np.abs(seed0 - seed1) / 2)  # population std of two values
    assert np.isclose(dts.mean[0], 10) and np.isclose(dts.std[0], 10)
    assert np.isclose(dts.mean[-1], 15) and np.isclose(dts.std[-1], 5)

    torque = curves["torque"]
    assert torque.n_seeds == 1 and np.all(torque.std == 0)
    assert np.allclose(torque.mean, np.interp(torque.frames, [100, 200], [-5, -7]))


def test_smoothing_happens_before_interpolation(runs):
    dts = reward_curves(find_runs([runs]), "method", smooth=2)["dts"]
    f = dts.frames
    seed0 = np.interp(f, [100, 200, 400], [0, 5, 20])  # trailing pairs of the logged rewards 0, 10, 30
    assert np.allclose(dts.mean, (seed0 + 20) / 2)


def test_curves_by_size_keep_dts_runs_only(runs):
    curves = reward_curves(find_runs([runs]), "size", smooth=1)
    assert list(curves) == ["3x3", "5x3"]  # by node count
    assert curves["3x3"].n_seeds == 2 and curves["5x3"].n_seeds == 1


def test_legend_counts_seeds_and_says_when_they_stopped_apart(runs):
    curves = reward_curves(find_runs([runs]), "method", smooth=1)
    assert figures._legend("torque", curves["torque"]) == "torque (1 seed)"
    dts = figures._legend("dts", curves["dts"])
    assert dts.startswith("dts (2 seeds; ") and "drawn to the shortest" in dts


def test_draw_figure4_writes_a_png(runs, tmp_path):
    path = draw_figure4(find_runs([runs]), tmp_path / "left.png", "method")
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000


def test_cli_writes_both_panels(runs, tmp_path, capsys):
    out = tmp_path / "figs"
    main(["figure4", str(runs), "--out", str(out), "--smooth", "1"])
    printed = capsys.readouterr().out
    for name in ("figure4_method.png", "figure4_size.png"):
        path = out / name
        assert f"wrote {path}" in printed
        data = path.read_bytes()
        assert data[:8] == PNG and len(data) > 10_000


def test_cli_skips_an_empty_panel(runs, tmp_path, capsys):
    out = tmp_path / "figs"
    main(["figure4", str(runs / "2_torque_3x3_seed0"), "--out", str(out)])  # a run folder itself; no dts run
    assert (out / "figure4_method.png").is_file() and not (out / "figure4_size.png").exists()
    assert "figure4_size.png not drawn" in capsys.readouterr().out


def test_cli_refuses_a_folder_without_runs_in_one_sentence(tmp_path):
    empty = tmp_path / "nothing_here"
    empty.mkdir()
    with pytest.raises(SystemExit) as e:
        main(["figure4", str(empty), "--out", str(tmp_path / "figs")])
    msg = e.value.code
    assert isinstance(msg, str) and msg.startswith("error: ") and str(empty) in msg and "\n" not in msg
    assert not (tmp_path / "figs").exists()


def test_cli_refuses_runs_without_any_curve(runs, tmp_path):
    """A cpg run that never finished an episode: no panel can be drawn, and the sentence says what a curve needs."""
    given = runs / "4_cpg_3x3_seed0"
    with pytest.raises(SystemExit) as e:
        main(["figure4", str(given), "--out", str(tmp_path / "figs")])
    assert e.value.code == (f"error: none of the 1 runs under {str(given)!r} gives a Fig. 4 curve: a curve needs "
                            "snake 3x3 or controller dts runs that logged episode_reward (a finished episode).")
    with pytest.raises(SystemExit) as e:
        main(["figure4", str(given), "--by", "size", "--out", str(tmp_path / "figs")])
    assert e.value.code.endswith("a curve needs controller dts runs that logged episode_reward (a finished episode).")
    assert not (tmp_path / "figs").exists()


def test_dts_figures_cli_unchanged(tmp_path):
    done = subprocess.run([sys.executable, "-m", "spikingsoft.figures", "--out", str(tmp_path), "--seconds", "2"],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    for name in ("dts_figure3.png", "dts_figure2.png"):
        path = tmp_path / name
        assert f"wrote {path}" in done.stdout
        data = path.read_bytes()
        assert data[:8] == PNG and len(data) > 10_000
    assert not list(tmp_path.glob("figure4_*.png"))


def test_success_figure_reads_curve_csvs_and_refuses_a_malformed_group(tmp_path, capsys):
    from spikingsoft.figures import read_success_curves

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("run,frames,success_rate,game_time_mean\nr0,3000,0.5,30\nr1,1000,0.5,40\nr0,1000,0.25,40\n")
    b.write_text("run,frames,success_rate,game_time_mean\nr,1000,0.75,40\n")
    curves = read_success_curves(a)  # one curve per run (seed), sorted by frames
    assert sorted(curves) == ["r0", "r1"] and curves["r0"][0].tolist() == [1000.0, 3000.0]
    assert curves["r0"][1].tolist() == [0.25, 0.5] and curves["r1"][1].tolist() == [0.5]
    out = tmp_path / "fig" / "success.png"
    main(["success", f"torchrl={a},{b}", f"sb3={b}", "--out", str(out)])
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {out}" in capsys.readouterr().out
    with pytest.raises(SystemExit, match=r"error: 'torchrl' is not LABEL=CSV\[,CSV\.\.\.\]\."):
        main(["success", "torchrl", "--out", str(out)])
