"""PPO by Stable-Baselines3 (`train.py ppo=sb3`, the baseline): the paper's library, in our run folder.

The run trains SB3's `PPO("MlpPolicy")` (as `spikingsoft.sb3.lean_ppo.LeanPPO`: SB3's update to the bit, with
less overhead per minibatch; conf/ppo/sb3.yaml: SB3's documented defaults but n_steps 512 and a linear lr schedule; separate 2x64 tanh actor and critic, a diagonal Gaussian with a
state-independent log std, actions clipped to the controller's box) on the batched snake through
`spikingsoft.sb3.SnakeVecEnv`, under `VecMonitor` and `VecNormalize` (running observation mean/std, clipped to
±`clip_obs`; rewards divided by the running std of the discounted return). One iteration = one SB3 rollout of
num_envs x steps_per_env frames, then `epochs` passes of minibatches of `minibatch_size`.

The run folder has what a torchrl run has, so evaluate.py, the figures and `train.py resume=RUN` treat both alike:
`checkpoint.pt` (the policy exported by `spikingsoft.sb3.policy.export_checkpoint`, plus the run's config, frames,
iteration and RNG states), `logs/csv/scalars/<metric>.csv` (episode_reward, success_rate, destruction_rate,
silence_rate, step_reward: the paper's unscaled rewards; fps, collect_s, update_s, lr; entropy, loss_objective,
loss_critic, kl_approx, clip_fraction, std from SB3's update), `snapshots/`, `training_curves.png`; and SB3's own
`sb3_model.zip` + `vecnormalize.pkl`, from which a resume continues. All three files are rewritten atomically,
the exported checkpoint last, every `checkpoint_every` iterations and at the end.

SB3's two files are pickles (SB3 and VecNormalize unpickle them to load), so a resume opens them only when they are
the run's own: the checkpoint, itself loaded as data, records their SHA-256 digests when it is written
(`sidecars`), and `resume=` refuses files whose digests differ, or a checkpoint that records none. A diverging
update (non-finite policy parameters or normaliser statistics after SB3's update) ends the run before the
checkpoint is written (`training.diverge`).
"""

from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..config import build_task
from ..errors import ConfigError
from ..files import make_folder, write_atomic
from ..settings import from_dict, whole_number
from ..training import checkpoint as ckpt_io

log = logging.getLogger(__name__)

TRAINER = "sb3"
MODEL, NORM = "sb3_model.zip", "vecnormalize.pkl"
LR_SCHEDULES = ("fixed", "linear")

SB3_LOGS = {"train/entropy_loss": "entropy", "train/policy_gradient_loss": "loss_objective",
            "train/value_loss": "loss_critic", "train/approx_kl": "kl_approx", "train/clip_fraction": "clip_fraction",
            "train/std": "std"}
"""SB3 logger keys of an update -> our metric names (entropy_loss is minus the entropy)."""


