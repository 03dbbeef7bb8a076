"""PPO on the batched snake env with TorchRL's Collector, GAE and ClipPPOLoss: `python train.py`.

One iteration: collect num_envs x steps_per_env frames with the stochastic policy, scale the rewards (by the
running std of the discounted return, or by a fixed factor), compute GAE, run `epochs` passes of minibatch
updates, update the observation normaliser, log, and checkpoint every `checkpoint_every` iterations and at the
end. Resuming restores networks, optimiser, normalisers, RNG states and counters; the envs restart fresh episodes.

The default recipe (conf/ppo/torchrl.yaml) is PPO as Stable-Baselines3 runs it, in TorchRL: a state-independent
Gaussian with orthogonal initialisation, observations by running mean/std clipped at 10, rewards by the running std
of the discounted return, MSE value loss, Adam eps 1e-5, no entropy bonus, lr 3e-4 annealed linearly to 0, 50 s
episodes, 8192 frames per update in minibatches of 64 for 10 epochs. `ppo.compile` compiles the gradient steps
(loss, gradient, clip and Adam: `sgd_step.CompiledStep`), two consecutive minibatches per compiled call (timings in
sgd_step's docstring).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from ..config import build_task, snake_config, to_dict
from ..resources import check_memory
from ..env import SnakeEnv
from ..errors import ConfigError
from ..files import make_folder
from ..settings import from_dict, share, whole_number
from . import checkpoint as ckpt_io
from .diverge import UpdateGuard, diverged, nonfinite_names
from .networks import DISTRIBUTIONS, INITS, OBS_NORMS, make_actor_critic, mirror_signs
from .flat_params import flatten_parameters
from .reward_norm import ReturnNorm
from .saved_runs import saved_recipe
from .sgd_step import STEPS_PER_CALL, CompiledStep, EagerStep, MinibatchLoss
from .step_norm import NORM_KEY, StepObsNorm, prenormalised
from .stop import StopRequest

log = logging.getLogger(__name__)


LOSS_KEYS = ("observation", "action", "action_log_prob", "advantage", "value_target")
"""What ClipPPOLoss reads from a minibatch once GAE has written the advantage and value target."""

CRITIC_LOSSES = ("l1", "l2", "smooth_l1")
"""ClipPPOLoss's loss_critic_type values."""

LR_SCHEDULES = ("fixed", "kl", "linear")
"""PPOConfig.lr_schedule values."""

REWARD_NORMS = ("return", "scale")
"""PPOConfig.reward_norm values."""

OBS_NORM_UPDATES = ("rollout", "step")
"""PPOConfig.obs_norm_update and PPOConfig.reward_norm_update values."""

