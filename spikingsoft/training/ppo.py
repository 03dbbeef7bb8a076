"""PPO on the batched snake env with TorchRL's Collector, GAE, ClipPPOLoss and replay buffer.

One iteration: collect num_envs x steps_per_env frames with the stochastic policy, compute GAE, run `epochs`
passes of minibatch updates, update the observation normaliser, log, and checkpoint every `checkpoint_every`
iterations and at the end. Resuming restores networks, optimiser, normaliser, RNG states and counters; the
envs restart fresh episodes.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from ..config import build_task, snake_config, to_dict
from ..resources import check_memory
from ..env import SnakeEnv
from ..errors import ConfigError
from ..settings import from_dict, whole_number
from . import checkpoint as ckpt_io
from .networks import OBS_NORMS, make_actor_critic

log = logging.getLogger(__name__)


LOSS_KEYS = ("observation", "action", "action_log_prob", "advantage", "value_target")
"""What ClipPPOLoss reads from a minibatch once GAE has written the advantage and value target."""

CRITIC_LOSSES = ("l1", "l2", "smooth_l1")
"""ClipPPOLoss's loss_critic_type values."""

LR_SCHEDULES = ("fixed", "kl", "linear")
"""PPOConfig.lr_schedule values."""


@dataclass(frozen=True)
class PPOConfig:
    trainer: str = "torchrl"
    """This recipe; `sb3` is Stable-Baselines3's (training.sb3_trainer.SB3Config, conf/ppo/sb3.yaml)."""
    total_frames: int = 10_000_000
    steps_per_env: int = 16
    time_limit: float = 25.0
    end_at_touch: bool = True
    """Training episodes end at the touch (as evaluation's do); False: they go on to time_limit (TaskConfig)."""
    stagger_start: bool = False
    """The first training episode of each snake starts at a random step of its time budget (TaskConfig)."""
    epochs: int = 10
    minibatch_size: int = 512
    lr: float = 1e-3
    lr_schedule: str = "fixed"
    """`fixed`, or `kl`: after every minibatch step the learning rate is divided by 1.5 when the policy's
    approximate KL from the behaviour policy exceeds 2·desired_kl and multiplied by 1.5 below desired_kl/2, within
    [lr_min, lr_max] (rsl_rl's adaptive schedule); `linear`: lr · (1 − frames / total_frames) at each
    iteration, not below lr_min (CleanRL's annealing)."""
    desired_kl: float = 0.01
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 1e-2
    critic_coeff: float = 0.5
    loss_critic_type: str = "smooth_l1"
    normalize_advantage: bool = True
    max_grad_norm: float = 0.5
    reward_scale: float = 0.01
    hidden: tuple[int, ...] = (64, 64)
    obs_norm: str = "diag"
    """Observation normaliser (networks.RunningNorm): `diag` or `whiten`. The dataclass default is what
    checkpoints written before this setting existed used; conf/ppo/torchrl.yaml sets the recipe's choice."""
    checkpoint_every: int = 10
    snapshots: tuple[int, ...] = ()
    """Frame counts at which a copy of the checkpoint is kept as snapshots/checkpoint_<frames>.pt (the first
    iteration at or past each), for success-against-frames curves."""

    @classmethod
    def from_dict(cls, d: dict) -> "PPOConfig":
        c = from_dict(cls, d, "ppo")
        check_settings(c, whole=("total_frames", "steps_per_env", "epochs", "minibatch_size", "checkpoint_every"),
                       positive=("lr", "time_limit", "reward_scale", "clip_epsilon", "max_grad_norm"),
                       nonnegative=("entropy_coeff", "critic_coeff"), schedules=LR_SCHEDULES)
        if c.obs_norm not in OBS_NORMS:
            raise ConfigError(f"ppo.obs_norm={c.obs_norm!r} is not valid; accepted: {', '.join(OBS_NORMS)}.")
        if not 0 < c.lr_min <= c.lr_max:
            raise ConfigError(f"ppo.lr_min={c.lr_min} and ppo.lr_max={c.lr_max} are not valid: they need "
                              "0 < lr_min <= lr_max.")
        if not c.desired_kl > 0:
            raise ConfigError(f"ppo.desired_kl={c.desired_kl!r} is not valid: it must be positive.")
        if c.loss_critic_type not in CRITIC_LOSSES:
            raise ConfigError(f"ppo.loss_critic_type={c.loss_critic_type!r} is not valid; accepted: "
                              f"{', '.join(CRITIC_LOSSES)}.")
        return c