@dataclass(frozen=True)
class SB3Config:
    """`ppo=sb3`. Keys shared with the torchrl recipe (PPOConfig) mean the same; SB3's names in brackets."""

    trainer: str = TRAINER
    total_frames: int = 10_000_000
    steps_per_env: int = 512       # [n_steps] rollout length per snake (SB3's default: 2048)
    epochs: int = 10               # [n_epochs]
    minibatch_size: int = 64       # [batch_size]
    lr: float = 3e-4               # [learning_rate]
    lr_schedule: str = "linear"
    """`fixed`, or `linear`: lr · (1 − frames / total_frames), not below lr_min (SB3's progress_remaining)."""
    lr_min: float = 0.0
    gamma: float = 0.99
    lmbda: float = 0.95            # [gae_lambda]
    clip_epsilon: float = 0.2      # [clip_range]
    entropy_coeff: float = 0.0     # [ent_coef]
    critic_coeff: float = 0.5      # [vf_coef]
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    """[target_kl] stop an update's epochs once the approximate KL from the rollout's policy passes 1.5 x this."""
    normalize_advantage: bool = True
    norm_obs: bool = True          # VecNormalize(norm_obs)
    norm_reward: bool = True       # VecNormalize(norm_reward): rewards / running std of the discounted return
    clip_obs: float = 10.0
    time_limit: float = 50.0       # training episode length, s
    end_at_touch: bool = True
    bootstrap_touch: bool = False
    """A touch ends the training episode, but its return is bootstrapped from the value of the touching state, as
    for a time-out, instead of ending at 0 (`spikingsoft.sb3.SnakeVecEnv`); a destruction still ends at 0."""
    stagger_start: bool = False
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0
    """[policy_kwargs.log_std_init] the Gaussian's initial log std, in the controller's action units (learned after)."""
    use_sde: bool = False
    """[use_sde] generalised state-dependent exploration: the action noise is the policy's last hidden features times
    a learned noise matrix, redrawn every `sde_sample_freq` steps, instead of independent Gaussian draws each step.
    Its action std is then about |features| · exp(log_std_init) (up to 8x exp(log_std_init) for 64 tanh features)."""
    sde_sample_freq: int = -1
    """[sde_sample_freq] steps between noise-matrix draws with use_sde; -1: once per rollout."""
    checkpoint_every: int = 20     # iterations (rollouts)
    snapshots: tuple[int, ...] = ()

    @classmethod
    def from_dict(cls, d: dict) -> "SB3Config":
        from ..training.ppo import check_settings

        c = from_dict(cls, d, "ppo")
        check_settings(c, whole=("total_frames", "steps_per_env", "epochs", "minibatch_size", "checkpoint_every"),
                       positive=("lr", "time_limit", "clip_epsilon", "max_grad_norm", "clip_obs"),
                       nonnegative=("entropy_coeff", "critic_coeff", "lr_min"), schedules=LR_SCHEDULES,
                       where=" with ppo=sb3")
        if c.target_kl is not None and not (isinstance(c.target_kl, (int, float)) and c.target_kl > 0):
            raise ConfigError(f"ppo.target_kl={c.target_kl!r} is not valid: it must be a positive number or null.")
        if not (isinstance(c.log_std_init, (int, float)) and not isinstance(c.log_std_init, bool)
                and -5.0 <= c.log_std_init <= 5.0):
            raise ConfigError(f"ppo.log_std_init={c.log_std_init!r} is not valid: it must be a number in [-5, 5] "
                              "(the natural log of the initial action std).")
        if not isinstance(c.use_sde, bool):
            raise ConfigError(f"ppo.use_sde={c.use_sde!r} is not valid: it must be true or false.")
        if not (isinstance(c.sde_sample_freq, int) and not isinstance(c.sde_sample_freq, bool)
                and (c.sde_sample_freq == -1 or c.sde_sample_freq >= 1)):
            raise ConfigError(f"ppo.sde_sample_freq={c.sde_sample_freq!r} is not valid: it must be -1 (once per "
                              "rollout) or a whole number of steps >= 1.")
        return c


class LinearLR:
    """SB3 learning-rate schedule: progress_remaining (1 -> 0 over the run) -> max(lr_min, lr · progress)."""

    def __init__(self, lr: float, lr_min: float = 0.0, linear: bool = False):
        self.lr, self.lr_min, self.linear = lr, lr_min, linear

    def __call__(self, progress_remaining: float) -> float:
        return max(self.lr_min, self.lr * progress_remaining) if self.linear else self.lr