@dataclass(frozen=True)
class PPOConfig:
    trainer: str = "torchrl"
    """This recipe; `sb3` is Stable-Baselines3's (spikingsoft.sb3.trainer.SB3Config, conf/ppo/sb3.yaml)."""
    total_frames: int = 10_000_000
    steps_per_env: int = 128
    time_limit: float = 50.0
    end_at_touch: bool = True
    """Training episodes end at the touch (as evaluation's do); False: they go on to time_limit (TaskConfig)."""
    behind_share: float = 0.0
    """Share of training targets drawn from the disk's part behind the start (x < 0; TaskConfig.behind_share);
    0: the paper's uniform disk. Evaluation always draws from the whole disk."""
    stagger_start: bool = False
    """The first training episode of each snake starts at a random step of its time budget (TaskConfig)."""
    epochs: int = 10
    minibatch_size: int = 64
    lr: float = 3e-4
    lr_schedule: str = "linear"
    """`fixed`, or `kl`: after every minibatch step the learning rate is divided by 1.5 when the policy's
    approximate KL from the behaviour policy exceeds 2·desired_kl and multiplied by 1.5 below desired_kl/2, within
    [lr_min, lr_max] (rsl_rl's adaptive schedule); `linear`: lr · (1 − frames / total_frames) at each
    iteration, counted after that iteration's rollout, not below lr_min (SB3's progress_remaining)."""
    desired_kl: float = 0.01
    lr_min: float = 0.0
    lr_max: float = 1e-2
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.0
    critic_coeff: float = 0.5
    loss_critic_type: str = "l2"
    normalize_advantage: bool = True
    max_grad_norm: float = 0.5
    reward_norm: str = "return"
    """`return`: rewards divided by the running std of the discounted return, clipped to ±clip_reward
    (reward_norm.ReturnNorm); `scale`: multiplied by reward_scale."""
    reward_norm_update: str = "rollout"
    """With reward_norm=return, when the return statistics learn: `rollout`, from all of a rollout's steps before
    its rewards are scaled (one scale per rollout); `step`, at every step before that step's reward is scaled, as
    Stable-Baselines3's VecNormalize. The statistics after a rollout are the same either way."""
    reward_scale: float = 0.01
    clip_reward: float = 10.0
    adam_eps: float = 1e-5
    hidden: tuple[int, ...] = (64, 64)
    distribution: str = "gaussian"
    """The actor's action distribution (networks.make_actor_critic): `gaussian` or `tanh_normal`."""
    init: str = "orthogonal"
    """Linear-layer initialisation: `orthogonal` (gains √2, 0.01 policy head, 1 value head) or `default` (torch's)."""
    log_std_init: float = 0.0
    """The Gaussian's initial log std, in the controller's action units (learned after)."""
    update_threads: int = 1
    """torch threads of the policy, GAE and the PPO update; the fused physics steps the snakes on the run's
    `threads`. Minibatches of 64 and 64 snakes through 2x64 networks are too small to share between threads: on 2
    cores a second one only added synchronisation (collection 2.84 s per 8192 frames against 2.75 s on one)."""
    compile: bool = False
    """torch.compile the gradient steps: loss, gradient, clip and Adam of two consecutive minibatches in one graph
    (`sgd_step.CompiledStep`; about 30 s of compiling at the start; conf/ppo/torchrl.yaml sets it)."""
    obs_norm: str = "diag"
    """Observation normaliser (networks.RunningNorm): `diag` or `whiten`. The dataclass default is what
    checkpoints written before this setting existed used; conf/ppo/torchrl.yaml sets the recipe's choice."""
    obs_norm_update: str = "rollout"
    """When the observation statistics learn: `rollout`, once per iteration after the update (the policy carries
    the normaliser and acts on raw observations); `step`, at every env step before the policy acts, as
    Stable-Baselines3's VecNormalize (step_norm.StepObsNorm: the normalised observations are stored and trained on)."""
    mirror: bool = True
    """Mirror-symmetric actor and critic (networks.Mirrored): each averages its 2x64 MLP over the observation and its
    mirror image (y -> -y), so a policy that learns to turn one way turns the other way too (results/turn_3x6/).
    obs_norm_update=rollout only; a controller without the symmetry (cpg: its initial extensor bias) gets plain MLPs
    (`networks.mirror_signs`). On in the default recipe since 2026-12-21 (`ppo=unmirrored`: off); runs before the key:
    off."""
    checkpoint_every: int = 20
    snapshots: tuple[int, ...] = ()
    """Frame counts at which a copy of the checkpoint is kept as snapshots/checkpoint_<frames>.pt (the first
    iteration at or past each), for success-against-frames curves."""

    @classmethod
    def from_dict(cls, d: dict, checkpoint: bool = False) -> "PPOConfig":
        """The recipe `d` describes (cfg["ppo"]); `checkpoint`: d is a saved run's, so keys it lacks take the
        values runs used before they existed (`saved_runs.saved_recipe`), not today's defaults."""
        if checkpoint:
            d = saved_recipe(d)
        c = from_dict(cls, d, "ppo")
        check_settings(c, whole=("total_frames", "steps_per_env", "epochs", "minibatch_size", "checkpoint_every",
                                 "update_threads"),
                       positive=("lr", "time_limit", "reward_scale", "clip_epsilon", "max_grad_norm", "clip_reward",
                                 "adam_eps"),
                       nonnegative=("entropy_coeff", "critic_coeff"), schedules=LR_SCHEDULES)
        for key, accepted in (("distribution", DISTRIBUTIONS), ("init", INITS), ("reward_norm", REWARD_NORMS),
                              ("obs_norm_update", OBS_NORM_UPDATES), ("reward_norm_update", OBS_NORM_UPDATES)):
            if getattr(c, key) not in accepted:
                raise ConfigError(f"ppo.{key}={getattr(c, key)!r} is not valid; accepted: {', '.join(accepted)}.")
        if not (isinstance(c.log_std_init, (int, float)) and -5.0 <= c.log_std_init <= 5.0):
            raise ConfigError(f"ppo.log_std_init={c.log_std_init!r} is not valid: it must be a number in [-5, 5] "
                              "(the natural log of the initial action std).")
        share(c.behind_share, "ppo.behind_share", " (of training targets drawn behind the start)")
        if c.obs_norm not in OBS_NORMS:
            raise ConfigError(f"ppo.obs_norm={c.obs_norm!r} is not valid; accepted: {', '.join(OBS_NORMS)}.")
        if not 0 <= c.lr_min <= c.lr_max or (c.lr_schedule == "kl" and c.lr_min == 0):
            raise ConfigError(f"ppo.lr_min={c.lr_min} and ppo.lr_max={c.lr_max} are not valid: they need "
                              "0 <= lr_min <= lr_max (0 < lr_min with lr_schedule=kl).")
        if not c.desired_kl > 0:
            raise ConfigError(f"ppo.desired_kl={c.desired_kl!r} is not valid: it must be positive.")
        if c.mirror and c.obs_norm_update != "rollout":
            raise ConfigError(f"ppo.mirror=true needs ppo.obs_norm_update=rollout (got {c.obs_norm_update}); with "
                              "obs_norm_update=step set ppo.mirror=false.")
        if c.loss_critic_type not in CRITIC_LOSSES:
            raise ConfigError(f"ppo.loss_critic_type={c.loss_critic_type!r} is not valid; accepted: "
                              f"{', '.join(CRITIC_LOSSES)}.")
        return c


