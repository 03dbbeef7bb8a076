"""Training frames per second against the paper's own stack and against Stable-Baselines3, side by side in one run.

Figures, in one process:
1. PyElastica 1.0.0 stepping the same 3x3 snake as `sim_throughput.py` does (one rod, one process); its
   rod-substeps/s / 500 are env steps/s (2 Hz control), before any controller, policy or PPO cost;
2. our bare env (`TargetReaching`) at the training batch size, random actions, partial resets;
3. the full training loop of the composed Hydra config (the defaults plus any overrides), timed over
   `--iterations` PPO iterations after `--warmup` (kernel builds and compiles excluded), at its recipe's threads;
4. unless `--no-sb3` (or the overrides already pick `ppo=sb3`): the same for `ppo=sb3`, Stable-Baselines3's PPO
   (needs the sb3 extra), at its recipe's threads, then `default_vs_sb3: X` = (3) frames/s over (4) frames/s.

5. unless `--batch 0`: a batch of `--batch` K runs of the configuration (seeds 0 .. K-1) trained together in one
   process (`hydra/launcher=batched`'s path), and the bare env at K x num_envs snakes; then `batch_vs_single: X` =
   the batch's training frames/s (all its runs' frames) over (3)'s, and `batch_vs_bare_env: X` = the batch's
   training frames/s over that bare env's env steps/s. These four are timed in `--rounds` interleaved rounds (one
   iteration of the single run, one of the batch, each bare env; each iteration from restarted snakes, after the
   warm-up): a shared machine's speed drifts by tens of percent over minutes, and a ratio of figures taken minutes
   apart measured the drift. Each figure is its median over the rounds, each ratio the median of the rounds' ratios
   (with their range); (3) is then these rounds' single run.

Prints each figure and the share of training wall time spent collecting and updating, and last
`train_speedup_vs_pyelastica: X` = (3) frames/s over PyElastica env steps/s.

    python benchmarks/train_throughput.py [--iterations 4] [--warmup 1] [OVERRIDE ...]
    python benchmarks/train_throughput.py env.kernel=torch --no-sb3  # the per-substep torch kernel instead
    python benchmarks/train_throughput.py threads=2 --no-sb3         # the default recipe on two threads
    python benchmarks/train_throughput.py threads=2 --no-sb3 --batch 5  # ... and five seeds as one batch
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import spikingsoft  # noqa: F401  (before torch: it sets libgomp's spin as train.py has it, spikingsoft/__init__.py)
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def compose(overrides: list[str]) -> dict:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from spikingsoft.config import to_dict

    with initialize_config_dir(config_dir=str(HERE.parent / "conf"), version_base=None):
        return to_dict(hydra_compose("config", overrides=overrides))


def training_args(doc: str, iterations: int) -> argparse.ArgumentParser:
    """The options every training benchmark takes: timed iterations, warm-up, Hydra overrides (positional)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=iterations, help="timed PPO iterations")
    ap.add_argument("--warmup", type=int, default=1, help="PPO iterations before timing")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of the training config (key=value)")
    return ap


def configured(overrides: list[str]) -> tuple[dict, int]:
    """The composed training config and the torch threads it sets."""
    from spikingsoft.config import set_threads

    cfg = compose(overrides)
    return cfg, set_threads(cfg)


def time_env(cfg: dict, steps: int, reps: int = 3) -> float:
    """Env steps/s of the bare task at cfg's batch size, random actions, finished envs restarted."""
    from spikingsoft.config import build_task

    return bare_rate(build_task(cfg), steps, reps)


def bare_rate(task, steps: int, reps: int = 3) -> float:
    """The median over `reps` of env steps/s of `task` stepping `steps` times (after two warm-up steps), random
    actions, finished envs restarted."""
    lo, hi = task.controller.action_bounds
    g = torch.Generator().manual_seed(0)
    act = lambda: lo + (hi - lo) * torch.rand(task.num_envs, task.action_dim, generator=g, dtype=task.dtype)
    r = task.step(act())  # warm-up (compile on the torch kernel)
    r = task.step(act())
    rates = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(steps):
            r = task.step(act())
            task.reset(r.terminated | r.truncated)
        rates.append(steps * task.num_envs / (time.perf_counter() - t0))
    return statistics.median(rates)


