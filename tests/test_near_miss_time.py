"""results/near_miss_time.py: an evaluation's failures replayed with a longer time limit."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SPEC = importlib.util.spec_from_file_location("near_miss_time", ROOT / "results" / "near_miss_time.py")
nmt = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(nmt)
HEAD = "episode,target_x,target_y,success,game_time,total_reward,silence,destroyed,closest\n"


def test_failures_keep_the_failed_not_destroyed_episodes_and_mark_the_near_misses(tmp_path):
    csv = tmp_path / "episodes_x.csv"
    csv.write_text(HEAD + "0,3.0,1.0,1,10.0,-100,0.2,0,0.20\n"    # touched: not a failure
                   "1,-1.0,2.0,0,50.0,-900,0.2,0,0.40\n"          # near miss
                   "2,5.0,-3.0,0,50.0,-900,0.2,0,1.70\n"          # farther
                   "3,2.0,2.0,0,12.0,-50,0.2,1,0.30\n")           # destroyed: not replayed
    targets, near = nmt.failures(csv)
    np.testing.assert_array_equal(targets, [[-1.0, 5.0], [2.0, -3.0]])
    np.testing.assert_array_equal(near, [True, False])


def test_summary_counts_the_touches_by_each_mark():
    success = np.array([True, True, True, False, True])
    game_time = np.array([49.0, 55.0, 70.0, 100.0, 90.0])
    # by 50 s: 1; by 60: 2; by 75: 3; at all: 4; never: 1; late touches 55, 70, 90 -> median 70
    assert nmt.summary("r | near", success, game_time) == "| r | near | 5 | 1 / 2 / 3 / 4 | 1 | 70.0 s |"
    assert nmt.summary("r | far", success[:0], game_time[:0]) == "| r | far | 0 | - | - | - |"


def test_replay_of_committed_failures_fails_by_50_s_and_touches_later():
    """Table I's dts seed 0 (3x3): the first 16 near misses of its fixed-target evaluation, replayed at 100 s. They
    failed at 50 s in the evaluation, and do again in the replay up to the chaotic rod's round-off across batches
    (at most 2 of 16); the raised limit takes effect: some touch after 50 s (about half of them do within 25 s)."""
    run = ROOT / "results" / "table1" / "runs" / "dts_3x3_seed0"
    targets, near = nmt.failures(ROOT / "results" / "table1" / "evaluation" / "episodes_dts_3x3_seed0.csv")
    picked = targets[:, near][:, :16]
    assert picked.shape == (2, 16)
    success, game_time = nmt.replay(run, picked, limit=100.0)
    assert (success & (game_time <= 50.0)).sum() <= 2, (success, game_time)
    assert (success & (game_time > 50.0)).sum() >= 3, (success, game_time)
    assert (game_time <= 100.0 + 1e-9).all()


RUN = ROOT / "results" / "table1" / "runs" / "dts_3x3_seed0"  # a committed run at 10,002,432 frames


def _evaluation(tmp_path, frames: int, rows: str, time_limit: float = 50.0):
    """An episodes CSV with its metrics.json, as evaluate.py writes them, for a run at `frames`."""
    csv = tmp_path / "episodes_dts_3x3_seed0.csv"
    csv.write_text(HEAD + rows)
    (tmp_path / "metrics.json").write_text(
        '{"time_limit": %s, "runs": [{"label": "dts_3x3_seed0", "frames": %d}]}' % (time_limit, frames))
    return csv


def test_main_prints_a_row_per_run_under_a_header_of_as_many_columns(tmp_path, capsys):
    csv = _evaluation(tmp_path, 10002432, "0,3.0,1.0,1,10.0,-100,0.2,0,0.20\n")  # no failures: nothing to replay
    nmt.main([str(RUN), str(csv)])
    head, rule, row = capsys.readouterr().out.splitlines()
    assert head == "| run | closest approach | replayed | touched by 50 s / 60 s / 75 s / 100 s | never | median late touch |"
    assert row == "| table1/dts_3x3_seed0 | none | 0 | - | - | - |"
    assert head.count("|") == rule.count("|") == row.count("|")


def test_main_refuses_an_evaluation_of_another_checkpoint_a_short_limit_and_a_bare_csv(tmp_path, capsys):
    rows = "0,3.0,1.0,0,50.0,-100,0.2,0,0.40\n"
    with pytest.raises(SystemExit):  # a 3e6 snapshot's evaluation beside the 1e7 run
        nmt.main([str(RUN), str(_evaluation(tmp_path, 3006464, rows))])
    assert "is the evaluation of a checkpoint at 3006464 frames" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        nmt.main([str(RUN), str(_evaluation(tmp_path, 10002432, rows)), "--limit", "70"])
    assert "--limit 70 is not past the last mark, 75 s" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        nmt.main([str(RUN), str(_evaluation(tmp_path, 10002432, rows, time_limit=30.0))])
    assert "was played with a 30 s limit" in capsys.readouterr().err
    (tmp_path / "metrics.json").unlink()
    with pytest.raises(SystemExit, match="no metrics.json beside it"):
        nmt.main([str(RUN), str(tmp_path / "episodes_dts_3x3_seed0.csv")])
