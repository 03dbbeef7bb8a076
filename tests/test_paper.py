"""Our evaluations beside the paper's Tables I and II."""

import json

import pytest

from spikingsoft.paper import compare, curve, main


def metrics_file(tmp_path, rows, name="metrics.json"):
    p = tmp_path / name
    p.write_text(json.dumps({"episodes": 1000, "eval_seed": 2024, "time_limit": 50.0, "table": rows}))
    return p


def random_metrics(success, game_time=48.0, game_time_std=6.0, reward=-6000.0, reward_std=4000.0):
    """One evaluation's metrics of random actions (one run: ± over episodes, no silence)."""
    return {"success_rate": success, "game_time_mean": game_time, "game_time_std": game_time_std,
            "total_reward_mean": reward, "total_reward_std": reward_std, "silence_rate": 0.0, "silence_rate_std": 0.0}


def test_ours_stand_under_the_papers_rows(tmp_path):
    three_seeds = {"seeds": 3, "success_rate": 0.8, "success_rate_seed_std": 0.05, "game_time_mean": 20.0,
                   "game_time_mean_seed_std": 1.5, "total_reward_mean": -900.0, "total_reward_mean_seed_std": 50.0,
                   "silence_rate": 0.3, "silence_rate_seed_std": 0.02}
    random = random_metrics(0.046, 48.1, 8.0, -9367.0)
    a = metrics_file(tmp_path, [{"row": "SpikingSoft controller with PPO", "metrics": three_seeds}])
    b = metrics_file(tmp_path, [{"row": "Random action", "metrics": random}], "random.json")
    md = compare("table1", [a, b]).splitlines()
    i = md.index("| SpikingSoft controller with PPO | paper | 5 | 87.60% ± 3.32% | 18.96 ± 12.15 | -843.81 ± 799.27 | "
                 "28.48% ± 8.63% |")
    assert md[i + 1] == "| | **ours** | 3 | 80.00% ± 5.00% | 20.00 ± 1.50 | -900.00 ± 50.00 | 30.00% ± 2.00% |"
    j = md.index("| Random action | paper | 5 | 9.70% ± 2.28% | 46.71 ± 10.19 | -13769.06 ± 9274.31 | 0.00% |")
    assert md[j + 1] == "| | **ours** | - | 4.60% | 48.10 ± 8.00 | -9367.00 ± 4000.00 | 0.00% ± 0.00% |"
    k = md.index("| CPG controller with PPO | paper | 5 | 9.30% ± 3.13% | 47.03 ± 9.90 | -4462.13 ± 3728.16 | "
                 "13.46% ± 6.57% |")
    assert md[k + 1] == "| | **ours** | - | not run | | | |"


def test_missing_metrics_file_is_one_sentence(tmp_path):
    with pytest.raises(SystemExit, match="is not a file: give the metrics.json files evaluate.py wrote"):
        main(["table1", str(tmp_path / "nope.json")])


def run_entry(seed, frames, success, game_time, policy="trained"):
    return {"label": f"dts_3x3_seed{seed}", "controller": "dts", "snake": "3x3", "seed": seed, "policy": policy,
            "frames": frames, "metrics": {"success_rate": success, "game_time_mean": game_time}}


def test_curve_lists_each_runs_checkpoints_by_frames(tmp_path):
    p = tmp_path / "metrics.json"
    p.write_text(json.dumps({"runs": [run_entry(0, 10_002_432, 0.755, 26.52), run_entry(0, 1_007_616, 0.26, 45.5),
                                      run_entry(1, 3_006_464, 0.531, 35.0)]}))
    md, text = curve([p])
    assert text.splitlines() == ["run,frames,success_rate,game_time_mean", "dts_3x3_seed0,1007616,0.260,45.5",
                                 "dts_3x3_seed0,10002432,0.755,26.5", "dts_3x3_seed1,3006464,0.531,35.0"]
    assert md.splitlines()[2] == "| dts_3x3_seed0 | 1.01e+06 | 26.0% | 45.5 |"
    out = tmp_path / "run" / "success_vs_frames.csv"
    main(["curve", str(p), "--out", str(out)])
    assert out.read_text() == text


def test_curve_refuses_an_evaluation_without_frames(tmp_path):
    p = tmp_path / "metrics.json"
    entry = run_entry(0, 1, 0.5, 20.0)
    del entry["frames"]
    p.write_text(json.dumps({"runs": [entry]}))
    with pytest.raises(SystemExit, match="has a run without frames .'dts_3x3_seed0'.: evaluate checkpoints"):
        curve([p])


def test_curve_refuses_a_file_without_runs(tmp_path):
    p = metrics_file(tmp_path, [])
    with pytest.raises(SystemExit, match="holds no evaluated runs: give the metrics.json files evaluate.py wrote"):
        curve([p])