def time_training(cfg: dict, warmup: int, iterations: int, runs: int = 0) -> dict:
    """Median frames/s, collection and update seconds per iteration of the training loop, after warm-up; `runs`
    > 0: a batch of that many runs (seeds 0 .. runs-1) trained together, its frames/s all its runs' frames."""
    from spikingsoft.training.run import make_trainer

    per_iter = cfg["num_envs"] * cfg["ppo"]["steps_per_env"]
    cfg = {**cfg, "ppo": {**cfg["ppo"], "total_frames": per_iter * (warmup + iterations),
                          "checkpoint_every": 10**9}}
    rows: list[dict] = []
    k = max(runs, 1)
    with tempfile.TemporaryDirectory() as d:
        if runs:
            trainer = make_trainer([{**cfg, "seed": s} for s in range(runs)], [Path(d) / str(s) for s in range(runs)])
        else:
            trainer = make_trainer(cfg, d)
        trainer.train(progress=False, on_iteration=lambda t, m: rows.append(dict(m if isinstance(m, dict) else m[0])))
    timed = rows[warmup:]
    collect = statistics.median(r["collect_s"] for r in timed)
    update = statistics.median(r["update_s"] for r in timed)
    return {"frames_per_iteration": k * per_iter, "collect_s": collect, "update_s": update,
            "fps": k * statistics.median(r["fps"] for r in timed), "kernel": trainer.task.kernel}


def main() -> None:
    ap = training_args(__doc__, iterations=4)
    ap.add_argument("--no-sb3", action="store_true", help="do not time ppo=sb3 beside the configuration")
    ap.add_argument("--env-steps", type=int, default=8, help="timed env steps per repetition of the bare env")
    ap.add_argument("--seconds", type=float, default=2.0, help="per PyElastica timing repetition (median of 3)")
    ap.add_argument("--batch", type=int, default=5, help="runs of the batch timed beside the single run (0: none)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds timing the single run and the batch")
    args = ap.parse_args()

    from sim_throughput import time_pyelastica

    from spikingsoft.config import set_threads

    cfg, threads = configured(args.overrides)
    print(f"torch {torch.__version__}; config: defaults {' '.join(args.overrides)}; threads={threads}; "
          f"num_envs={cfg['num_envs']}, steps_per_env={cfg['ppo']['steps_per_env']}, controller={cfg['controller']['name']}, "
          f"snake={cfg['snake']['segments']}x{cfg['snake']['nodes']}", flush=True)
    ref_rod = time_pyelastica(args.seconds)
    ref = ref_rod / 500
    print(f"{'PyElastica 1.0.0, 1 rod, 1 process':<44} {ref:>10.1f} env steps/s  ({ref_rod:.3g} rod-substeps/s)",
          flush=True)
    env = time_env(cfg, args.env_steps)
    print(f"{'bare env, B=' + str(cfg['num_envs']) + ', random actions':<44} {env:>10.0f} env steps/s  "
          f"{env / ref:6.1f}x", flush=True)
    label = f"training ({cfg['ppo'].get('trainer', 'torchrl')}, threads={threads}"
    batched = args.batch and cfg["ppo"].get("trainer") != "sb3"
    if batched:
        rounds = interleaved(cfg, args.batch, args.warmup, args.rounds, args.env_steps)
        for i, r in enumerate(rounds):
            print(f"  round {i + 1}: single {r['single']['fps']:.0f} frames/s ({r['single']['collect_s']:.2f} + "
                  f"{r['single']['update_s']:.2f} s), batch of {args.batch} {r['batch']['fps']:.0f} frames/s "
                  f"({r['batch']['collect_s']:.2f} + {r['batch']['update_s']:.2f} s), bare env {r['bare']:.0f} env "
                  f"steps/s", flush=True)
        tr = summary([r["single"] for r in rounds])
        print_training(label, tr, ref)
    else:
        tr = report(cfg, args, ref, label)
    if not args.no_sb3 and cfg["ppo"].get("trainer") != "sb3":
        # the overrides that are not the default recipe's own (ppo.*) apply to the baseline too
        sb3_cfg = compose([*(o for o in args.overrides if not o.lstrip("+~").startswith("ppo.")), "ppo=sb3"])
        sb3_threads = set_threads(sb3_cfg)
        sb3 = report(sb3_cfg, args, ref, f"ppo=sb3 (B={sb3_cfg['num_envs']}, threads={sb3_threads}")
        set_threads(cfg)
        print(f"default_vs_sb3: {tr['fps'] / sb3['fps']:.2f}")
    if batched:
        K = args.batch
        env_k = statistics.median(r["bare"] for r in rounds)
        print(f"{'bare env, B=' + str(K * cfg['num_envs']) + ', random actions':<44} {env_k:>10.0f} env steps/s  "
              f"{env_k / ref:6.1f}x", flush=True)
        print_training(f"batch of {K} runs (B={K}x{cfg['num_envs']}, threads={threads}",
                       summary([r["batch"] for r in rounds]), ref)
        for name, ratio in (("batch_vs_single", lambda r: r["batch"]["fps"] / r["single"]["fps"]),
                            ("batch_vs_bare_env", lambda r: r["batch"]["fps"] / r["bare"])):
            values = [ratio(r) for r in rounds]
            print(f"{name}: {statistics.median(values):.2f}  (rounds {min(values):.2f}-{max(values):.2f})")
    print(f"train_speedup_vs_pyelastica: {tr['fps'] / ref:.1f}")


