"""The committed results (results/table*/): every run's checkpoint loads, and replays the first episodes of its
committed 1000-target evaluation with the outcomes (and, for the spiking controller, the game times) its
episodes CSV records, where the kernel's arithmetic is the one that evaluation was played with; under another
(`fused.build.ARITHMETIC`), with its success count within the noise."""

import csv
import json
from pathlib import Path

import pytest
import torch

from spikingsoft.config import build_task
from spikingsoft.evaluation import checkpoint_policy, evaluation_targets, protocol_config, run_episodes
from spikingsoft.training import checkpoint as ckpt_io

from replay import same_arithmetic, within_noise

ROOT = Path(__file__).resolve().parent.parent
EPISODES, EVAL_SEED, LIMIT = 64, 2024, 50.0  # the protocol's targets and time limit (conf/evaluate.yaml)
# >= 16 snakes: below the SIMD width (e.g. 4) the fused kernel rounds differently from the evaluation's batches, and
# the chaotic rod turns that into touches seconds apart. The CPU's own round-off (its vector ISA: AVX-512 where most
# runs were evaluated, AVX2 elsewhere) does the same to policies that set the torques directly: measured on an AVX2
# CPU (an AMD EPYC, 2026-12-17, commit 2af32ef), the 26 committed runs' first 64 episodes kept 61-64 of 64 outcomes
# with game times within 0.5 s for dts and cpg (whose spikes and oscillators absorb round-off), but only 50-58
# outcomes for vanilla torque, with game times seconds apart and success rates 0-6 points off. On an AVX-512 Intel
# Xeon (2026-12-21, commit 0634574 and after) Table I's CPG runs did the same: 51-61 of 64 outcomes, game times within
# 0.5 s for only 39-44, success counts 1-4 apart, while dts kept 63 of 64 game times. So torque and CPG runs are held
# to the statistics. All of this under the kernel arithmetic that played the committed episodes; under another
# (fused.build.ARITHMETIC), every run is held to its committed success rate (replay.within_noise).
RUNS = sorted(p.parent for p in ROOT.glob("results/table*/**/runs/*/checkpoint.pt"))


def committed_episodes(run: Path) -> tuple[dict, list[dict]]:
    """The run's metrics.json entry and the rows of the evaluation it came from: the run's own evaluation
    (evaluation/<run>_2024/, where results/queue.sh evaluated it alone) where there is one, else the table's joint
    evaluation/ folder. The two can differ by a few episodes (another batch rounds the policy differently), and a
    joint evaluation made later writes its CSVs beside the runs' own folders."""
    entry = json.loads((run / "metrics.json").read_text())
    evaluation = run.parent.parent / "evaluation"
    name = f"episodes_{entry['label']}.csv"
    alone = evaluation / f"{run.name}_{EVAL_SEED}" / name
    rows = list(csv.DictReader((alone if alone.is_file() else evaluation / name).open()))
    return entry, rows


def test_success_counts_within_noise_tell_round_off_from_a_broken_replay():
    """The bound for replays under other arithmetic (3.5 binomial standard deviations + 1 episode around 64 x the
    committed rate): the largest misses measured between arithmetic 1 and 2 pass; a policy that lost a third of its
    successes, or all of them, does not."""
    assert within_noise(51, 64, 0.599) and within_noise(37, 64, 0.732) and within_noise(2, 64, 0.029)
    assert within_noise(40, 64, 0.8) and not within_noise(38, 64, 0.8)  # 51.2 ± (3.5 x 3.2 + 1) = 51.2 ± 12.2
    assert not within_noise(34, 64, 0.8) and not within_noise(0, 64, 0.5) and not within_noise(64, 64, 0.5)
    assert not within_noise(10, 64, 0.02)  # a policy that succeeds where it never did is broken too


def test_the_tables_have_runs():
    names = {p.relative_to(ROOT).as_posix() for p in RUNS}
    assert "results/table1/ppo_sb3/runs/dts_3x3_seed0" in names and "results/table1/ppo_sb3/runs/torque_3x3_seed0" in names


@pytest.mark.parametrize("run", RUNS, ids=lambda p: p.relative_to(ROOT / "results").as_posix())
def test_committed_run_replays_its_evaluation(run):
    ck = ckpt_io.load(run)
    entry, rows = committed_episodes(run)
    assert len(rows) == entry["metrics"]["episodes"] == 1000
    assert entry["frames"] == ck["frames"], "metrics.json and checkpoint.pt are of the same training"
    assert sum(int(r["success"]) for r in rows) / 1000 == pytest.approx(entry["metrics"]["success_rate"])
    cfg = protocol_config(ck["config"], LIMIT)
    task = build_task(cfg, num_envs=EPISODES, seed=EVAL_SEED)
    targets = evaluation_targets(1000, EVAL_SEED, task.cfg.target_center, task.cfg.target_radius)[:, :EPISODES]
    for r, (x, y) in zip(rows, targets.T.tolist()):
        assert (float(r["target_x"]), float(r["target_y"])) == pytest.approx((x, y))
    torch.manual_seed(0)
    eps = run_episodes(task, checkpoint_policy(task, ck), targets)
    want = [int(r["success"]) for r in rows[:EPISODES]]
    got = [int(s) for s in eps.success.tolist()]
    times = [float(r["game_time"]) for r in rows[:EPISODES]]
    outcomes = sum(a == b for a, b in zip(got, want))
    timed = sum(a == b and (not a or abs(t - u) <= 0.5) for a, b, t, u in zip(got, want, eps.game_time.tolist(), times))
    detail = (got, want, eps.game_time.tolist(), times)
    if not same_arithmetic(entry, task.physics):  # evaluated before a round-off change of the kernel: the statistics only
        assert within_noise(sum(got), EPISODES, entry["metrics"]["success_rate"]), detail
    elif cfg["controller"]["name"] in ("torque", "cpg"):
        assert outcomes >= 0.75 * EPISODES, detail
        assert abs(sum(got) - sum(want)) <= 0.1 * EPISODES, detail
    else:
        assert timed >= EPISODES - 4, detail