def test_table2_takes_a_one_size_evaluation_by_its_snake(tmp_path):
    """evaluate.py tables a lone snake size by method; Table II still puts it in its size's row."""
    one = {"success_rate": 0.816, "game_time_mean": 27.06, "game_time_std": 15.44, "total_reward_mean": -992.41,
           "total_reward_std": 768.33, "silence_rate": 0.2133, "silence_rate_std": 0.065}
    a = metrics_file(tmp_path, [{"row": "SpikingSoft controller with PPO", "controller": "dts", "policy": "trained",
                                 "snake": "3x6", "metrics": one}])
    md = compare("table2", [a]).splitlines()
    i = md.index("| 6 node 3 segment | paper | 5 | 91.33% ± 0.94% | 21.34 ± 9.88 | -1004.14 ± 770.97 | 21.46% ± 5.14% |")
    assert md[i + 1] == "| | **ours** | 1 | 81.60% | 27.06 ± 15.44 | -992.41 ± 768.33 | 21.33% ± 6.50% |"
    assert md[md.index("| 3 node 3 segment | paper | 5 | 89.33% ± 0.47% | 19.24 ± 11.09 | -805.18 ± 669.44 | "
                       "26.42% ± 7.57% |") + 1] == "| | **ours** | - | not run | | | |"


def test_random_actions_at_another_bound_stand_under_the_random_row(tmp_path):
    """evaluate.py policy=random controller.torque_limit=50 labels its row by the bound; compare puts it beneath the
    paper's random row as a variant of its own, beside the row at the default bound."""
    from spikingsoft.evaluate_cmd import row_label

    r50 = {"policy": "random", "controller": "torque", "snake": "3x3", "method_settings": {"torque_limit": 50.0}}
    assert row_label(r50, "Algorithm") == "Random action (torque_limit=50)"
    assert row_label({**r50, "method_settings": {}}, "Algorithm") == "Random action"
    metrics = random_metrics(0.001, 49.95, 1.58, -5047.0, 164.66)
    a = metrics_file(tmp_path, [{"row": "Random action (torque_limit=50)", "metrics": metrics}], "r50.json")
    b = metrics_file(tmp_path, [{"row": "Random action", "metrics": {**metrics, "success_rate": 0.047}}], "r.json")
    md = compare("table1", [a, b]).splitlines()
    j = md.index("| Random action | paper | 5 | 9.70% ± 2.28% | 46.71 ± 10.19 | -13769.06 ± 9274.31 | 0.00% |")
    assert md[j + 1].startswith("| | **ours** | - | 4.70% |")
    assert md[j + 2].startswith("| (torque_limit=50) | **ours** | - | 0.10% |")


def test_a_row_in_two_evaluations_is_one_sentence(tmp_path):
    """Two metrics.json files that both hold a row would hide one of them (a row averages its seeds within one
    evaluation): refused, naming both files and the row."""
    metrics = random_metrics(0.05)
    a = metrics_file(tmp_path, [{"row": "Random action", "metrics": metrics}], "a.json")
    b = metrics_file(tmp_path, [{"row": "Random action", "metrics": metrics}], "b.json")
    with pytest.raises(SystemExit, match=r"^error: .*a\.json and .*b\.json both hold the row 'Random action': evaluate "
                                         r"that row's runs together"):
        main(["table1", str(a), str(b)])


def test_effort_columns_follow_the_papers_when_ours_have_them(tmp_path):
    two_seeds = {"seeds": 2, "success_rate": 0.8, "success_rate_seed_std": 0.05, "game_time_mean": 20.0,
                 "game_time_mean_seed_std": 1.5, "total_reward_mean": -900.0, "total_reward_mean_seed_std": 50.0,
                 "silence_rate": 0.3, "silence_rate_seed_std": 0.02, "torque_mean": 0.07, "torque_mean_seed_std": 0.002,
                 "work_mean": 9.5, "work_mean_seed_std": 0.25, "spikes_mean": 70123.0, "spikes_mean_seed_std": 1500.0}
    vanilla = random_metrics(0.95, 12.0, 5.0, -300.0, 100.0) | {"torque_mean": 2.5, "torque_std": 1.0,
                                                               "work_mean": 40.0, "work_std": 8.0}
    a = metrics_file(tmp_path, [{"row": "SpikingSoft controller with PPO", "metrics": two_seeds},
                                {"row": "Vanilla with PPO (torque_limit=50)", "metrics": vanilla}])
    md = compare("table1", [a]).splitlines()
    assert md[0].endswith("| Silence Rate ↑ | Mean \\|Γ\\| (N·m) | Work (J) | Spikes |")
    i = md.index("| SpikingSoft controller with PPO | paper | 5 | 87.60% ± 3.32% | 18.96 ± 12.15 | -843.81 ± 799.27 | "
                 "28.48% ± 8.63% | not reported | not reported | not reported |")
    assert md[i + 1] == ("| | **ours** | 2 | 80.00% ± 5.00% | 20.00 ± 1.50 | -900.00 ± 50.00 | 30.00% ± 2.00% | "
                         "0.0700 ± 0.0020 | 9.500 ± 0.250 | 70123 ± 1500 |")
    assert any(line.startswith("| (torque_limit=50) | **ours** |") and line.endswith("| 2.5000 ± 1.0000 | 40.000 ± 8.000 | - |")
               for line in md)
    assert "| | **ours** | - | not run | | | | | | |" in md  # CPG
    # an evaluation from before the effort figures keeps the paper's columns only
    old = metrics_file(tmp_path, [{"row": "Random action", "metrics": random_metrics(0.05)}], "old.json")
    assert compare("table1", [old]).splitlines()[0].endswith("| Silence Rate ↑ |")
