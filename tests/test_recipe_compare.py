"""results/recipe_compare.py: two recipes' evaluations side by side, checked on hand-made evaluation folders."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEAD = "episode,target_x,target_y,success,game_time,total_reward,silence,destroyed,closest\n"


def evaluation(folder: Path, seed: int, points: dict[int, float], final_csv: str | None = None) -> None:
    """An evaluate.py output folder: one metrics.json entry per (frames, success), the last with its episodes."""
    folder.mkdir(parents=True)
    label = f"dts_3x6_seed{seed}"
    runs = [{"label": label, "seed": seed, "frames": f, "metrics": {"success_rate": v},
             "episodes_csv": f"/elsewhere/episodes_{label}.csv" if final_csv and f == max(points) else None}
            for f, v in points.items()]
    (folder / "metrics.json").write_text(json.dumps({"runs": runs, "eval_seed": 2024}))
    if final_csv:
        (folder / f"episodes_{label}.csv").write_text(HEAD + final_csv)


def compare(*args):
    return subprocess.run([sys.executable, str(ROOT / "results" / "recipe_compare.py"), *args], capture_output=True,
                          text=True)


def test_two_recipes_per_seed_with_welch_and_fisher(tmp_path):
    episodes = ("0,3.0,1.0,1,10.0,-100,0.2,0,0.20\n"     # ahead, touched
                "1,-1.0,3.0,1,30.0,-500,0.1,0,0.24\n"    # behind, touched at y > 0
                "2,-2.0,-3.0,0,50.0,-900,0.4,0,0.40\n")  # behind, a near miss
    evaluation(tmp_path / "a" / "s0_snapshots", 0, {3006464: 0.80})
    evaluation(tmp_path / "a" / "s0_2024", 0, {10002432: 0.90}, episodes)
    evaluation(tmp_path / "a" / "s1_2024", 1, {3002368: 0.70, 10000000: 0.92})
    evaluation(tmp_path / "b" / "s0_2024", 0, {2998272: 0.60, 10002432: 0.80})
    evaluation(tmp_path / "b" / "s1_2024", 1, {3006464: 0.64, 10002432: 0.84})
    out = tmp_path / "cmp.md"
    r = compare("--group", "new", str(tmp_path / "a" / "*"), "--group", "old", str(tmp_path / "b" / "*"),
                "--bar", "0.88", "--out", str(out), "--plot", str(tmp_path / "cmp.png"))
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0].startswith("| recipe | seed | 3e6 | 1e7 | x < 0")  # snapshots a few frames apart share a column
    assert lines[2] == "| new | 0 | 80.0% | 90.0% | 50.0% (1 : 0) | 1: 1 / 0 / 0 |"
    assert lines[3] == "| new | 1 | 70.0% | 92.0% | - | - |"  # no episodes CSV beside its final
    # means, population std across seeds, Welch's t: at 3e6 (0.75 vs 0.62, each ± 0.05 and 0.02) by hand
    t = (0.75 - 0.62) / ((0.05 ** 2 * 2 + 0.02 ** 2 * 2) / 2) ** 0.5
    row = next(line for line in lines if line.startswith("| 3e6 |"))
    assert row.startswith("| 3e6 | 75.0% ± 5.0 (2) | 62.0% ± 2.0 (2) | ") and f"{t:.2f}," in row
    # final >= 88%: 2 of 2 against 0 of 2, Fisher one-sided p = 1 / C(4, 2)
    assert "Final success >= 88.0%: new 2 of 2, old 0 of 2 (Fisher exact, one-sided: p = 0.167)." in lines
    assert (tmp_path / "cmp.png").stat().st_size > 1000


def test_a_checkpoint_evaluated_twice_or_no_folder_is_refused(tmp_path):
    evaluation(tmp_path / "a" / "x", 0, {3006464: 0.8})
    evaluation(tmp_path / "a" / "y", 0, {3006464: 0.7})
    r = compare("--group", "new", str(tmp_path / "a" / "*"))
    assert r.returncode == 1 and "dts_3x6_seed0 at 3006464 frames is evaluated twice" in r.stderr
    r = compare("--group", "new", str(tmp_path / "none" / "*"))
    assert r.returncode == 1 and "no evaluation folder" in r.stderr
    r = compare("--group", "new", str(tmp_path / "a" / "x"), "--bar", "88")
    assert r.returncode == 2 and "--bar 88.0 is not a success rate" in r.stderr


def test_snapshots_of_a_large_update_share_the_column_of_their_mark():
    """ppo=gpu's snapshots come up to an update (131,072 frames) past their mark; the default's 8192."""
    sys.path.insert(0, str(ROOT / "results"))
    from recipe_compare import bucket, label

    assert [label(bucket(f)) for f in (1007616, 1048576, 2998272, 3014656, 5111808, 7077888, 10002432, 10092544)] \
        == ["1e6", "1e6", "3e6", "3e6", "5e6", "7e6", "1e7", "1e7"]
    assert bucket(7004160) == 7_000_000 and bucket(0) == 0
