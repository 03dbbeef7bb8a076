"""results/queue.sh: a plan's runs are trained, evaluated and collected one after another; finished runs, comments
and blank lines are skipped; two workers never take the same run."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SMALL = ("ppo=smoke num_envs=4 env.control_hz=20 ppo.steps_per_env=4 ppo.time_limit=0.4 ppo.minibatch_size=8 "
         "ppo.epochs=1 ppo.total_frames=32 ppo.snapshots=[16]")


def queue(plan: Path, **env) -> subprocess.CompletedProcess:
    env = {**os.environ, "PY": sys.executable, "EPISODES": "2", "EVAL_ARGS": "env.compile=false env.time_limit=0.3",
           **env}
    return subprocess.run(["bash", str(ROOT / "results" / "queue.sh"), str(plan)], cwd=ROOT, capture_output=True,
                          text=True, timeout=600, env=env)


def test_queue_trains_evaluates_and_collects_each_run_of_its_plan(tmp_path):
    study = tmp_path / "study"
    done = study / "runs" / "finished_seed9"
    done.mkdir(parents=True)
    (done / "metrics.json").write_text("{}")
    plan = tmp_path / "plan.txt"
    plan.write_text(f"# a plan\n\n{study} finished_seed9 seed=9\n{study} small_seed0 {SMALL} seed=0\n")
    r = queue(plan, TMPDIR=str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "finished_seed9" not in r.stdout and f"nothing left to take in {plan}" in r.stdout
    run = study / "runs" / "small_seed0"
    assert not (study / "in_progress" / "small_seed0").exists()
    entry = json.loads((run / "metrics.json").read_text())
    assert entry["frames"] == 32 and entry["metrics"]["episodes"] == 2 and entry["label"] == "dts_3x3_seed0"
    rows = list(csv.DictReader((study / "evaluation" / "episodes_dts_3x3_seed0.csv").open()))
    assert len(rows) == 2 and sum(int(x["success"]) for x in rows) / 2 == entry["metrics"]["success_rate"]
    curve = (run / "success_vs_frames.csv").read_text().splitlines()
    assert [line.split(",")[:2] for line in curve] == [["run", "frames"], ["dts_3x3_seed0", "16"],
                                                       ["dts_3x3_seed0", "32"]]
    assert (study / "evaluation" / "small_seed0_snapshots" / "metrics.json").is_file()
    assert not list((study / "evaluation" / "small_seed0_snapshots").glob("episodes_*.csv"))
    assert f"checkpoint: {study / 'in_progress' / 'small_seed0' / 'checkpoint.pt'}" in (run / "cli.log").read_text()
    assert done.joinpath("metrics.json").read_text() == "{}"  # untouched


def test_a_run_held_by_another_worker_is_not_taken(tmp_path):
    study = tmp_path / "study"
    plan = tmp_path / "plan.txt"
    plan.write_text(f"{study} busy_seed0 seed=0\n")
    lock = tmp_path / "spikingsoft-queue" / f"{str(study / 'busy_seed0').replace('/', '_')}.lock"
    lock.parent.mkdir()
    holder = subprocess.Popen(["flock", str(lock), "sleep", "60"])
    try:
        for _ in range(50):  # until the holder has the lock
            if subprocess.run(["flock", "-n", str(lock), "true"]).returncode != 0:
                break
            subprocess.run(["sleep", "0.1"])
        r = queue(plan, TMPDIR=str(tmp_path))
    finally:
        holder.kill()
    assert r.returncode == 0 and f"nothing left to take in {plan}" in r.stdout, r.stdout + r.stderr
    assert not study.exists()


def test_a_screen_stops_its_runs_at_train_args_frames_and_evaluates_on_eval_seed(tmp_path):
    study = tmp_path / "study"
    plan = tmp_path / "plan.txt"
    plan.write_text(f"{study} screen_seed0 {SMALL} seed=0\n")
    r = queue(plan, TMPDIR=str(tmp_path), TRAIN_ARGS="stop_at=16", EVAL_SEED="7")
    assert r.returncode == 0, r.stdout + r.stderr
    run = study / "runs" / "screen_seed0"
    entry = json.loads((run / "metrics.json").read_text())
    assert entry["frames"] == 16  # of the plan's 32: stopped with its checkpoint, resumable to the end
    evaluated = json.loads((study / "evaluation" / "screen_seed0_7" / "metrics.json").read_text())
    assert evaluated["eval_seed"] == 7
    assert not (study / "evaluation" / "screen_seed0_2024").exists()
