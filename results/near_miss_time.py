"""Are an evaluation's near misses slow approaches or orbits? Replays them with a longer time limit.

    python results/near_miss_time.py RUN EPISODES_CSV [RUN EPISODES_CSV ...] [--limit 100] [--threads 1]

For each run folder (its checkpoint.pt) and the episodes CSV of its evaluation (evaluate.py's: the metrics.json
beside the CSV must name that checkpoint's frames, so a snapshot's evaluation is not replayed with the final policy),
takes the failed episodes that were not destroyed and plays them again from the start with the same deterministic
policy and targets, the time limit raised to `--limit` seconds (the evaluation's env overrides kept, the task and
everything else unchanged). Prints two rows a run: the near misses (the head came within 0.5 m of the target at some
time in the episode, `failure_split.py`'s count less the destroyed episodes) and the other failures; for each, how
many reach the target by the evaluation's limit (50 s) in the replay (the replay's batches differ from the
evaluation's, so the chaotic rod may turn a few of them into successes: the number says how many, and the later
marks count them too), by 60 and 75 s and by the limit, and the median time of the touches after 50 s. A failure
that touches within a few seconds more was still closing in when 50 s ran out (a slow final approach); one that
never does circled or swept past the target.
"""

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from spikingsoft.config import build_task, set_threads  # noqa: E402
from spikingsoft.evaluation import checkpoint_policy, protocol_config, run_episodes  # noqa: E402
from spikingsoft.training import checkpoint as ckpt_io  # noqa: E402

sys.path.insert(0, str(ROOT / "results"))
from failure_split import NEAR_MISS as NEAR  # noqa: E402

MARKS = (50.0, 60.0, 75.0)
"""s: the times at which the touches are counted; the first is the evaluation's time limit (the protocol's)."""


def failures(episodes_csv: Path) -> tuple[np.ndarray, np.ndarray]:
    """The targets (2, N) float, m, of the failed, not destroyed episodes, in the CSV's order, and whether each was a
    near miss (N,) bool."""
    rows = [r for r in csv.DictReader(episodes_csv.open()) if r["success"] == "0" and r["destroyed"] == "0"]
    targets = np.array([[float(r["target_x"]) for r in rows], [float(r["target_y"]) for r in rows]]).reshape(2, -1)
    return targets, np.array([float(r["closest"]) < NEAR for r in rows], dtype=bool)


def evaluation_entry(episodes_csv: Path) -> tuple[dict, float]:
    """The metrics.json run entry of `episodes_csv` (episodes_<label>.csv, in the folder of evaluate.py's outputs)
    and that evaluation's time limit, s; SystemExit with one sentence when there is none."""
    metrics = episodes_csv.parent / "metrics.json"
    label = episodes_csv.stem.removeprefix("episodes_")
    if not metrics.is_file():
        raise SystemExit(f"{episodes_csv}: no metrics.json beside it; give an episodes CSV in evaluate.py's output "
                         "folder.")
    doc = json.loads(metrics.read_text())
    entry = next((r for r in doc.get("runs", []) if r.get("label") == label), None)
    if entry is None:
        raise SystemExit(f"{metrics} has no run labelled {label!r}; give an episodes CSV that evaluation wrote.")
    return entry, float(doc.get("time_limit", MARKS[0]))


def replay(run: Path, targets: np.ndarray, limit: float, batch: int = 64,
           env_overrides: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(success (N,) bool, game_time (N,) s, the limit where it never touched) of the run's deterministic policy on
    `targets` (2, N), m, with a `limit` s time limit, `batch` snakes at a time (at least 16: below the kernel's SIMD
    width the rounding differs from the evaluation's batches more) and the evaluation's `env_overrides`."""
    ck = ckpt_io.load(run)
    cfg = ck["config"]
    cfg = protocol_config(cfg, MARKS[0], env_overrides)
    cfg["env"]["time_limit"] = limit
    task = build_task(cfg, num_envs=max(16, min(batch, targets.shape[1])), seed=0)
    eps = run_episodes(task, checkpoint_policy(task, ck), torch.as_tensor(targets, dtype=torch.float64))
    return eps.success.astype(bool), eps.game_time


def summary(name: str, success: np.ndarray, game_time: np.ndarray) -> str:
    """One table row: how many of the replayed episodes (success, game_time (N,) bool and s) touched by each of
    MARKS and at all, how many never did, and the median time of the touches after the first mark."""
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
    if a.limit <= MARKS[-1]:
        ap.error(f"--limit {a.limit:g} is not past the last mark, {MARKS[-1]:g} s; give a longer one (e.g. 100)")
    checked = []
    for run, episodes in zip(a.pairs[::2], a.pairs[1::2]):  # every pair is checked before the first replay
        entry, time_limit = evaluation_entry(Path(episodes))
        frames = ckpt_io.load(Path(run))["frames"]
        if entry.get("frames", frames) != frames:
            ap.error(f"{episodes} is the evaluation of a checkpoint at {entry['frames']} frames, {run}'s is at "
                     f"{frames}: give the run that evaluation played")
        if time_limit != MARKS[0]:
            ap.error(f"{episodes} was played with a {time_limit:g} s limit; this script counts from {MARKS[0]:g} s")
        checked.append((run, episodes, entry.get("env_overrides") or {}))
    set_threads({"threads": a.threads})
    marks = " / ".join(f"{m:g} s" for m in MARKS)
    print(f"| run | closest approach | replayed | touched by {marks} / {a.limit:g} s | never | median late touch |")
    print("|---|---|---|---|---|---|")
    for run, episodes, env_overrides in checked:
        targets, near = failures(Path(episodes))
        name = f"{Path(run).parent.parent.name}/{Path(run).name}"  # e.g. confirm/dts_3x6_seed0
        if targets.shape[1] == 0:
            print(f"| {name} | none | 0 | - | - | - |")
            continue
        success, game_time = replay(Path(run), targets, a.limit, env_overrides=env_overrides)
        for label, pick in ((f"within {NEAR:g} m", near), (f"{NEAR:g} m or more", ~near)):
            print(summary(f"{name} | {label}", success[pick], game_time[pick]), flush=True)


if __name__ == "__main__":
    main()