def check_settings(c, whole: tuple[str, ...], positive: tuple[str, ...], nonnegative: tuple[str, ...],
                   schedules: tuple[str, ...], where: str = "") -> None:
    """The checks both recipes' settings share (PPOConfig, spikingsoft.sb3.trainer.SB3Config): each refusal one sentence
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
        self.run_dir = make_folder(run_dir, parents=True)
        self.stopped_by: int | None = None
        """The signal that stopped the last train() call before total_frames (SIGTERM, SIGINT), else None."""
        self.ppo = PPOConfig.from_dict(cfg.get("ppo", {}), checkpoint=resume is not None)
        # the checkpoint keeps every setting, so a resume or an evaluation rebuilds this recipe whatever the defaults
        # of the day
        self.cfg = {**cfg, "ppo": {k: list(v) if isinstance(v, tuple) else v
                                   for k, v in dataclasses.asdict(self.ppo).items()}}
        seed = whole_number(cfg.get("seed", 0), "seed")
        self._check_memory(cfg)
        torch.manual_seed(seed)
        self.task = build_task(cfg, time_limit=self.ppo.time_limit, end_at_touch=self.ppo.end_at_touch,
                               stagger_start=self.ppo.stagger_start, behind_share=self.ppo.behind_share)
        self.env = TransformedEnv(SnakeEnv(self.task), RewardSum())
        self.env.set_seed(seed)
        lo, hi = self.task.controller.action_bounds
        self.actor, self.critic, self.norm = make_actor_critic(
            self.task.obs_dim, self.task.action_dim, lo, hi, list(self.ppo.hidden), self.task.dtype, self.task.device,
            obs_norm=self.ppo.obs_norm, distribution=self.ppo.distribution, init=self.ppo.init,
            log_std_init=self.ppo.log_std_init, mirror=self._mirror(),
        )
        if self.ppo.obs_norm_update == "step":  # collect, GAE and train on the observations normalised at each step
            self.env.append_transform(StepObsNorm(self.norm))
            self.policy, self.value = prenormalised(self.actor, self.critic)
            self.loss_keys = (NORM_KEY, *LOSS_KEYS[1:])
        else:  # the normaliser inside the policy, frozen between updates
            self.policy, self.value = self.actor, self.critic
            self.loss_keys = LOSS_KEYS
        """loss_keys: what the loss reads from a minibatch, in the order `sgd_step` takes it."""
        self.loss = ClipPPOLoss(
            self.policy, self.value, clip_epsilon=self.ppo.clip_epsilon, entropy_bonus=self.ppo.entropy_coeff > 0,
            entropy_coeff=self.ppo.entropy_coeff, critic_coeff=self.ppo.critic_coeff,
            loss_critic_type=self.ppo.loss_critic_type, normalize_advantage=self.ppo.normalize_advantage,
            functional=False,  # the modules' own parameters: the same gradients, without rebuilding parameter
        )  # TensorDicts on every call (a compiled minibatch step took 1.8x as long with them)
        self.gae = GAE(gamma=self.ppo.gamma, lmbda=self.ppo.lmbda, value_network=self.value, average_gae=False)
        self.flat = flatten_parameters(list(self.loss.parameters()))
        self.optim = torch.optim.Adam([self.flat], lr=self.ppo.lr, eps=self.ppo.adam_eps, fused=True)
        self.reward_norm = (ReturnNorm(self.task.num_envs, self.ppo.gamma, clip=self.ppo.clip_reward).to(self.task.device)
                            if self.ppo.reward_norm == "return" else None)
        ent = ("loss_entropy", "entropy") if self.ppo.entropy_coeff > 0 else ()
        self.logged_keys = ("loss_objective", "loss_critic", *ent, "clip_fraction", "kl_approx")
        """What `minibatch_loss` returns in its second output, in order (kl_approx last)."""
        self.minibatch_loss = MinibatchLoss(self.loss, self.logged_keys)
        step = CompiledStep if self.ppo.compile else EagerStep
        self.sgd_step = step(self.minibatch_loss, self.flat, self.optim, self.ppo.max_grad_norm, self.loss_keys)
        """One gradient step on a minibatch given as tensors in `loss_keys` order -> the logged loss outputs."""
        self.guard = UpdateGuard(self.flat, self.optim)
        """The parameter and Adam state from before each update, put back when the update turns non-finite."""
        self.iteration, self.frames = 0, 0
        if resume is not None:
            self._restore(resume)
        self.frames_per_batch = self.task.num_envs * self.ppo.steps_per_env

    def _mirror(self) -> tuple[list[float], list[float]] | None:
        """The task's mirror signs for ppo.mirror (None when off, or for a task without the symmetry: logged)."""
        signs = mirror_signs(self.task, self.ppo.mirror)
        if self.ppo.mirror and signs is None:
            log.info("ppo.mirror: the %s controller has no mirror symmetry; its actor and critic are plain MLPs",
                     self.task.controller.name)
        return signs

    def _check_memory(self, cfg: dict) -> None:
        """Refuse a rollout that cannot fit in memory, before anything is allocated."""
        snake = snake_config(cfg)
        envs = whole_number(cfg.get("num_envs", 16), "num_envs", 1)
        frames = envs * self.ppo.steps_per_env
        # one frame as the collector stores it (observation, readouts, their next-step copies, action and its
        # distribution), the flat copy the update shuffles (and its shuffled copy) and the GAE temporaries: float32
        # words, rounded up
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
            **({"reward_norm": self.reward_norm.state_dict()} if self.reward_norm is not None else {}),
            "rng": {"torch": torch.get_rng_state(), "task": self.task.generator.get_state()},
        }

    def checkpoint_bytes(self) -> int:
        """The size of one checkpoint of this run, bytes (serialised in memory; before the first update, with room
        for Adam's two moments, which it does not hold yet)."""
        import io

        buf = io.BytesIO()
        torch.save(self.state(), buf)
        moments = 0 if self.optim.state else 2 * self.flat.numel() * self.flat.element_size()
        return buf.tell() + moments

    def save(self) -> Path:
        return ckpt_io.save_atomic(self._finite_state(), self.run_dir / ckpt_io.FILENAME)

    def _finite_state(self) -> dict:
        """`state()`, refused (TrainingDiverged) when the parameters or normaliser statistics are not finite: a
        diverged state never overwrites a checkpoint."""
        bad = nonfinite_names({"parameters": self.flat.detach(),
                               **{f"normaliser {k}": v for k, v in self.norm.state_dict().items()
                                  if torch.is_tensor(v) and v.is_floating_point()}})
        if bad:
            raise diverged(self.run_dir, self.iteration, self.frames, f"the {', '.join(bad)}", self.ppo.lr)
        return self.state()

    def _snapshot(self, frames_before: int) -> None:
        """Keep snapshots/checkpoint_<frames>.pt for each ppo.snapshots mark this iteration passed."""
        for mark in self.ppo.snapshots:
            if frames_before < mark <= self.frames:
                folder = make_folder(self.run_dir / "snapshots")
                ckpt_io.save_atomic(self._finite_state(), folder / f"checkpoint_{self.frames}.pt")

    def _restore(self, ck: dict) -> None:
        self.actor.load_state_dict(ck["actor"])
        self.critic.load_state_dict(ck["critic"])
        self.optim.load_state_dict(flat_adam_state(ck["optimizer"]))
        if float(ck["config"]["ppo"].get("lr", self.ppo.lr)) != self.ppo.lr:  # resume=RUN ppo.lr=...: from now on
            self._set_lr(self.ppo.lr)
        if self.reward_norm is not None:
            self.reward_norm.load_state_dict(ck["reward_norm"])
            self.reward_norm.returns.zero_()  # the snakes restart fresh episodes
        torch.set_rng_state(ck["rng"]["torch"])
        self.task.generator.set_state(ck["rng"]["task"])
        self.iteration, self.frames = int(ck["iteration"]), int(ck["frames"])

    # --- training ----------------------------------------------------------------------------------------------
    def train(self, progress: bool = True, on_iteration=None, stop_at: int | None = None) -> dict:
        """Train until total_frames (or the first iteration at or past `stop_at` frames, the learning-rate schedule
        still counting to total_frames, so that a resume continues the same run), or until a stop signal ends the
        iteration in progress (`stopped_by`; see `stop.StopRequest`), with a checkpoint either way; returns the last
        iteration's metrics."""
        end = self.ppo.total_frames if stop_at is None else min(stop_at, self.ppo.total_frames)
        remaining = end - self.frames
        if remaining <= 0:
            log.info("nothing to do: %d frames already trained", self.frames)
            return {}
        threads = torch.get_num_threads()
        if self.task.kernel == "fused":  # the physics on the run's threads, torch's small ops on update_threads
            self.task.loop_threads = threads  # (the torch kernel's physics is torch's own ops: it keeps them all)
            torch.set_num_threads(min(threads, self.ppo.update_threads))
        try:
            return self._train(progress, on_iteration, remaining)
        finally:
            torch.set_num_threads(threads)
            self.task.loop_threads = None

    def _train(self, progress: bool, on_iteration, remaining: int) -> dict:
        from .logs import RunLogger

        logger = RunLogger(self.run_dir, first_iteration=self.iteration)
        collector = Collector(self.env, self.policy, frames_per_batch=self.frames_per_batch,
                              total_frames=-(-remaining // self.frames_per_batch) * self.frames_per_batch,
                              auto_register_policy_transforms=False)
        bar = _progress(self.ppo.total_frames, self.frames, progress)
        try:
            with StopRequest() as stop:
                metrics = self._iterate(collector, logger, bar, on_iteration, stop)
            self.stopped_by = stop.signum
            self.save()
        finally:  # a failed write (files.WriteError) ends the run here too
            collector.shutdown()
            bar.close()
            logger.close()
        return metrics

    def _iterate(self, collector, logger, bar, on_iteration, stop: StopRequest) -> dict:
        """Collect and update until the collector's frames are done or a stop is requested; the last metrics."""
        metrics: dict = {}
        t_collect = time.perf_counter()
        for data in collector:
            collect_s = time.perf_counter() - t_collect
            t0 = time.perf_counter()
            metrics = self._update(data)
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
            if stop.requested:
                break
            collector.update_policy_weights_()
            t_collect = time.perf_counter()
        return metrics

    def _update(self, data: TensorDict) -> dict:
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
        bad = nonfinite_names({"rewards": nxt["reward"], "observations": data["observation"]})
        if bad:  # before the normalisers learn from them
            self._diverged(data, f"the rollout's {' and '.join(bad)}")
        if self.reward_norm is not None:  # data is (num_envs, steps_per_env): time along dim 1
            scaled = self.reward_norm(nxt["reward"].squeeze(-1), done,
                                      per_step=self.ppo.reward_norm_update == "step").unsqueeze(-1)
            stats["reward_scale"] = 1.0 / self.reward_norm.scale
        else:
            scaled = nxt["reward"] * self.ppo.reward_scale
        train.set(("next", "reward"), scaled)
        with torch.no_grad():
            self.gae(train)
        flat = train.select(*self.loss_keys).reshape(-1)  # only what the loss reads: shuffling stays cheap
        columns = tuple(flat.get(k) for k in self.loss_keys)
        mb_size = min(self.ppo.minibatch_size, flat.numel())
        if self.ppo.lr_schedule == "linear":  # SB3's progress_remaining, counted after this rollout
            frames = self.frames + data.numel()
            self._set_lr(max(self.ppo.lr_min, self.ppo.lr * (1.0 - frames / self.ppo.total_frames)))
        logged: list[torch.Tensor] = []
        self.guard.snapshot()
        n_mb = flat.numel() // mb_size
        per_call = 1 if self.ppo.lr_schedule == "kl" else STEPS_PER_CALL  # kl: the lr adapts after every step
        for _ in range(self.ppo.epochs):  # each epoch: every frame once, in a new random order (the last
            order = torch.randperm(flat.numel(), device=flat.device)  # partial minibatch dropped)
            shuffled = tuple(c[order[:n_mb * mb_size]] for c in columns)
            for i in range(0, n_mb, per_call):  # minibatches i .. i+k-1, one after the other, in one call
                k = min(per_call, n_mb - i)
                parts = self.sgd_step.steps(*(c[i * mb_size:(i + k) * mb_size].unflatten(0, (k, mb_size))
                                              for c in shuffled))
                logged.append(parts)
                if self.ppo.lr_schedule == "kl":
                    self._adapt_lr(parts[-1, -1].item())
        losses = torch.cat(logged)
        what = self.guard.check(losses, self.logged_keys)
        if what is not None:  # the parameters and Adam's state are back as they were before this update
            self._diverged(data, what)
        if self.ppo.obs_norm_update == "rollout":
            self.norm.update(data["observation"])
        means = losses.mean(0).tolist()
        stats.update(zip(self.logged_keys, means))
        if self.ppo.distribution == "gaussian":
            stats["std"] = self.actor.module[0].module[-1].state_independent_scale.exp().mean().item()
        stats["lr"] = self.optim.param_groups[0]["lr"]
        return stats

    def _diverged(self, data: TensorDict, what: str) -> None:
        """End the run: `what` became non-finite in the iteration collected as `data` (not counted, not saved)."""
        raise diverged(self.run_dir, self.iteration + 1, self.frames + data.numel(), what,
                       self.optim.param_groups[0]["lr"] if self.ppo.lr_schedule == "kl" else self.ppo.lr)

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


def flat_adam_state(state: dict) -> dict:
    """An Adam state_dict over the flat parameter (flat_params): as saved, or, from a checkpoint written when Adam
    held one tensor per layer (in the same order), those tensors' moments concatenated."""
    group = state["param_groups"][0]
    if len(state["param_groups"]) == 1 and len(group["params"]) == 1:
        return state
    ids = [i for g in state["param_groups"] for i in g["params"]]
    per = [state["state"][i] for i in ids]
    merged = {"step": per[0]["step"].clone()}
    for k in ("exp_avg", "exp_avg_sq"):
        merged[k] = torch.cat([m[k].reshape(-1) for m in per])
    return {"state": {0: merged}, "param_groups": [{**group, "params": [0]}]}


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="frames", disable=not enabled, dynamic_ncols=True,
                smoothing=0.1)
