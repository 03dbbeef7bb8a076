"""What `train.py` does with its Hydra config: set up, resume or start, train, plot."""

from __future__ import annotations

import contextlib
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


def make_trainer(cfg: dict | list[dict], run_dir: Path | list[Path], resume: dict | list | None = None):
    """The trainer `ppo.trainer` names, built from cfg (and a loaded checkpoint to continue); lists of configs, run
    folders and checkpoints: a batch of runs trained together (ppo=torchrl only)."""
    first = cfg[0] if isinstance(cfg, list) else cfg
    name = first.get("ppo", {}).get("trainer", "torchrl")
    if name not in TRAINERS:
        raise ConfigError(f"ppo.trainer={name!r} is not valid; accepted: {', '.join(TRAINERS)}.")
    first_resume = resume[0] if isinstance(resume, list) else resume
    if first_resume is not None and first_resume.get("policy_format") == "sb3" and name != "sb3":
        raise ConfigError(f"{first_resume.get('path', '')!r} is a Stable-Baselines3 policy exported by an earlier "
                          "benchmarks/sb3_compare.py, not a train.py run: evaluate.py plays it, train.py cannot "
                          "continue it.")
    if name == "sb3":
        if isinstance(cfg, list) and len(cfg) > 1:
            raise ConfigError("ppo=sb3 trains one run per process; drop hydra/launcher=batched for it.")
        from ..sb3 import require_sb3

        require_sb3("ppo=sb3")
        from ..sb3.trainer import SB3Trainer

        one = lambda x: x[0] if isinstance(x, list) else x  # noqa: E731
        return SB3Trainer(one(cfg), one(run_dir), resume=one(resume))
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


def last_intact_runs(run_dirs: list[Path]) -> str:
    """`last_intact` for the runs of a batch: each run's last intact checkpoint and how to continue them (together
    when they stopped at one iteration, else one by one)."""
    if len(run_dirs) == 1:
        return last_intact(run_dirs[0])
    frames = {}
    for d in run_dirs:
        try:
            frames[d] = int(ckpt_io.load(d)["frames"])
        except ConfigError:
            frames[d] = None
    listed = ", ".join(f"{d / ckpt_io.FILENAME} ({f} frames)" if f is not None else f"none in {d}"
                       for d, f in frames.items())
    if None in frames.values():
        return f"the runs' last intact checkpoints are: {listed}: free space, then start the runs without one again."
    if len(set(frames.values())) == 1:
        return f"the runs' last intact checkpoints are: {listed}: free space, then continue with: " \
               f"{continue_command(run_dirs)}"
    return (f"the runs' last intact checkpoints are: {listed}: free space, then continue each with: python train.py "
            "resume=<its folder> (or bring them to one frame count first)")


def continue_command(run_dirs: list[Path]) -> str:
    """The command that continues these runs: one run's resume, or a batch's sweep over its runs' folders."""
    if len(run_dirs) == 1:
        return f"python train.py resume={run_dirs[0]}"
    return f"python train.py -m hydra/launcher=batched resume={','.join(str(d) for d in run_dirs)}"


def main(cfg: DictConfig, output_dir: Path, progress: bool = True) -> Path:
    """Train as configured (or continue `resume`); returns the run folder (`train_runs` with one run)."""
    return train_runs([to_dict(cfg)], [Path(output_dir)], [explicit_overrides()], progress)[0]


def train_runs(cfgs: list[dict], output_dirs: list[Path], overrides: list[dict] | None = None,
               progress: bool = True) -> list[Path]:
    """Train K runs as one batch (K = 1: a single run): each config resolved (train.py's, with `resume` and
    `stop_at`), each run into its output folder, or continuing its `resume` checkpoint in that run's own folder;
    `overrides`: each run's command-line overrides (what a resume checks). Returns the run folders. Every run folder
    is locked for as long as this trains (`lock.RunLock`): a second writer is refused before anything is read or
    written there."""
    cfgs = [dict(c) for c in cfgs]
    overrides = overrides or [{} for _ in cfgs]
    resumes = [c.pop("resume", None) for c in cfgs]
    stops = {c.pop("stop_at", None) for c in cfgs}
    if len(stops) > 1:
        raise ConfigError(f"the runs of one batch stop together; give them one stop_at (got {sorted(map(str, stops))}).")
    stop_at = stops.pop()
    if stop_at is not None:
        stop_at = whole_number(stop_at, "stop_at", 1)
    if len(cfgs) > 1 and any(resumes) and not all(resumes):
        raise ConfigError("a batch either starts all its runs or continues all of them; resume the runs with "
                          "checkpoints on their own.")
    run_dirs = [ckpt_io.resolve(r).parent if r else Path(d) for r, d in zip(resumes, output_dirs)]
    with contextlib.ExitStack() as locks:
        for d in run_dirs:
            locks.enter_context(RunLock(d))
        return _train(cfgs, run_dirs, resumes if resumes[0] else None, stop_at, overrides, progress)