def check_settings(c, whole: tuple[str, ...], positive: tuple[str, ...], nonnegative: tuple[str, ...],
                   schedules: tuple[str, ...], where: str = "") -> None:
    """The checks both recipes' settings share (PPOConfig, sb3_trainer.SB3Config): each refusal one sentence
    naming the key, its value and what is accepted (`where`: appended to "is not valid", e.g. " with ppo=sb3")."""
    for k in whole:
        whole_number(getattr(c, k), f"ppo.{k}", 1)
    for k in positive:
        if not getattr(c, k) > 0:
            raise ConfigError(f"ppo.{k}={getattr(c, k)!r} is not valid: it must be positive.")
    for k in nonnegative:
        if not getattr(c, k) >= 0:
            raise ConfigError(f"ppo.{k}={getattr(c, k)!r} is not valid: it must be >= 0.")
    if not 0 < c.gamma <= 1:
        raise ConfigError(f"ppo.gamma={c.gamma} is not valid: it must lie in (0, 1].")
    if not 0 <= c.lmbda <= 1:
        raise ConfigError(f"ppo.lmbda={c.lmbda} is not valid: it must lie in [0, 1].")
    if c.lr_schedule not in schedules:
        raise ConfigError(f"ppo.lr_schedule={c.lr_schedule!r} is not valid{where}; accepted: {', '.join(schedules)}.")
    for f in c.snapshots:
        whole_number(f, "ppo.snapshots", 1)
    if not (c.hidden and all(h >= 1 for h in c.hidden)):
        raise ConfigError(f"ppo.hidden={list(c.hidden)} is not valid: it needs one or more layer widths >= 1.")


