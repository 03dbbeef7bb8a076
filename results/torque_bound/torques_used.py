"""The segment torques a trained vanilla (`controller=torque`) policy applies, on the evaluation's fixed targets.

    python results/torque_bound/torques_used.py RUN [RUN ...] [--episodes 250] [--out torques_used.md]

For each run: its deterministic policy plays the first `--episodes` of the 1000 fixed targets (eval_seed 2024,
50 s), and every torque it holds for an env step while its snake is still playing (not yet at the target, not
destroyed) is counted. The torque controller holds its clipped action, Γ_s in N·m, for the 500 substeps of the
step. Printed: the median, 90th and 99th percentiles and the largest |Γ_s|, the share of torques above the DTS
controller's budget C_t = 0.1 N·m, and the share at the bound.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from spikingsoft.config import build_task  # noqa: E402
from spikingsoft.evaluation import checkpoint_policy, evaluation_targets, protocol_config  # noqa: E402
from spikingsoft.files import write_text  # noqa: E402
from spikingsoft.training import checkpoint as ckpt_io  # noqa: E402

EVAL_SEED, LIMIT, C_T = 2024, 50.0, 0.1


def torques_used(run: Path, episodes: int) -> np.ndarray:
    """|Γ_s| (N·m) of every (live snake, env step, segment) over the episodes, flattened."""
    ck = ckpt_io.load(run)
    cfg = ck["config"]
    if cfg["controller"]["name"] != "torque":
        raise SystemExit(f"error: {run} is a {cfg['controller']['name']} run; this counts vanilla torque runs' actions.")
    cfg = protocol_config(cfg, LIMIT)
    task = build_task(cfg, num_envs=episodes, seed=EVAL_SEED)
    targets = evaluation_targets(1000, EVAL_SEED, task.cfg.target_center, task.cfg.target_radius)[:, :episodes]
    policy = checkpoint_policy(task, ck)
    obs = task.reset(targets=targets.to(task.target))
    done = torch.zeros(episodes, dtype=torch.bool)
    used = []
    while not bool(done.all()):
        action = policy(obs)
        used.append(task.controller.clip(action)[~done].abs().flatten().double().numpy())
        r = task.step(action)
        done |= r.terminated | r.truncated
        obs = r.obs
    return np.concatenate(used)


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=250)
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    lines = ["| run | bound (N·m) | median |Γ| | 90% | 99% | largest | above C_t = 0.1 | at the bound |",
             "|---|---|---|---|---|---|---|---|"]
    for run in map(Path, a.runs):
        g = torques_used(run, a.episodes)
        bound = float(ckpt_io.load(run)["config"]["controller"].get("torque_limit", C_T))
        q50, q90, q99 = np.quantile(g, [0.5, 0.9, 0.99])
        lines.append(f"| {run.name} | {bound:g} | {q50:.3f} | {q90:.3f} | {q99:.3f} | {g.max():.3f} | "
                     f"{(g > C_T * (1 + 1e-6)).mean():.1%} | {(g >= bound * (1 - 1e-6)).mean():.1%} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + f"\n\n{a.episodes} episodes each (the first of the 1000 fixed targets, eval_seed " \
                              f"{EVAL_SEED}, {LIMIT:g} s), deterministic policy, torques of live snakes.\n"
    if a.out:
        write_text(a.out, text)
    print(text)


if __name__ == "__main__":
    main(sys.argv[1:])
