"""Are an evaluation's near misses slow approaches or orbits? Replays them with a longer time limit.

    python results/near_miss_time.py RUN EPISODES_CSV [RUN EPISODES_CSV ...] [--limit 100] [--threads 1]

For each run folder (its checkpoint.pt) and the episodes CSV of its evaluation (evaluate.py's, 50 s limit), takes
the failed episodes that were not destroyed and plays them again from the start with the same deterministic policy
and targets, the time limit raised to `--limit` seconds (the task and everything else unchanged). Prints two rows a
run: the near misses (the head came within 0.5 m of the target, `failure_split.py`'s count) and the other failures;
for each, how many reach the target by 50 s in the replay (the replay's batches differ from the evaluation's, so
the chaotic rod may turn a few of them into successes: the number says how many), by 60 and 75 s and by the
limit, and the median time of the late touches. A failure that touches within a few seconds more was still closing
in when 50 s ran out (a slow final approach); one that never does circled or swept past the target.
"""

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from spikingsoft.config import build_task, set_threads  # noqa: E402
from spikingsoft.evaluation import checkpoint_policy, run_episodes  # noqa: E402
from spikingsoft.training import checkpoint as ckpt_io  # noqa: E402

NEAR = 0.5  # m: a failure whose head came closer than this is a near miss (failure_split.py)
MARKS = (50.0, 60.0, 75.0)


def failures(episodes_csv: Path) -> tuple[np.ndarray, np.ndarray]:
    """The targets (2, N) of the failed, not destroyed episodes, and whether each was a near miss (N,)."""
    rows = [r for r in csv.DictReader(episodes_csv.open()) if r["success"] == "0" and r["destroyed"] == "0"]
    targets = np.array([[float(r["target_x"]) for r in rows], [float(r["target_y"]) for r in rows]]).reshape(2, -1)
    return targets, np.array([float(r["closest"]) < NEAR for r in rows], dtype=bool)


def replay(run: Path, targets: np.ndarray, limit: float, batch: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(success, game_time) of the run's deterministic policy on `targets` (2, N) with a `limit` s time limit."""
    ck = ckpt_io.load(run)
    cfg = ck["config"]
    cfg = {**cfg, "env": {**cfg.get("env", {}), "time_limit": limit}, "device": "cpu"}
    task = build_task(cfg, num_envs=max(16, min(batch, targets.shape[1])), seed=0)
    eps = run_episodes(task, checkpoint_policy(task, ck), torch.as_tensor(targets, dtype=torch.float64))
    return eps.success.astype(bool), eps.game_time


def summary(name: str, success: np.ndarray, game_time: np.ndarray) -> str:
    """One table row: how many of the replayed episodes touched by each of MARKS and at all, and the median time of
    the touches after the first mark."""
    n = len(success)
    counts = [int((success & (game_time <= m)).sum()) for m in MARKS] + [int(success.sum())]
    if n == 0:
        return f"| {name} | 0 | - | - | - |"
    late = game_time[success & (game_time > MARKS[0])]
    med = f"{np.median(late):.1f} s" if len(late) else "-"
    cells = " / ".join(f"{c}" for c in counts)
    return f"| {name} | {n} | {cells} | {n - counts[-1]} | {med} |"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pairs", nargs="+", help="RUN EPISODES_CSV pairs")
    ap.add_argument("--limit", type=float, default=100.0, help="the replay's time limit, s (default 100)")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    if len(a.pairs) % 2:
        ap.error("give RUN EPISODES_CSV pairs: an even number of paths")
    set_threads({"threads": a.threads})
    marks = " / ".join(f"{m:g} s" for m in MARKS)
    print(f"| run | failures (not destroyed) | replayed | reached by {marks} / {a.limit:g} s | never | "
          "median late touch |")
    print("|---|---|---|---|---|---|")
    for run, episodes in zip(a.pairs[::2], a.pairs[1::2]):
        targets, near = failures(Path(episodes))
        name = f"{Path(run).parent.parent.name}/{Path(run).name}"  # e.g. confirm/dts_3x6_seed0
        if targets.shape[1] == 0:
            print(f"| {name} | none | 0 | - | - | - |")
            continue
        success, game_time = replay(Path(run), targets, a.limit)
        for label, pick in ((f"within {NEAR:g} m", near), (f"{NEAR:g} m or more", ~near)):
            print(summary(f"{name} | {label}", success[pick], game_time[pick]), flush=True)


if __name__ == "__main__":
    main()