class Trainer:
    """Builds everything from a resolved config dict and trains into `run_dir`."""

    def __init__(self, cfg: dict, run_dir: str | Path, resume: dict | None = None):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.ppo = PPOConfig.from_dict(cfg.get("ppo", {}))
        seed = whole_number(cfg.get("seed", 0), "seed")
        self._check_memory(cfg)
        torch.manual_seed(seed)
        self.task = build_task(cfg, time_limit=self.ppo.time_limit, end_at_touch=self.ppo.end_at_touch,
                               stagger_start=self.ppo.stagger_start)
        self.env = TransformedEnv(SnakeEnv(self.task), RewardSum())
        self.env.set_seed(seed)
        lo, hi = self.task.controller.action_bounds
        self.actor, self.critic, self.norm = make_actor_critic(
            self.task.obs_dim, self.task.action_dim, lo, hi, list(self.ppo.hidden), self.task.dtype, self.task.device,
            obs_norm=self.ppo.obs_norm,
        )
        self.loss = ClipPPOLoss(
            self.actor, self.critic, clip_epsilon=self.ppo.clip_epsilon, entropy_coeff=self.ppo.entropy_coeff,
            critic_coeff=self.ppo.critic_coeff, loss_critic_type=self.ppo.loss_critic_type,
            normalize_advantage=self.ppo.normalize_advantage,
        )
        self.gae = GAE(gamma=self.ppo.gamma, lmbda=self.ppo.lmbda, value_network=self.critic, average_gae=False)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=self.ppo.lr, fused=True)
        self.iteration, self.frames = 0, 0
        if resume is not None:
            self._restore(resume)
        self.frames_per_batch = self.task.num_envs * self.ppo.steps_per_env

    def _check_memory(self, cfg: dict) -> None:
        """Refuse a rollout that cannot fit in memory, before anything is allocated."""
        snake = snake_config(cfg)
        envs = whole_number(cfg.get("num_envs", 16), "num_envs", 1)
        frames = envs * self.ppo.steps_per_env
        # one frame as the collector stores it (observation, readouts, their next-step copies, action and its
        # distribution), the replay buffer's copy and the GAE temporaries: float32 words, rounded up
        words = 4 * (2 * (snake.n_elements + 1) + 3 * (snake.n_elements + 1) + 8 * snake.segments + 16)
        check_memory(frames * words * 4 * 2, f"num_envs={envs} with ppo.steps_per_env={self.ppo.steps_per_env} "
                     f"({frames} frames per rollout)", "use fewer envs or a shorter rollout")

    # --- checkpoints ---------------------------------------------------------------------------------------------
    def state(self) -> dict:
        return {
            "format": 1,
            "identity": {**ckpt_io.identity(self.cfg), "obs_dim": self.task.obs_dim,
                         "action_dim": self.task.action_dim},
            "config": self.cfg,
            "iteration": self.iteration,
            "frames": self.frames,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "optimizer": self.optim.state_dict(),
            "rng": {"torch": torch.get_rng_state(), "task": self.task.generator.get_state()},
        }

    def save(self) -> Path:
        return ckpt_io.save_atomic(self.state(), self.run_dir / ckpt_io.FILENAME)

    def _snapshot(self, frames_before: int) -> None:
        """Keep snapshots/checkpoint_<frames>.pt for each ppo.snapshots mark this iteration passed."""
        for mark in self.ppo.snapshots:
            if frames_before < mark <= self.frames:
                ckpt_io.save_atomic(self.state(), self.run_dir / "snapshots" / f"checkpoint_{self.frames}.pt")

    def _restore(self, ck: dict) -> None:
        self.actor.load_state_dict(ck["actor"])
        self.critic.load_state_dict(ck["critic"])
        self.optim.load_state_dict(ck["optimizer"])
        torch.set_rng_state(ck["rng"]["torch"])
        self.task.generator.set_state(ck["rng"]["task"])
        self.iteration, self.frames = int(ck["iteration"]), int(ck["frames"])

    # --- training ----------------------------------------------------------------------------------------------
    def train(self, progress: bool = True, on_iteration=None) -> dict:
        """Train until total_frames; returns the last iteration's metrics."""
        from .logs import RunLogger

        remaining = self.ppo.total_frames - self.frames
        if remaining <= 0:
            log.info("nothing to do: %d frames already trained", self.frames)
            return {}
        logger = RunLogger(self.run_dir, first_iteration=self.iteration)
        collector = Collector(self.env, self.actor, frames_per_batch=self.frames_per_batch,
                              total_frames=-(-remaining // self.frames_per_batch) * self.frames_per_batch,
                              auto_register_policy_transforms=False)
        buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(self.frames_per_batch, device=self.task.device),
            sampler=SamplerWithoutReplacement(), batch_size=min(self.ppo.minibatch_size, self.frames_per_batch),
        )
        bar = _progress(self.ppo.total_frames, self.frames, progress)
        metrics: dict = {}
        t_collect = time.perf_counter()
        for data in collector:
            collect_s = time.perf_counter() - t_collect
            t0 = time.perf_counter()
            metrics = self._update(data, buffer)
            update_s = time.perf_counter() - t0
            self.iteration += 1
            self.frames += data.numel()
            metrics.update(frames=self.frames, fps=data.numel() / (collect_s + update_s),
                           collect_s=collect_s, update_s=update_s)
            logger.log(self.iteration, metrics)
            if self.iteration % self.ppo.checkpoint_every == 0 or self.frames >= self.ppo.total_frames:
                self.save()
            self._snapshot(self.frames - data.numel())
            bar.update(data.numel())
            bar.set_postfix(reward=f"{metrics['episode_reward']:.0f}", success=f"{metrics['success_rate']:.0%}",
                            destroyed=f"{metrics['destruction_rate']:.0%}", fps=f"{metrics['fps']:.0f}")
            if on_iteration is not None:
                on_iteration(self, metrics)
            collector.update_policy_weights_()
            t_collect = time.perf_counter()
        collector.shutdown()
        bar.close()
        self.save()
        logger.close()
        return metrics

    def _update(self, data: TensorDict, buffer: TensorDictReplayBuffer) -> dict:
        nxt = data["next"]
        done = nxt["done"].squeeze(-1)
        episodes = int(done.sum())
        ep_reward = nxt["episode_reward"].squeeze(-1)[done]
        stats = {
            "episodes": episodes,
            "episode_reward": ep_reward.mean().item() if episodes else float("nan"),
            "success_rate": nxt["reached"].squeeze(-1)[done].float().mean().item() if episodes else float("nan"),
            "destruction_rate": nxt["destroyed"].squeeze(-1)[done].float().mean().item() if episodes else float("nan"),
            "step_reward": nxt["reward"].mean().item(),
            "silence_rate": nxt["silence"].mean().item(),
        }
        train = data.exclude("episode_reward", ("next", "episode_reward"))
        train.set(("next", "reward"), nxt["reward"] * self.ppo.reward_scale)
        with torch.no_grad():
            self.gae(train)
        buffer.empty()
        buffer.extend(train.select(*LOSS_KEYS).reshape(-1))  # only what the loss reads: sampling stays cheap
        sums: dict[str, float] = {}
        n = 0
        if self.ppo.lr_schedule == "linear":
            self._set_lr(max(self.ppo.lr_min, self.ppo.lr * (1.0 - self.frames / self.ppo.total_frames)))
        for _ in range(self.ppo.epochs):
            for _ in range(max(1, len(buffer) // buffer._batch_size)):
                mb = buffer.sample()
                out = self.loss(mb)
                loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optim.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.ppo.max_grad_norm)
                self.optim.step()
                for k in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx"):
                    if k in out.keys():
                        sums[k] = sums.get(k, 0.0) + out[k].mean().item()
                if self.ppo.lr_schedule == "kl":
                    self._adapt_lr(out["kl_approx"].mean().item())
                n += 1
        self.norm.update(data["observation"])
        stats.update({k: v / n for k, v in sums.items()})
        stats["lr"] = self.optim.param_groups[0]["lr"]
        return stats

    def _adapt_lr(self, kl: float) -> None:
        """rsl_rl's adaptive learning rate from the approximate KL of the last minibatch (PPOConfig.lr_schedule)."""
        lr = self.optim.param_groups[0]["lr"]
        if kl > 2.0 * self.ppo.desired_kl:
            lr = max(self.ppo.lr_min, lr / 1.5)
        elif 0.0 < kl < 0.5 * self.ppo.desired_kl:
            lr = min(self.ppo.lr_max, lr * 1.5)
        self._set_lr(lr)

    def _set_lr(self, lr: float) -> None:
        for group in self.optim.param_groups:
            group["lr"] = lr


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="frames", disable=not enabled, dynamic_ncols=True,
                smoothing=0.1)