def _resumed(c: dict, resume, over: dict) -> dict:
    """The checkpoint `resume`, loaded and checked against the command line (c, over), with the settings a resume
    may change applied to its config."""
    ck = ckpt_io.load(resume)
    ckpt_io.check_compatible(ck, ckpt_io.asked_identity(over, c))
    ignored = sorted(k for k in over if k not in RESUME_MAY_SET + ckpt_io.IDENTITY_OVERRIDES)
    if ignored:
        raise ConfigError(
            f"resume continues a run with its own config, so {', '.join(f'{k}={over[k]}' for k in ignored)} "
            f"would be ignored; a resume accepts only {', '.join(RESUME_MAY_SET)} (start a new run to change more)."
        )
    for key in ("total_frames", "lr"):  # what a resume may change: train for longer, or more gently
        if f"ppo.{key}" in over:
            ck["config"]["ppo"][key] = c["ppo"][key]
    return ck


def _train(cfgs: list[dict], run_dirs: list[Path], resumes: list | None, stop_at: int | None, overrides: list[dict],
           progress: bool) -> list[Path]:
    """Build the trainer (new, or continuing the checkpoints `resumes` with their own configs) and train."""
    if resumes:
        cks = [_resumed(c, r, over) for c, r, over in zip(cfgs, resumes, overrides)]
        for d in run_dirs:
            remove_stale_temps(d)
        run_cfgs = [ck["config"] for ck in cks]
        # threads: this command's if given, else the run's own (not the default recipe's: ppo=sb3 sets 1)
        set_threads(run_cfgs[0] | ({"threads": cfgs[0]["threads"]} if "threads" in overrides[0] else {}))
        trainer = make_trainer(run_cfgs, run_dirs, resume=cks)
        total = trainer.ppo.total_frames
        if trainer.frames >= min(total, stop_at or total):
            limit = f"stop_at={stop_at}" if stop_at is not None and stop_at < total else f"ppo.total_frames={total}"
            where = run_dirs[0] if len(run_dirs) == 1 else f"each of the {len(run_dirs)} runs"
            print(f"nothing is left to train: {where} has trained {trainer.frames} frames, as many as {limit} asks "
                  f"(to train it longer: {continue_command(run_dirs)} ppo.total_frames=N, N > {trainer.frames})")
            return run_dirs
        for d in run_dirs:
            print(f"resuming {d} at iteration {trainer.iteration} ({trainer.frames} frames)")
    else:
        set_threads(cfgs[0])
        trainer = make_trainer(cfgs, run_dirs)
    from .logs import plot_curves

    for d in run_dirs:
        warn_if_short(d, planned_bytes(trainer, stop_at), "this training's checkpoints, snapshots and logs")
    try:
        trainer.train(progress=progress, stop_at=stop_at)
        pngs = [plot_curves(d) for d in run_dirs]
    except WriteError as e:
        raise WriteError(f"{str(e).rstrip('.')}; {last_intact_runs(run_dirs)}") from e
    for d, png in zip(run_dirs, pngs):
        print(f"checkpoint: {d / ckpt_io.FILENAME}\ncurves: {png}\nlogs: {d / 'logs'}")
    stopped = getattr(trainer, "stopped_by", None)
    written = "checkpoint written" if len(run_dirs) == 1 else f"checkpoints of all {len(run_dirs)} runs written"
    if stopped is not None:
        print(f"stopped by {signal.Signals(stopped).name} at {trainer.frames} frames (iteration {trainer.iteration}), "
              f"{written}; continue with: {continue_command(run_dirs)}")
        sys.exit(128 + stopped)  # the shell's convention for a process ended by that signal
    total = trainer.ppo.total_frames
    if stop_at is not None and trainer.frames < total:
        print(f"stopped at {trainer.frames} of {total} frames (stop_at={stop_at}), {written}; continue with: "
              f"{continue_command(run_dirs)}")
    return run_dirs


