"""results/tables_joint.py: a table's joint evaluation from the run folders where its rows were trained."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "results"))
import tables_joint  # noqa: E402


def fake_runs(root: Path, table: str, leave_out: str | None = None) -> None:
    """Finished run folders as the queue leaves them: the 3x3 check's with snapshots, the others with a curve."""
    for _, runs in tables_joint.ROWS[table]:
        for run in runs:
            if run == leave_out:
                continue
            (root / run / "snapshots").mkdir(parents=True, exist_ok=True)
            (root / run / "checkpoint.pt").write_bytes(b"")
            if tables_joint.curve_here(run):
                for frames in (10_002_432, 3006464, 1007616):
                    (root / run / "snapshots" / f"checkpoint_{frames}.pt").write_bytes(b"")
            else:
                (root / run / "success_vs_frames.csv").write_text("run,frames,success_rate,game_time_mean\n")


def test_table1_commands_evaluate_every_row_then_the_random_rows_table_curves_and_figures(tmp_path):
    fake_runs(tmp_path, "table1")
    cmds = tables_joint.commands("table1", episodes=7, threads=2, python="PY", root=tmp_path)
    ev = cmds[0]
    assert ev[:2] == ["PY", "evaluate.py"] and "episodes=7" in ev and "eval_seed=2024" in ev and "threads=2" in ev
    runs = ev[2].removeprefix("checkpoint=[").removesuffix("]").split(",")
    assert len(runs) == 20 and len(set(runs)) == 20
    assert "results/turn_3x6/check_3x3/runs/mirror_3x3_seed4" in runs and "results/table1/runs/cpg_3x3_seed0" in runs
    assert ev[-1] == "hydra.run.dir=results/table1/mirror/evaluation"
    assert cmds[1][2:5] == ["policy=random", "controller=torque", "episodes=7"]
    assert "controller.torque_limit=50" in cmds[2] and cmds[2][-1].endswith("evaluation/random_torque50")
    assert cmds[3] == ["PY", "-m", "spikingsoft.paper", "table1", "results/table1/mirror/evaluation/metrics.json",
                       "results/table1/mirror/evaluation/random_torque/metrics.json",
                       "results/table1/mirror/evaluation/random_torque50/metrics.json",
                       "--out", "results/table1/mirror/table.md"]
    # the 3x3 check's runs (evaluated on the validation targets by their queue): snapshots and final on the fixed
    # targets, by frames, then their curve
    check = "results/turn_3x6/check_3x3"
    ev2, curve2 = cmds[4 + 2 * 2], cmds[5 + 2 * 2]
    run = f"{check}/runs/mirror_3x3_seed2"
    assert ev2[2] == (f"checkpoint=[{run}/snapshots/checkpoint_1007616.pt,{run}/snapshots/checkpoint_3006464.pt,"
                      f"{run}/snapshots/checkpoint_10002432.pt,{run}]")
    assert "eval_seed=2024" in ev2 and ev2[-1] == f"hydra.run.dir={check}/evaluation/mirror_3x3_seed2_curve_2024"
    assert curve2 == ["PY", "-m", "spikingsoft.paper", "curve", f"{check}/evaluation/mirror_3x3_seed2_curve_2024/"
                      "metrics.json", "--out", f"{check}/curves_2024/mirror_3x3_seed2.csv"]
    fig4, success = cmds[14], cmds[15]
    assert len(cmds) == 16
    assert fig4[3] == "figure4" and fig4[-4:] == ["--by", "method", "--out", "results/table1/mirror"]
    groups = [g for g in success if "=" in g and g.endswith(".csv")]
    assert [g.partition("=")[0] for g in groups] == [label for label, _ in tables_joint.ROWS["table1"]]
    assert all(len(g.partition("=")[2].split(",")) == 5 for g in groups)
    assert groups[0].partition("=")[2].split(",")[0] == f"{check}/curves_2024/mirror_3x3_seed0.csv"
    # once a curve exists it is not made again (Table II's 3x3 row is the same runs)
    (tmp_path / check / "curves_2024").mkdir(parents=True)
    (tmp_path / check / "curves_2024" / "mirror_3x3_seed0.csv").write_text("")
    assert len(tables_joint.commands("table1", root=tmp_path)) == 14


def test_table2_has_no_random_rows_and_draws_by_size(tmp_path):
    fake_runs(tmp_path, "table2")
    cmds = tables_joint.commands("table2", python="PY", root=tmp_path)
    assert len(cmds) == 14 and not any("policy=random" in c for c in cmds)
    assert cmds[1][3:5] == ["table2", "results/table2/mirror/evaluation/metrics.json"]
    assert "--by" in cmds[-2] and cmds[-2][cmds[-2].index("--by") + 1] == "size"
    runs = cmds[0][2].removeprefix("checkpoint=[").removesuffix("]").split(",")
    assert "results/turn_3x6/confirm/runs/dts_3x6_seed0" in runs and len(runs) == 20


def test_dry_run_prints_the_commands_and_runs_none(tmp_path):
    fake_runs(tmp_path, "table2")
    out = subprocess.run([sys.executable, str(ROOT / "results/tables_joint.py"), "table2", "--dry-run",
                          "--root", str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if line.startswith("+ ")]
    assert len(lines) == 14 and "evaluate.py" in lines[0] and "spikingsoft.paper table2" in lines[1]
    assert not (tmp_path / "results/table2/mirror/evaluation").exists()


@pytest.mark.parametrize("table", ["table1", "table2"])
def test_an_unfinished_run_stops_it_in_one_sentence_before_anything_runs(tmp_path, table):
    missing = tables_joint.ROWS[table][2][1][3]
    fake_runs(tmp_path, table, leave_out=missing)
    out = subprocess.run([sys.executable, str(ROOT / "results/tables_joint.py"), table, "--root", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.strip() == (f"tables_joint.py: 1 run(s) of {table} are not finished (a checkpoint.pt and a "
                                  f"success_vs_frames.csv or snapshots): {missing}; train them with "
                                  "results/queue.sh (results/tables_mirror_plan.txt, "
                                  "results/turn_3x6/check_3x3_plan.txt) first.")