def interleaved(cfg: dict, K: int, warmup: int, rounds: int, env_steps: int) -> list[dict]:
    """`rounds` rounds, each timing one PPO iteration of the single run, one of the batch of K runs (seeds 0 ..
    K-1) and the bare env at K x num_envs snakes, one after the other (module docstring, 5): per round {"single":
    {fps, collect_s, update_s, frames_per_iteration, kernel}, "batch": the same, "bare": env steps/s}."""
    from spikingsoft.config import build_task
    from spikingsoft.training.run import make_trainer

    per_iter = cfg["num_envs"] * cfg["ppo"]["steps_per_env"]
    cfg = {**cfg, "ppo": {**cfg["ppo"], "total_frames": per_iter * (warmup + rounds), "checkpoint_every": 10**9}}
    bare = build_task({**cfg, "num_envs": K * cfg["num_envs"]})
    out = []
    with tempfile.TemporaryDirectory() as d:
        single = make_trainer(cfg, Path(d) / "single")
        batch = make_trainer([{**cfg, "seed": s} for s in range(K)], [Path(d) / str(s) for s in range(K)])

        def iteration(trainer, k: int) -> dict:
            rows: list[dict] = []
            trainer.train(progress=False, stop_at=trainer.frames + per_iter,
                          on_iteration=lambda t, m: rows.append(dict(m if isinstance(m, dict) else m[0])))
            m = rows[-1]
            return {"fps": k * m["fps"], "collect_s": m["collect_s"], "update_s": m["update_s"],
                    "frames_per_iteration": k * per_iter, "kernel": trainer.task.kernel}

        for _ in range(warmup):  # kernel builds and compiles
            iteration(single, 1), iteration(batch, K)
        for _ in range(rounds):
            out.append({"single": iteration(single, 1), "batch": iteration(batch, K),
                        "bare": bare_rate(bare, env_steps, reps=2)})
    return out


def summary(rows: list[dict]) -> dict:
    """The median of each timed figure of `rows` (one dict per round)."""
    return {**rows[0], **{k: statistics.median(r[k] for r in rows) for k in ("fps", "collect_s", "update_s")}}


def report(cfg: dict, args, ref: float, label: str, runs: int = 0) -> dict:
    """Time cfg's training loop (a batch of `runs` runs) and print its line and its collect/update split."""
    tr = time_training(cfg, args.warmup, args.iterations, runs)
    print_training(label, tr, ref)
    return tr


def print_training(label: str, tr: dict, ref: float) -> None:
    """A training figure's line (frames/s, against PyElastica) and its collect/update split."""
    total = tr["collect_s"] + tr["update_s"]
    print(f"{label + ', ' + tr['kernel'] + ' kernel)':<44} {tr['fps']:>10.0f} frames/s     {tr['fps'] / ref:6.1f}x")
    print(f"  per iteration of {tr['frames_per_iteration']} frames: collecting {tr['collect_s']:.2f} s "
          f"({tr['collect_s'] / total:.0%}), PPO update {tr['update_s']:.2f} s ({tr['update_s'] / total:.0%})",
          flush=True)


if __name__ == "__main__":
    main()
