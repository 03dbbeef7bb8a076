"""PPO on the batched snake env with TorchRL's Collector, GAE and ClipPPOLoss: `python train.py`.

One iteration: collect num_envs x steps_per_env frames with the stochastic policy, scale the rewards (by the
running std of the discounted return, or by a fixed factor), compute GAE, run `epochs` passes of minibatch
updates, update the observation normaliser, log, and checkpoint every `checkpoint_every` iterations and at the
end. Resuming restores networks, optimiser, normalisers, RNG states and counters; the envs restart fresh episodes.

The default recipe (conf/ppo/torchrl.yaml) is PPO as Stable-Baselines3 runs it, in TorchRL: a state-independent
Gaussian with orthogonal initialisation, observations by running mean/std clipped at 10, rewards by the running std
of the discounted return, MSE value loss, Adam eps 1e-5, no entropy bonus, lr 3e-4 annealed linearly to 0, 50 s
episodes, 8192 frames per update in minibatches of 64 for 10 epochs. `ppo.compile` compiles the gradient steps
(loss, gradient, clip and Adam: `sgd_step.StackedStep`), two consecutive minibatches per compiled call (timings in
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
from .reward_norm import ReturnNorm
from .saved_runs import saved_recipe
from .blocks import StackedNets, StackedPolicy
from .run_rng import RunRNG
from .sgd_step import STEPS_PER_CALL, MinibatchLoss, StackedStep, stack_runs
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
    cores a second one only added synchronisation (collection 2.84 s per 8192 frames against 2.75 s on one). A batch
    of several runs computes its advantages and makes its stacked gradient steps on all the run's `threads` (five
    runs: 2.8 s per update on two against 3.6 s on one, 2-core AMD EPYC)."""
    compile: bool = False
    """torch.compile the gradient steps: loss, gradient, clip and Adam of two consecutive minibatches of every run in
    one graph (`sgd_step.StackedStep`), and the collector's policy: every run's actor and its Gaussian draw in one
    graph (`blocks.StackedPolicy`); about 30 s of compiling at the start; conf/ppo/torchrl.yaml sets it."""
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


BATCH_MAY_DIFFER = ("seed", "ppo.lr")
"""What the runs of one batch may differ in (`Trainer` with several configs): everything else is shared."""


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        out.update(_flatten(v, key + ".") if isinstance(v, dict) else {key: v})
    return out


def check_batch(cfgs: list[dict], run_dirs: list[Path]) -> None:
    """Refuse, in one sentence, runs that cannot train as one batch: configs that differ in more than
    BATCH_MAY_DIFFER, two runs into one folder, a recipe that has no batched form."""
    first = _flatten(cfgs[0])
    for c in cfgs[1:]:
        other = _flatten(c)
        diff = sorted(k for k in set(first) | set(other) if k not in BATCH_MAY_DIFFER and first.get(k) != other.get(k))
        if diff:
            k = diff[0]
            raise ConfigError(f"runs of one batch differ only in {' and '.join(BATCH_MAY_DIFFER)}, but {k} is "
                              f"{first.get(k)!r} in one and {other.get(k)!r} in another; train them as separate "
                              "batches.")
    if len({Path(d).resolve() for d in run_dirs}) < len(run_dirs):
        raise ConfigError("two runs of one batch would write into one run folder; give each run its own folder.")
    if len(cfgs) > 1 and cfgs[0].get("ppo", {}).get("obs_norm_update", "rollout") == "step":
        raise ConfigError("ppo.obs_norm_update=step normalises observations in the env, one normaliser for every "
                          "snake, so its runs cannot share an env; train them one by one.")


