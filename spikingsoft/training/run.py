"""What `train.py` does with its Hydra config: set up, resume or start, train, plot."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from omegaconf import DictConfig

from ..cli import explicit_overrides
from ..config import set_threads, to_dict
from ..errors import ConfigError, WriteError
from ..files import remove_stale_temps, warn_if_short
from ..settings import whole_number
from . import checkpoint as ckpt_io
from .lock import RunLock


RESUME_MAY_SET = ("resume", "ppo.total_frames", "ppo.lr", "threads", "stop_at")
"""Command-line keys a resume accepts: everything else comes from the checkpoint's config (ppo.lr: to continue a
run that diverged with a smaller learning rate, from the resume on)."""


TRAINERS = ("torchrl", "sb3")
"""ppo.trainer values: our TorchRL PPO (conf/ppo/torchrl.yaml) or Stable-Baselines3's (conf/ppo/sb3.yaml)."""


def make_trainer(cfg: dict, run_dir: Path, resume: dict | None = None):
    """The trainer `cfg["ppo"]["trainer"]` names, built from cfg (and a loaded checkpoint to continue)."""
    name = cfg.get("ppo", {}).get("trainer", "torchrl")
    if name not in TRAINERS:
        raise ConfigError(f"ppo.trainer={name!r} is not valid; accepted: {', '.join(TRAINERS)}.")
    if resume is not None and resume.get("policy_format") == "sb3" and name != "sb3":
        raise ConfigError(f"{resume.get('path', '')!r} is a Stable-Baselines3 policy exported by an earlier "
                          "benchmarks/sb3_compare.py, not a train.py run: evaluate.py plays it, train.py cannot "
                          "continue it.")
    if name == "sb3":
        from ..sb3 import require_sb3

        require_sb3("ppo=sb3")
        from ..sb3.trainer import SB3Trainer

        return SB3Trainer(cfg, run_dir, resume=resume)
    from .ppo import Trainer

    return Trainer(cfg, run_dir, resume=resume)


LOG_BYTES_PER_ITERATION = 3000
"""CSV and TensorBoard rows of one iteration, bytes (about 20 metrics, with room to spare)."""


def planned_bytes(trainer, stop_at: int | None = None) -> int:
    """About how many bytes the rest of a training writes: the checkpoint and its temp copy while it is rewritten,
    one snapshot a mark still ahead, the logs' rows and the curves PNG (a `ppo=sb3` checkpoint, its SB3 model and
    normaliser counted as 1 MB)."""
    p = trainer.ppo
    end = p.total_frames if stop_at is None else min(stop_at, p.total_frames)
    ck = trainer.checkpoint_bytes() if hasattr(trainer, "checkpoint_bytes") else 1_000_000
    marks = sum(trainer.frames < m <= end for m in p.snapshots)
    iterations = max(0, end - trainer.frames) // trainer.frames_per_batch + 1
    return ck * (2 + marks) + iterations * LOG_BYTES_PER_ITERATION + 200_000


def last_intact(run_dir: Path) -> str:
    """Where a run that stopped on a failed write can continue from, as the end of that sentence."""
    if not run_dir.is_dir():
        return "its checkpoints went with it: start the run again."
    try:
        frames = ckpt_io.load(run_dir)["frames"]
    except ConfigError:
        return "no checkpoint of this run was written yet: free space, then start it again."
    return (f"the last intact checkpoint is {run_dir / ckpt_io.FILENAME} ({frames} frames): free space, then "
            f"continue with: python train.py resume={run_dir}")


def main(cfg: DictConfig, output_dir: Path, progress: bool = True) -> Path:
    """Train as configured (or continue `resume`); returns the run folder. The run folder is locked for as long as
    this trains (`lock.RunLock`): a second writer is refused before it reads or writes anything there."""
    c = to_dict(cfg)
    resume = c.pop("resume", None)
    stop_at = c.pop("stop_at", None)
    if stop_at is not None:
        stop_at = whole_number(stop_at, "stop_at", 1)
    run_dir = ckpt_io.resolve(resume).parent if resume else Path(output_dir)
    with RunLock(run_dir):
        return _train(c, run_dir, resume, stop_at, progress)


def _train(c: dict, run_dir: Path, resume, stop_at: int | None, progress: bool) -> Path:
    """Build the trainer (new, or continuing the checkpoint `resume` with its own config) and train into run_dir."""
    if resume:
        ck = ckpt_io.load(resume)
        over = explicit_overrides()
        ckpt_io.check_compatible(ck, ckpt_io.asked_identity(over, c))
        ignored = sorted(k for k in over if k not in RESUME_MAY_SET + ckpt_io.IDENTITY_OVERRIDES)
        if ignored:
            raise ConfigError(
                f"resume continues a run with its own config, so {', '.join(f'{k}={over[k]}' for k in ignored)} "
                f"would be ignored; a resume accepts only {', '.join(RESUME_MAY_SET)} (start a new run to change more)."
            )
        run_cfg = ck["config"]
        for key in ("total_frames", "lr"):  # what a resume may change: train for longer, or more gently
            if f"ppo.{key}" in over:
                run_cfg["ppo"][key] = c["ppo"][key]
        remove_stale_temps(run_dir)
        # threads: this command's if given, else the run's own (not the default recipe's: ppo=sb3 sets 1)
        set_threads(run_cfg | ({"threads": c["threads"]} if "threads" in over else {}))
        trainer = make_trainer(run_cfg, run_dir, resume=ck)
        total = trainer.ppo.total_frames
        if trainer.frames >= min(total, stop_at or total):
            limit = f"stop_at={stop_at}" if stop_at is not None and stop_at < total else f"ppo.total_frames={total}"
            print(f"nothing is left to train: {run_dir} has trained {trainer.frames} frames, as many as {limit} asks "
                  f"(to train it longer: python train.py resume={run_dir} ppo.total_frames=N, N > {trainer.frames})")
            return run_dir
        print(f"resuming {run_dir} at iteration {trainer.iteration} ({trainer.frames} frames)")
    else:
        set_threads(c)
        trainer = make_trainer(c, run_dir)
    from .logs import plot_curves

    warn_if_short(run_dir, planned_bytes(trainer, stop_at), "this training's checkpoints, snapshots and logs")
    try:
        trainer.train(progress=progress, stop_at=stop_at)
        png = plot_curves(run_dir)
    except WriteError as e:
        raise WriteError(f"{str(e).rstrip('.')}; {last_intact(run_dir)}") from e
    print(f"checkpoint: {run_dir / ckpt_io.FILENAME}\ncurves: {png}\nlogs: {run_dir / 'logs'}")
    stopped = getattr(trainer, "stopped_by", None)
    if stopped is not None:
        print(f"stopped by {signal.Signals(stopped).name} at {trainer.frames} frames (iteration {trainer.iteration}), "
              f"checkpoint written; continue with: python train.py resume={run_dir}")
        sys.exit(128 + stopped)  # the shell's convention for a process ended by that signal
    total = trainer.cfg["ppo"]["total_frames"]
    if stop_at is not None and trainer.frames < total:
        print(f"stopped at {trainer.frames} of {total} frames (stop_at={stop_at}), checkpoint written; continue with: "
              f"python train.py resume={run_dir}")
    return run_dir