class SB3Trainer:
    """Builds SB3's PPO from a resolved config dict and trains into `run_dir` (module docstring for the files)."""

    def __init__(self, cfg: dict, run_dir: str | Path, resume: dict | None = None):
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

        from .lean_ppo import LeanPPO
        from .vec_env import SnakeVecEnv

        self.cfg = {k: v for k, v in cfg.items() if k != "sb3"}  # "sb3": the exported layout, rewritten on save
        self.run_dir = Path(run_dir)
        self.ppo = SB3Config.from_dict(self.cfg.get("ppo", {}))
        self.seed = whole_number(self.cfg.get("seed", 0), "seed")
        torch.manual_seed(self.seed)
        self.task = build_task(self.cfg, time_limit=self.ppo.time_limit, end_at_touch=self.ppo.end_at_touch,
                               stagger_start=self.ppo.stagger_start)
        monitor = VecMonitor(SnakeVecEnv(task=self.task, bootstrap_touch=self.ppo.bootstrap_touch))
        self.frames_per_batch = self.task.num_envs * self.ppo.steps_per_env
        lr = LinearLR(self.ppo.lr, self.ppo.lr_min, self.ppo.lr_schedule == "linear")
        p = self.ppo
        model_zip, norm_pkl = self.run_dir / MODEL, self.run_dir / NORM
        if resume is not None:
            if not (model_zip.is_file() and norm_pkl.is_file()):
                raise ConfigError(f"{str(self.run_dir)!r} has no {MODEL} and {NORM} to resume this ppo=sb3 run from; "
                                  "start a new run.")
            check_sidecars(self.run_dir, resume)
            self.env = VecNormalize.load(str(norm_pkl), monitor)
            self.model = LeanPPO.load(str(model_zip), env=self.env, device="cpu",
                                  custom_objects={"learning_rate": lr, "lr_schedule": lr})
            self.model._last_obs = None  # the snakes are new: learn() resets them
            if "rng" in resume:  # after load, which reseeds torch and numpy with the run's seed
                torch.set_rng_state(resume["rng"]["torch"])
                if "numpy" in resume["rng"]:
                    np.random.set_state(resume["rng"]["numpy"])
                self.task.generator.set_state(resume["rng"]["task"])
        else:
            self.env = VecNormalize(monitor, norm_obs=p.norm_obs, norm_reward=p.norm_reward, clip_obs=p.clip_obs,
                                    gamma=p.gamma)
            self.model = LeanPPO(
                "MlpPolicy", self.env, learning_rate=lr, n_steps=p.steps_per_env, batch_size=p.minibatch_size,
                n_epochs=p.epochs, gamma=p.gamma, gae_lambda=p.lmbda, clip_range=p.clip_epsilon,
                ent_coef=p.entropy_coeff, vf_coef=p.critic_coeff, max_grad_norm=p.max_grad_norm,
                normalize_advantage=p.normalize_advantage, target_kl=p.target_kl, seed=self.seed, device="cpu", verbose=0,
                use_sde=p.use_sde, sde_sample_freq=p.sde_sample_freq,
                policy_kwargs={"net_arch": {"pi": list(p.hidden), "vf": list(p.hidden)},
                               "activation_fn": torch.nn.Tanh, "log_std_init": float(p.log_std_init)},
            )
        self.frames = int(self.model.num_timesteps)
        self.iteration = self.frames // self.frames_per_batch

    # --- checkpoints ---------------------------------------------------------------------------------------------
    def save(self, path: Path | None = None) -> Path:
        """SB3's model and normaliser, then the exported checkpoint (atomically, in that order)."""
        from .policy import export_checkpoint

        self._check_finite()
        if path is None:
            write_atomic(self.run_dir / MODEL, self.model.save)
            write_atomic(self.run_dir / NORM, self.env.save)
        extra = {"iteration": self.iteration, "trainer": TRAINER,
                 # what a resume checks SB3's pickles against (a snapshot is not resumed from them)
                 **({"sidecars": {name: sha256(self.run_dir / name) for name in (MODEL, NORM)}} if path is None else {}),
                 "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                         "task": self.task.generator.get_state()}}
        return export_checkpoint(self.model, self.env, self.cfg, path or self.run_dir / ckpt_io.FILENAME,
                                 self.frames, extra=extra)

    def _check_finite(self) -> None:
        """TrainingDiverged when SB3's policy parameters, its Adam moments or VecNormalize's statistics are not
        finite: a diverged state is never written."""
        from ..training.diverge import diverged, nonfinite_names

        named = {f"parameter {k}": v for k, v in self.model.policy.state_dict().items() if v.is_floating_point()}
        for group in self.model.policy.optimizer.state.values():
            named.update({f"Adam's {k}": v for k, v in group.items() if torch.is_tensor(v) and v.is_floating_point()})
        if self.env.norm_obs:
            named.update({"the observation normaliser": torch.as_tensor(self.env.obs_rms.var),
                          "the observation mean": torch.as_tensor(self.env.obs_rms.mean)})
        bad = nonfinite_names(named)
        if bad:
            shown = ", ".join(bad[:3]) + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
            raise diverged(self.run_dir, self.iteration, self.frames, f"SB3's update ({shown})", self.ppo.lr)

    # --- training ----------------------------------------------------------------------------------------------
    def train(self, progress: bool = True, on_iteration=None, stop_at: int | None = None) -> dict:
        """Train until total_frames, or until a stop signal (SIGTERM, Ctrl-C; `stopped_by`) ends the iteration in
        progress, as the default trainer does: the rollout being collected is finished and SB3's update on it runs,
        then the checkpoint is written at that boundary (before any step of the next rollout) and learn() is left at
        the next step. Returns the last iteration's metrics. `stop_at` is refused: SB3's schedule ends where learn()
        is told to, so set ppo.total_frames instead."""
        from stable_baselines3.common.callbacks import BaseCallback

        from ..training.logs import RunLogger
        from ..training.ppo import _progress
        from ..training.stop import StopRequest

        if stop_at is not None:
            raise ConfigError(f"stop_at={stop_at} is for ppo=torchrl; with ppo={TRAINER} set ppo.total_frames "
                              "instead (its learning-rate schedule then ends there).")
        self.stopped_by = None

        remaining = self.ppo.total_frames - self.frames
        if remaining <= 0:
            log.info("nothing to do: %d frames already trained", self.frames)
            return {}
        make_folder(self.run_dir, parents=True)
        logger = RunLogger(self.run_dir, first_iteration=self.iteration)
        bar = _progress(self.ppo.total_frames, self.frames, progress)
        trainer = self

        class Iteration(BaseCallback):
            """Per-rollout statistics; logs an iteration once SB3's update that follows it has run."""

            def __init__(self, stop: StopRequest):
                super().__init__()
                self.stop = stop
                self.stopping = False
                """True once the checkpoint at a stop has been written: learn() is left at the next step."""
                self.pending: dict | None = None
                self.last: dict = {}
                self.t = time.perf_counter()

            def _on_rollout_start(self) -> None:
                saved = self.flush()
                if self.stop.requested and not self.stopping:
                    if not saved:
                        trainer.save()
                    self.stopping = True
                self.rewards, self.reached, self.destroyed, self.silence, self.step_reward = [], [], [], [], []
                self.t = time.perf_counter()

            def _on_step(self) -> bool:
                if self.stopping:  # this step of the next rollout is dropped: the checkpoint is before it
                    return False
                infos, dones = self.locals["infos"], self.locals["dones"]
                self.silence.append(float(np.mean([i["silence"] for i in infos])))
                self.step_reward.append(float(np.mean(trainer.env.get_original_reward())))
                for info, done in zip(infos, dones):
                    if done and "episode" in info:
                        self.rewards.append(info["episode"]["r"])
                        self.reached.append(bool(info["reached"]))
                        self.destroyed.append(bool(info["destroyed"]))
                return True

            def _on_rollout_end(self) -> None:
                nan = float("nan")
                n = len(self.rewards)
                self.pending = {
                    "episodes": n,
                    "episode_reward": float(np.mean(self.rewards)) if n else nan,
                    "success_rate": float(np.mean(self.reached)) if n else nan,
                    "destruction_rate": float(np.mean(self.destroyed)) if n else nan,
                    "step_reward": float(np.mean(self.step_reward)),
                    "silence_rate": float(np.mean(self.silence)),
                    "collect_s": time.perf_counter() - self.t,
                    "lr": float(self.model.lr_schedule(self.model._current_progress_remaining)),
                }
                self.t = time.perf_counter()

            def flush(self) -> bool:
                """Log the pending rollout with the update that followed it, checkpoint, snapshot; True if the
                periodic checkpoint was written."""
                if self.pending is None:
                    return False
                m = self.pending
                self.pending = None
                m["update_s"] = time.perf_counter() - self.t
                values = self.model.logger.name_to_value
                for k, name in SB3_LOGS.items():
                    if k in values:
                        m[name] = -float(values[k]) if name == "entropy" else float(values[k])
                before = trainer.frames
                trainer.frames = int(self.model.num_timesteps)
                trainer.iteration += 1
                trainer._check_finite()  # after every update: a diverged run ends here, nothing written
                m["frames"] = trainer.frames
                m["fps"] = (trainer.frames - before) / max(m["collect_s"] + m["update_s"], 1e-9)
                logger.log(trainer.iteration, m)
                saved = trainer.iteration % trainer.ppo.checkpoint_every == 0
                if saved:
                    trainer.save()
                for mark in trainer.ppo.snapshots:
                    if before < mark <= trainer.frames:
                        folder = make_folder(trainer.run_dir / "snapshots")
                        trainer.save(folder / f"checkpoint_{trainer.frames}.pt")
                bar.update(trainer.frames - before)
                bar.set_postfix(reward=f"{m['episode_reward']:.0f}", success=f"{m['success_rate']:.0%}",
                                destroyed=f"{m['destruction_rate']:.0%}", fps=f"{m['fps']:.0f}")
                self.last = m
                if on_iteration is not None:
                    on_iteration(trainer, m)
                return saved

        try:
            with StopRequest() as stop:
                cb = Iteration(stop)
                # SB3 rounds up to whole rollouts, as the torchrl trainer does
                self.model.learn(remaining, callback=cb, reset_num_timesteps=False)
            self.stopped_by = stop.signum
            if not cb.stopping:  # else the checkpoint at the stop is written, and SB3 has counted one step more
                cb.flush()
                self.save()
        finally:
            bar.close()
            logger.close()
        return cb.last


def sha256(path: Path) -> str:
    """The SHA-256 digest of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_sidecars(run_dir: Path, ck: dict) -> None:
    """Refuse, in one sentence, SB3 files beside a checkpoint that are not the ones it was written with (their
    SHA-256 digests differ from those it records), before anything unpickles them."""
    recorded = ck.get("sidecars")
    if not isinstance(recorded, dict):
        raise ConfigError(f"{str(run_dir / ckpt_io.FILENAME)!r} records no digests of {MODEL} and {NORM} (it was "
                          "written before they were recorded), so those pickles are not opened; evaluate.py still "
                          "plays the checkpoint, and a new run continues the training.")
    for name in (MODEL, NORM):
        if recorded.get(name) != sha256(run_dir / name):
            raise ConfigError(f"{str(run_dir / name)!r} is not the file this run's checkpoint was written with (its "
                              "SHA-256 differs), and unpickling it could run code, so the resume was refused; "
                              "restore the run's own file or start a new run.")
