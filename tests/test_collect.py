"""results/collect.py: a finished run and its evaluation go into a results folder; a run collected before is
refreshed in place from a new joint evaluation; a run that was not evaluated is refused with one sentence."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUN = ROOT / "results" / "table1" / "ppo_sb3" / "runs" / "dts_3x3_seed0"  # a committed, finished run: 10,002,432 frames


def write_evaluation(ev: Path, checkpoint: Path, success: float) -> None:
    """An evaluate.py output folder with one run's entry (the fields collect.py reads) and its episodes CSV."""
    ev.mkdir(parents=True)
    entry = {"label": "dts_3x3_seed0", "controller": "dts", "snake": "3x3", "seed": 0, "policy": "trained",
             "metrics": {"episodes": 1000, "success_rate": success}, "checkpoint": str(checkpoint)}
    (ev / "metrics.json").write_text(json.dumps({"runs": [entry], "episodes": 1000, "eval_seed": 2024}))
    (ev / "table.md").write_text(f"| dts | {success} |\n")
    (ev / "episodes_dts_3x3_seed0.csv").write_text(f"episode,success\n0,{success}\n")


def collect(*args: Path | str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "results" / "collect.py"), *map(str, args)],
                          capture_output=True, text=True)


def test_collect_copies_a_run_then_refreshes_it_in_place(tmp_path):
    src = tmp_path / "outputs" / "dts_3x3_seed0"
    shutil.copytree(RUN, src)
    write_evaluation(tmp_path / "ev1", src / "checkpoint.pt", 0.5)
    out = tmp_path / "table"
    r = collect(out, tmp_path / "ev1", f"{src}=dts_3x3_seed0")
    assert r.returncode == 0, r.stderr
    dst = out / "runs" / "dts_3x3_seed0"
    for f in ("checkpoint.pt", "sb3_model.zip", "vecnormalize.pkl", "logs/csv/scalars/episode_reward.csv"):
        assert (dst / f).read_bytes() == (src / f).read_bytes(), f
    first = json.loads((dst / "metrics.json").read_text())
    committed = json.loads((RUN / "metrics.json").read_text())
    assert first["metrics"]["success_rate"] == 0.5
    assert first["frames"] == committed["frames"] == 10_002_432
    assert abs(first["training_seconds"] - committed["training_seconds"]) < 1e-6  # summed from the same CSVs
    assert (out / "evaluation" / "episodes_dts_3x3_seed0.csv").read_text().endswith("0,0.5\n")

    # evaluated again beside other runs, from its place in the results folder: only metrics.json changes
    write_evaluation(tmp_path / "ev2", dst / "checkpoint.pt", 0.75)
    r = collect(out, tmp_path / "ev2", f"{dst}=dts_3x3_seed0")
    assert r.returncode == 0, r.stderr
    second = json.loads((dst / "metrics.json").read_text())
    assert second["metrics"]["success_rate"] == 0.75 and second["frames"] == first["frames"]
    assert second["checkpoint"] == str(dst / "checkpoint.pt")
    assert (dst / "checkpoint.pt").read_bytes() == (RUN / "checkpoint.pt").read_bytes()
    assert (out / "evaluation" / "table.md").read_text() == "| dts | 0.75 |\n"


def test_collect_refuses_a_run_the_evaluation_did_not_play(tmp_path):
    write_evaluation(tmp_path / "ev", tmp_path / "elsewhere" / "checkpoint.pt", 0.5)
    r = collect(tmp_path / "table", tmp_path / "ev", RUN)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip() == (f"collect.py: {RUN} is not among the checkpoints evaluated in {tmp_path / 'ev'}/"
                                f"metrics.json; evaluate it there first (evaluate.py \"checkpoint=[...,{RUN},...]\").")
    assert not (tmp_path / "table" / "runs").exists()