@dataclass(eq=False)
class Run:
    """One training run of a batch: what it owns alone. Its parameters are row k of the batch's stacked parameters
    (`sgd_step.stack_runs`); its snakes are block k of the batch's env (`TargetReaching.seed_blocks`)."""

    cfg: dict
    """The run's whole resolved config (as its checkpoint keeps it)."""
    ppo: PPOConfig
    run_dir: Path
    seed: int
    rng: RunRNG
    """The run's own torch RNG: initial networks, action noise, minibatch order."""
    actor: torch.nn.Module
    critic: torch.nn.Module
    norm: torch.nn.Module
    """The observation normaliser (its statistics are in both actor and critic)."""
    policy: torch.nn.Module
    value: torch.nn.Module
    loss: ClipPPOLoss
    minibatch_loss: MinibatchLoss
    gae: GAE
    """TorchRL's GAE with the run's value network."""
    advantage: GAE
    """The same GAE on state values given in the rollout (the batch's critics as one call: Trainer.values)."""
    reward_norm: ReturnNorm | None
    flat: torch.nn.Parameter | None = None
    """(P,) the run's actor and critic parameters, a view of its row of the stacked parameters."""
    optim: torch.optim.Adam | None = None
    guard: UpdateGuard | None = None


class Trainer:
    """Builds everything from resolved config dicts and trains K runs into their run folders as one batch.

    `cfg`, `run_dir`, `resume`: one run's (a dict, a folder, a loaded checkpoint or None), or lists of K: runs of one
    configuration that differ only in BATCH_MAY_DIFFER (their seeds, their learning rates). The K runs share one env
    of K x num_envs snakes (one fused physics call per env step), the collector and the stacked gradient step
    (sgd_step.StackedStep); each has its own networks, normalisers, Adam, learning-rate schedule, targets, action
    noise and minibatch order, and writes an ordinary run folder. A single run is K = 1 of the same code.

    For a single run, `actor`, `critic`, `norm`, `loss`, `gae`, `flat`, `optim`, `reward_norm`, `cfg`, `run_dir`
    and `ppo` are its own (run 0's in a batch: see `runs`)."""

    def __init__(self, cfg: dict | list[dict], run_dir: str | Path | list, resume: dict | list | None = None):
        cfgs = list(cfg) if isinstance(cfg, (list, tuple)) else [cfg]
        dirs = list(run_dir) if isinstance(run_dir, (list, tuple)) else [run_dir]
        resumes = list(resume) if isinstance(resume, (list, tuple)) else [resume] * len(cfgs)
        if not (len(cfgs) == len(dirs) == len(resumes) >= 1):
            raise ValueError("Trainer needs one run folder (and one checkpoint or None) per config")
        check_batch(cfgs, dirs)
        self.K = len(cfgs)
        """Runs trained together."""
        self.run_dirs = [make_folder(d, parents=True) for d in dirs]
        self.stopped_by: int | None = None
        """The signal that stopped the last train() call before total_frames (SIGTERM, SIGINT), else None."""
        ppos = [PPOConfig.from_dict(c.get("ppo", {}), checkpoint=r is not None) for c, r in zip(cfgs, resumes)]
        # each checkpoint keeps every setting, so a resume or an evaluation rebuilds its recipe whatever the defaults
        # of the day
        cfgs = [{**c, "ppo": {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(p).items()}}
                for c, p in zip(cfgs, ppos)]
        seeds = [whole_number(c.get("seed", 0), "seed") for c in cfgs]
        self.ppo = ppos[0]
        """The settings the runs share (each run's own, with its learning rate: runs[k].ppo)."""
        envs = whole_number(cfgs[0].get("num_envs", 16), "num_envs", 1)
        self._check_memory(cfgs[0], self.K)
        torch.manual_seed(seeds[0])  # nothing should draw from the global RNG outside a run's own (run_rng)
        p = self.ppo
        self.task = build_task({**cfgs[0], "num_envs": self.K * envs}, time_limit=p.time_limit,
                               end_at_touch=p.end_at_touch, stagger_start=p.stagger_start,
                               behind_share=p.behind_share)
        self.task.seed_blocks(seeds)
        self.env = TransformedEnv(SnakeEnv(self.task), RewardSum())
        self.num_envs = envs
        """Snakes per run."""
        ent = ("loss_entropy", "entropy") if p.entropy_coeff > 0 else ()
        self.logged_keys = ("loss_objective", "loss_critic", *ent, "clip_fraction", "kl_approx")
        """What `minibatch_loss` returns in its second output, in order (kl_approx last)."""
        self.loss_keys = (NORM_KEY, *LOSS_KEYS[1:]) if p.obs_norm_update == "step" else LOSS_KEYS
        """What the loss reads from a minibatch, in the order `sgd_step` takes it."""
        self.runs = [self._make_run(c, pp, d, s) for c, pp, d, s in zip(cfgs, ppos, self.run_dirs, seeds)]
        if p.obs_norm_update == "step":  # collect, GAE and train on the observations normalised at each step
            self.env.append_transform(StepObsNorm(self.runs[0].norm))
        self.theta, flats = stack_runs([r.minibatch_loss for r in self.runs])
        """(K, P): every run's parameters, row k run k's."""
        for r, flat in zip(self.runs, flats):
            r.flat = flat
            r.optim = torch.optim.Adam([flat], lr=r.ppo.lr, eps=p.adam_eps, fused=True)
            r.guard = UpdateGuard(flat, r.optim)
        self.sgd_step = StackedStep([r.minibatch_loss for r in self.runs], self.theta, flats,
                                    [r.optim for r in self.runs], p.max_grad_norm, self.loss_keys, compile=p.compile)
        """One gradient step of every run on its own minibatch, (K, batch, ...) tensors in `loss_keys` order -> the
        logged loss outputs (K, n)."""
        self.policy = StackedPolicy([r.policy for r in self.runs], [r.rng for r in self.runs], compile=p.compile,
                                    watch=(self.theta,))
        """The collector's policy: run k's actor on block k of the snakes, with run k's noise; its parameters are
        stacked again after every write into theta (a gradient step, the update guard's restore)."""
        self.values = (StackedNets([r.critic.module for r in self.runs], compile=p.compile, watch=(self.theta,))
                       if p.obs_norm_update == "rollout" else None)
        """The K critics as one call, for GAE (None where the value network is not the critic itself: step-normalised
        observations)."""
        self.iteration, self.frames = 0, 0
        """Iterations and frames of each run (the runs of a batch advance together)."""
        if resumes[0] is not None:
            self._restore(resumes)
        self.frames_per_batch = envs * p.steps_per_env
        """Frames one iteration adds to each run (the collector gathers K times as many)."""

    def _make_run(self, cfg: dict, ppo: PPOConfig, run_dir: Path, seed: int) -> Run:
        """A run's networks (drawn from its own RNG), loss, GAE and reward normaliser."""
        rng = RunRNG(seed, self.task.device)
        lo, hi = self.task.controller.action_bounds
        with rng:
            actor, critic, norm = make_actor_critic(
                self.task.obs_dim, self.task.action_dim, lo, hi, list(ppo.hidden), self.task.dtype, self.task.device,
                obs_norm=ppo.obs_norm, distribution=ppo.distribution, init=ppo.init, log_std_init=ppo.log_std_init,
                mirror=self._mirror(ppo))
        policy, value = prenormalised(actor, critic) if ppo.obs_norm_update == "step" else (actor, critic)
        loss = ClipPPOLoss(
            policy, value, clip_epsilon=ppo.clip_epsilon, entropy_bonus=ppo.entropy_coeff > 0,
            entropy_coeff=ppo.entropy_coeff, critic_coeff=ppo.critic_coeff, loss_critic_type=ppo.loss_critic_type,
            normalize_advantage=ppo.normalize_advantage, reduction="none",  # averaged in MinibatchLoss (vmap)
            functional=False,  # the modules' own parameters: the same gradients, without rebuilding parameter
        )  # TensorDicts on every call (a compiled minibatch step took 1.8x as long with them)
        gae = GAE(gamma=ppo.gamma, lmbda=ppo.lmbda, value_network=value, average_gae=False)
        advantage = GAE(gamma=ppo.gamma, lmbda=ppo.lmbda, value_network=None, average_gae=False)
        reward_norm = (ReturnNorm(self.num_envs, ppo.gamma, clip=ppo.clip_reward).to(self.task.device)
                       if ppo.reward_norm == "return" else None)
        return Run(cfg=cfg, ppo=ppo, run_dir=run_dir, seed=seed, rng=rng, actor=actor, critic=critic, norm=norm,
                   policy=policy, value=value, loss=loss, minibatch_loss=MinibatchLoss(loss, self.logged_keys),
                   gae=gae, advantage=advantage, reward_norm=reward_norm)

    # a single run's pieces (run 0's in a batch)
    actor = property(lambda self: self.runs[0].actor)
    critic = property(lambda self: self.runs[0].critic)
    norm = property(lambda self: self.runs[0].norm)
    loss = property(lambda self: self.runs[0].loss)
    minibatch_loss = property(lambda self: self.runs[0].minibatch_loss)
    gae = property(lambda self: self.runs[0].gae)
    flat = property(lambda self: self.runs[0].flat)
    optim = property(lambda self: self.runs[0].optim)
    reward_norm = property(lambda self: self.runs[0].reward_norm)
    cfg = property(lambda self: self.runs[0].cfg)
    run_dir = property(lambda self: self.runs[0].run_dir)

    def _mirror(self, ppo: PPOConfig) -> tuple[list[float], list[float]] | None:
        """The task's mirror signs for ppo.mirror (None when off, or for a task without the symmetry: logged)."""
        signs = mirror_signs(self.task, ppo.mirror)
        if ppo.mirror and signs is None:
            log.info("ppo.mirror: the %s controller has no mirror symmetry; its actor and critic are plain MLPs",
                     self.task.controller.name)
        return signs

    def _check_memory(self, cfg: dict, runs: int = 1) -> None:
        """Refuse a rollout that cannot fit in memory, before anything is allocated."""
        snake = snake_config(cfg)
        envs = runs * whole_number(cfg.get("num_envs", 16), "num_envs", 1)
        frames = envs * self.ppo.steps_per_env
        # one frame as the collector stores it (observation, readouts, their next-step copies, action and its
        # distribution), the flat copy the update shuffles (and its shuffled copy) and the GAE temporaries: float32
        # words, rounded up
        words = 4 * (2 * (snake.n_elements + 1) + 3 * (snake.n_elements + 1) + 8 * snake.segments + 16)
        what = f"{runs} runs of " if runs > 1 else ""
        check_memory(frames * words * 4 * 2, f"{what}num_envs={envs // runs} with ppo.steps_per_env="
                     f"{self.ppo.steps_per_env} ({frames} frames per rollout)", "use fewer envs or a shorter rollout")

    # --- checkpoints ---------------------------------------------------------------------------------------------
    def state(self, k: int = 0) -> dict:
        """Run k's checkpoint: its own networks, Adam state, reward normaliser and RNG states (copies: a run's
        tensors are views of the batch's stacked ones)."""
        r = self.runs[k]
        return {
            "format": 1,
            "identity": {**ckpt_io.identity(r.cfg), "obs_dim": self.task.obs_dim,
                         "action_dim": self.task.action_dim},
            "config": r.cfg,
            "iteration": self.iteration,
            "frames": self.frames,
            "actor": _copies(r.actor.state_dict()),
            "critic": _copies(r.critic.state_dict()),
            "optimizer": _copies(r.optim.state_dict()),
            **({"reward_norm": _copies(r.reward_norm.state_dict())} if r.reward_norm is not None else {}),
            "rng": {"torch": r.rng.get_state().clone(), "task": self.task.generators[k].get_state()},
        }

    def checkpoint_bytes(self) -> int:
        """The size of one run's checkpoint, bytes (serialised in memory; before the first update, with room for
        Adam's two moments, which it does not hold yet)."""
        import io

        buf = io.BytesIO()
        torch.save(self.state(), buf)
        moments = 0 if self.optim.state else 2 * self.flat.numel() * self.flat.element_size()
        return buf.tell() + moments

    def save(self) -> list[Path]:
        """Every run's checkpoint.pt (all checked finite first: a diverged run overwrites none)."""
        states = [self._finite_state(k) for k in range(self.K)]
        return [ckpt_io.save_atomic(s, r.run_dir / ckpt_io.FILENAME) for s, r in zip(states, self.runs)]

    def _finite_state(self, k: int) -> dict:
        """`state(k)`, refused (TrainingDiverged) when run k's parameters or normaliser statistics are not finite: a
        diverged state never overwrites a checkpoint."""
        r = self.runs[k]
        bad = nonfinite_names({"parameters": r.flat.detach(),
                               **{f"normaliser {n}": v for n, v in r.norm.state_dict().items()
                                  if torch.is_tensor(v) and v.is_floating_point()}})
        if bad:
            raise diverged(r.run_dir, self.iteration, self.frames, f"the {', '.join(bad)}", r.ppo.lr)
        return self.state(k)

    def _snapshot(self, frames_before: int) -> None:
        """Keep snapshots/checkpoint_<frames>.pt in every run for each ppo.snapshots mark this iteration passed."""
        for mark in self.ppo.snapshots:
            if frames_before < mark <= self.frames:
                for k, r in enumerate(self.runs):
                    folder = make_folder(r.run_dir / "snapshots")
                    ckpt_io.save_atomic(self._finite_state(k), folder / f"checkpoint_{self.frames}.pt")

    def _restore(self, cks: list[dict]) -> None:
        at = {(int(ck["iteration"]), int(ck["frames"])) for ck in cks}
        if len(at) > 1:
            raise ConfigError(f"the runs of a batch continue together from one iteration, but their checkpoints are "
                              f"at {', '.join(f'{f} frames' for _, f in sorted(at))}; resume them one by one.")
        for k, (r, ck) in enumerate(zip(self.runs, cks)):
            r.actor.load_state_dict(ck["actor"])
            r.critic.load_state_dict(ck["critic"])
            r.optim.load_state_dict(flat_adam_state(ck["optimizer"]))
            if float(ck["config"]["ppo"].get("lr", r.ppo.lr)) != r.ppo.lr:  # resume=RUN ppo.lr=...: from now on
                _set_lr(r.optim, r.ppo.lr)
            if r.reward_norm is not None:
                r.reward_norm.load_state_dict(ck["reward_norm"])
                r.reward_norm.returns.zero_()  # the snakes restart fresh episodes
            r.rng.set_state(ck["rng"]["torch"])
            self.task.generators[k].set_state(ck["rng"]["task"])
        self.sgd_step.bind()
        self.iteration, self.frames = at.pop()

    # --- training ----------------------------------------------------------------------------------------------
    def train(self, progress: bool = True, on_iteration=None, stop_at: int | None = None):
        """Train until total_frames (or the first iteration at or past `stop_at` frames, the learning-rate schedule
        still counting to total_frames, so that a resume continues the same run), or until a stop signal ends the
        iteration in progress (`stopped_by`; see `stop.StopRequest`), with a checkpoint of every run either way.
        Returns the last iteration's metrics: a single run's dict, or a batch's list of one dict per run (what
        `on_iteration(trainer, metrics)` is given after each iteration too)."""
        end = self.ppo.total_frames if stop_at is None else min(stop_at, self.ppo.total_frames)
        remaining = end - self.frames
        if remaining <= 0:
            log.info("nothing to do: %d frames already trained", self.frames)
            return {} if self.K == 1 else [{} for _ in self.runs]
        threads = torch.get_num_threads()
        self._sgd_threads = threads if self.K > 1 else min(threads, self.ppo.update_threads)
        if self.task.kernel == "fused":  # the physics on the run's threads, torch's small ops on update_threads
            self.task.loop_threads = threads  # (the torch kernel's physics is torch's own ops: it keeps them all)
            torch.set_num_threads(min(threads, self.ppo.update_threads))
        try:
            return self._train(progress, on_iteration, remaining)
        finally:
            torch.set_num_threads(threads)
            self.task.loop_threads = None

    def _train(self, progress: bool, on_iteration, remaining: int):
        from .logs import RunLogger

        loggers = [RunLogger(r.run_dir, first_iteration=self.iteration) for r in self.runs]
        per_iteration = self.K * self.frames_per_batch
        collector = Collector(self.env, self.policy, frames_per_batch=per_iteration,
                              total_frames=-(-remaining // self.frames_per_batch) * per_iteration,
                              auto_register_policy_transforms=False)
        bar = _progress(self.ppo.total_frames, self.frames, progress)
        try:
            with StopRequest() as stop:
                metrics = self._iterate(collector, loggers, bar, on_iteration, stop)
            self.stopped_by = stop.signum
            self.save()
        finally:  # a failed write (files.WriteError) ends the run here too
            collector.shutdown()
            bar.close()
            for logger in loggers:
                logger.close()
        return metrics[0] if self.K == 1 else metrics

    def _iterate(self, collector, loggers, bar, on_iteration, stop: StopRequest) -> list[dict]:
        """Collect and update until the collector's frames are done or a stop is requested; the last metrics."""
        metrics: list[dict] = [{} for _ in self.runs]
        t_collect = time.perf_counter()
        for data in collector:
            collect_s = time.perf_counter() - t_collect
            t0 = time.perf_counter()
            metrics = self._update(data)
            update_s = time.perf_counter() - t0
            self.iteration += 1
            self.frames += self.frames_per_batch
            for m, logger in zip(metrics, loggers):
                m.update(frames=self.frames, fps=self.frames_per_batch / (collect_s + update_s), collect_s=collect_s,
                         update_s=update_s)
                logger.log(self.iteration, m)
            if self.iteration % self.ppo.checkpoint_every == 0 or self.frames >= self.ppo.total_frames:
                self.save()
            self._snapshot(self.frames - self.frames_per_batch)
            bar.update(self.frames_per_batch)
            mean = lambda key: sum(m[key] for m in metrics) / len(metrics)
            bar.set_postfix(reward=f"{mean('episode_reward'):.0f}", success=f"{mean('success_rate'):.0%}",
                            destroyed=f"{mean('destruction_rate'):.0%}",
                            fps=f"{self.K * metrics[0]['fps']:.0f}")
            if on_iteration is not None:
                on_iteration(self, metrics[0] if self.K == 1 else metrics)
            if stop.requested:
                break
            collector.update_policy_weights_()
            t_collect = time.perf_counter()
        return metrics

    def _update(self, data: TensorDict) -> list[dict]:
        """One PPO update of every run on its block of the rollout `data` (K·num_envs, steps_per_env); each run's
        metrics."""
        n, K = self.num_envs, self.K
        blocks = [data[k * n:(k + 1) * n] for k in range(K)] if K > 1 else [data]
        stats = [_rollout_stats(b) for b in blocks]
        nxt = data["next"]
        bad = nonfinite_names({"rewards": nxt["reward"], "observations": data["observation"]})
        if bad:  # before the normalisers learn from them
            k = next(k for k, b in enumerate(blocks) if nonfinite_names({"r": b["next", "reward"],
                                                                        "o": b["observation"]}))
            self._diverged(k, f"the rollout's {' and '.join(bad)}")
        frames = self.frames + self.frames_per_batch
        small_ops = torch.get_num_threads()
        torch.set_num_threads(getattr(self, "_sgd_threads", small_ops))  # a batch's GAE and gradient steps share
        try:                                                                # the cores
            columns = self._columns(data, blocks, stats, frames)
            logged: list[torch.Tensor] = []
            self._epochs(columns, logged)
        finally:
            torch.set_num_threads(small_ops)
        losses = torch.cat(logged, 1)  # (K, gradient steps, logged outputs)
        return self._after_update(blocks, stats, losses)

    def _columns(self, data: TensorDict, blocks: list[TensorDict], stats: list[dict],
                 frames: int) -> tuple[torch.Tensor, ...]:
        """Each run's rewards scaled and its advantages and value targets (GAE) on its block of the rollout, its
        learning rate set for the update that ends at `frames`, and its guard's snapshot taken; what the loss reads,
        in `loss_keys` order, each (K, frames, ...)."""
        values = self._state_values(data) if self.values is not None else None
        columns = []
        for k, (r, b, st) in enumerate(zip(self.runs, blocks, stats)):
            train = b.exclude("episode_reward", ("next", "episode_reward"))
            reward, done = b["next", "reward"], b["next", "done"].squeeze(-1)
            if r.reward_norm is not None:  # a block is (num_envs, steps_per_env): time along dim 1
                scaled = r.reward_norm(reward.squeeze(-1), done,
                                       per_step=r.ppo.reward_norm_update == "step").unsqueeze(-1)
                st["reward_scale"] = 1.0 / r.reward_norm.scale
            else:
                scaled = reward * r.ppo.reward_scale
            train.set(("next", "reward"), scaled)
            with torch.no_grad():
                if values is None:
                    r.gae(train)
                else:
                    train.set("state_value", values[0][k])
                    train.set(("next", "state_value"), values[1][k])
                    r.advantage(train)
            flat = train.select(*self.loss_keys).reshape(-1)  # only what the loss reads: shuffling stays cheap
            columns.append(tuple(flat.get(key) for key in self.loss_keys))
            if r.ppo.lr_schedule == "linear":  # SB3's progress_remaining, counted after this rollout
                _set_lr(r.optim, max(r.ppo.lr_min, r.ppo.lr * (1.0 - frames / r.ppo.total_frames)))
            r.guard.snapshot()
        return tuple(torch.stack(c) for c in zip(*columns))

    @torch.no_grad()
    def _state_values(self, data: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        """Every run's critic on its block of the rollout `data` (K·num_envs, steps_per_env), in one call: (the state
        values, the next states' values), each (K, num_envs, steps_per_env, 1)."""
        K, n = self.K, self.num_envs
        obs, nxt = data["observation"], data["next", "observation"]
        both = torch.cat([o.unflatten(0, (K, n)).flatten(1, 2) for o in (obs, nxt)], 1)  # (K, 2·n·T, D)
        v = self.values(both).unflatten(1, (2, n, obs.shape[1]))
        return v[:, 0], v[:, 1]

    def _epochs(self, columns: tuple[torch.Tensor, ...], logged: list[torch.Tensor]) -> None:
        """`epochs` passes of every run over its own frames (columns: each (K, frames, ...)) in minibatches, in a new
        random order per run and epoch (the last partial minibatch dropped); the logged outputs appended to `logged`."""
        K = self.K
        N = columns[0].shape[1]
        mb_size = min(self.ppo.minibatch_size, N)
        n_mb = N // mb_size
        kl = self.ppo.lr_schedule == "kl"
        per_call = 1 if kl else STEPS_PER_CALL  # kl: the lr adapts after every step
        for _ in range(self.ppo.epochs):
            orders = []
            for r in self.runs:
                with r.rng:
                    orders.append(torch.randperm(N, device=columns[0].device)[:n_mb * mb_size])
            order = torch.stack(orders)
            rows = torch.arange(K, device=order.device)[:, None]
            shuffled = tuple(c[rows, order] for c in columns)
            for i in range(0, n_mb, per_call):  # minibatches i .. i+k-1, one after the other, in one call
                k = min(per_call, n_mb - i)
                parts = self.sgd_step.steps(*(c[:, i * mb_size:(i + k) * mb_size].unflatten(1, (k, mb_size))
                                              for c in shuffled))
                logged.append(parts)
                if kl:
                    for r, v in zip(self.runs, parts[:, -1, -1].tolist()):
                        self._adapt_lr(r, v)

    def _after_update(self, blocks: list[TensorDict], stats: list[dict], losses: torch.Tensor) -> list[dict]:
        """Check every run's update (`diverge.UpdateGuard`), then let its observation normaliser learn from its block
        of the rollout; each run's metrics. losses: (K, gradient steps, logged outputs)."""
        for k, r in enumerate(self.runs):
            what = r.guard.check(losses[k], self.logged_keys)
            if what is not None:  # its parameters and Adam's state are back as they were before this update
                self._diverged(k, what)
        means = losses.mean(1).tolist()
        for r, b, st, mean in zip(self.runs, blocks, stats, means):
            if r.ppo.obs_norm_update == "rollout":
                r.norm.update(b["observation"])
            st.update(zip(self.logged_keys, mean))
            if r.ppo.distribution == "gaussian":
                st["std"] = r.actor.module[0].module[-1].state_independent_scale.exp().mean().item()
            st["lr"] = r.optim.param_groups[0]["lr"]
        return stats

    def _diverged(self, k: int, what: str) -> None:
        """End the batch: `what` became non-finite in run k's update of this iteration (not counted, not saved)."""
        r = self.runs[k]
        lr = r.optim.param_groups[0]["lr"] if r.ppo.lr_schedule == "kl" else r.ppo.lr
        raise diverged(r.run_dir, self.iteration + 1, self.frames + self.frames_per_batch, what, lr)

    def _adapt_lr(self, r: Run, kl: float) -> None:
        """rsl_rl's adaptive learning rate from the approximate KL of run r's last minibatch (PPOConfig.lr_schedule)."""
        lr = r.optim.param_groups[0]["lr"]
        if kl > 2.0 * r.ppo.desired_kl:
            lr = max(r.ppo.lr_min, lr / 1.5)
        elif 0.0 < kl < 0.5 * r.ppo.desired_kl:
            lr = min(r.ppo.lr_max, lr * 1.5)
        _set_lr(r.optim, lr)

    def _set_lr(self, lr: float) -> None:
        """A single run's learning rate (run 0's)."""
        _set_lr(self.optim, lr)


def _set_lr(optim: torch.optim.Optimizer, lr: float) -> None:
    for group in optim.param_groups:
        group["lr"] = lr


def _copies(tree):
    """A state_dict with every tensor copied (a view of a stacked tensor would save the whole stack)."""
    if torch.is_tensor(tree):
        return tree.clone()
    if isinstance(tree, dict):
        return type(tree)((k, _copies(v)) for k, v in tree.items())
    if isinstance(tree, list):
        return [_copies(v) for v in tree]
    return tree


def _rollout_stats(block: TensorDict) -> dict:
    """A run's rollout metrics from its block (num_envs, steps): episodes ended, their reward, success and
    destruction rates, the mean step reward and silence."""
    nxt = block["next"]
    done = nxt["done"].squeeze(-1)
    episodes = int(done.sum())
    nan = float("nan")
    return {
        "episodes": episodes,
        "episode_reward": nxt["episode_reward"].squeeze(-1)[done].mean().item() if episodes else nan,
        "success_rate": nxt["reached"].squeeze(-1)[done].float().mean().item() if episodes else nan,
        "destruction_rate": nxt["destroyed"].squeeze(-1)[done].float().mean().item() if episodes else nan,
        "step_reward": nxt["reward"].mean().item(),
        "silence_rate": nxt["silence"].mean().item(),
    }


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
