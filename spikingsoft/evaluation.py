"""Evaluation with the paper's metrics (Section III), in batches of episodes on fixed targets.

Per episode (README, "Where the paper is vague"):
- success: the head touched the target (l < 0.25) within the time limit (50 s);
- game time: the time of the first touch, or the limit;
- total reward: the sum of the per-step rewards over the episode;
- silence rate: the fraction of (substep, segment) pairs with zero torque over the episode.

Beside them, what the policy spends (not in the paper):
- mean |torque|: the mean of |Γ_s| over the (substep, segment) pairs played, N·m;
- work: the absolute work of the segment torques over the episode, J: the sum over played substeps and segments of
  |Γ_s (ω_first − ω_last)·z| dt, ω taken at the end of each substep (`LoopState.work`); undefined (NaN) for an
  episode that ended destroyed, whose rod may spin at absurd but finite rates for a while before the destruction
  check trips (one such 3x3 episode summed 1.8e13 J), so a method's work is the mean over its episodes not destroyed;
- spikes (spiking controllers only): the (substep, segment) pairs at which the neuron fired, i.e. gave ±C_t.
A method's row gives the success rate and the mean ± std over episodes of the others; several training seeds of
one method give mean ± std across seeds (the paper's Tables I and II).
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from torch import Tensor

from .labels import run_label  # noqa: F401  (evaluate_cmd's name for it)
from .paper import EFFORT_HEADER, EFFORT_KEYS, EFFORT_RULE, effort_cells, has_effort, md_cells
from .task import TargetReaching

Policy = Callable[[Tensor], Tensor]
"""observation (B, obs_dim) -> action (B, action_dim)."""


@dataclass
class Episodes:
    """Per-episode results, numpy arrays of shape (E,)."""

    success: np.ndarray
    game_time: np.ndarray
    total_reward: np.ndarray
    silence: np.ndarray
    destroyed: np.ndarray
    target: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(E, 2)."""
    closest: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(E,) the head's closest approach to the target, m, sampled at env-step ends (the touch itself for a
    success): a failure with a small one is a near miss."""
    torque_mean: np.ndarray | None = None
    """(E,) mean |Γ_s| over the episode's played (substep, segment) pairs, N·m."""
    work: np.ndarray | None = None
    """(E,) absolute work of the segment torques over the episode, J; NaN for a destroyed episode."""
    spikes: np.ndarray | None = None
    """(E,) spike count of the episode (the (substep, segment) pairs with a spike); None for a controller that
    does not spike."""

    def metrics(self) -> dict:
        return episode_metrics(self.success, self.game_time, self.total_reward, self.silence, self.destroyed,
                               self.torque_mean, self.work, self.spikes)


def episode_metrics(success, game_time, total_reward, silence, destroyed, torque_mean=None, work=None,
                    spikes=None) -> dict:
    """The paper's metrics of a set of episodes (numpy arrays (E,)): rates in [0, 1], times in s; then the effort
    figures given (mean |Γ| N·m, work J, spikes: mean and std over episodes; the work's over the episodes with a
    finite work, i.e. not destroyed, NaN if there are none)."""
    n = len(success)
    if n == 0:
        raise ValueError("no episodes")
    out = {
        "episodes": int(n),
        "success_rate": float(np.mean(success)),
        "game_time_mean": float(np.mean(game_time)), "game_time_std": float(np.std(game_time)),
        "total_reward_mean": float(np.mean(total_reward)), "total_reward_std": float(np.std(total_reward)),
        "silence_rate": float(np.mean(silence)), "silence_rate_std": float(np.std(silence)),
        "destruction_rate": float(np.mean(destroyed)),
    }
    for key, v in (("torque", torque_mean), ("work", work), ("spikes", spikes)):
        if v is not None:
            v = np.asarray(v, dtype=float)
            v = v[np.isfinite(v)]
            out[f"{key}_mean"], out[f"{key}_std"] = ((float(np.mean(v)), float(np.std(v))) if len(v)
                                                     else (math.nan, math.nan))
    return out


def protocol_config(run_cfg: dict, time_limit: float = 50.0, env_overrides: dict | None = None,
                    device: str = "cpu", compile: bool = True, kernel: str = "auto") -> dict:
    """A trained run's config (its checkpoint's "config") as evaluate.py plays it: the evaluation's time limit (s)
    and physics (torch.compile, the inner-loop kernel: conf/evaluate.yaml's), then `env_overrides` (env settings
    given for the evaluation, e.g. a success radius), on `device`; everything else as trained."""
    env = {**run_cfg.get("env", {}), "time_limit": time_limit, "compile": compile, "kernel": kernel,
           **(env_overrides or {})}
    return {**run_cfg, "env": env, "device": device}


def evaluation_targets(n: int, seed: int, center=(4.0, 0.0), radius: float = 8.0) -> Tensor:
    """(2, n) float64 targets, uniform over the disk, from a fixed seed: every method meets the same targets."""
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(2, n, generator=g, dtype=torch.float64)
    r, th = radius * u[0].sqrt(), 2 * math.pi * u[1]
    return torch.stack((center[0] + r * torch.cos(th), center[1] + r * torch.sin(th)))


def run_episodes(task: TargetReaching, policy: Policy, targets: Tensor, record: int = 0,
                 on_record: Callable[[int, dict], None] | None = None, trace_every: int = 10,
                 progress: Callable[[int], None] | None = None, signal_every: int = 1) -> Episodes:
    """Play one episode per target (2, E), `task.num_envs` at a time; the first `record` episodes are traced and
    handed to on_record(episode_index, episode_trace) as numpy arrays."""
    E, B = targets.shape[1], task.num_envs
    keys = ("success", "game_time", "total_reward", "silence", "destroyed", "closest", "torque_mean", "work", "spikes")
    out = {k: [] for k in keys}
    m = task.snake.segments
    spiking = getattr(task.controller, "spiking", False)
    limit = task.max_steps * task.step_seconds
    for start in range(0, E, B):
        k = min(B, E - start)
        batch_targets = targets[:, start:start + k].to(task.target)
        if k < B:  # pad the last batch with copies; their results are dropped
            batch_targets = torch.cat((batch_targets, batch_targets[:, :1].expand(2, B - k)), dim=1)
        obs = task.reset(targets=batch_targets)
        rec_idx = [i for i in range(k) if start + i < record]
        trace_idx = torch.tensor(rec_idx, device=task.device) if rec_idx else None
        traces: list[dict] = []
        ret = torch.zeros(B, dtype=torch.float64, device=task.device)
        silent = torch.zeros(B, dtype=torch.float64, device=task.device)
        played_total = torch.zeros(B, dtype=torch.float64, device=task.device)
        effort = torch.zeros(B, dtype=torch.float64, device=task.device)
        work = torch.zeros(B, dtype=torch.float64, device=task.device)
        done = torch.zeros(B, dtype=torch.bool, device=task.device)
        closest = task.head_distance().double()
        while not bool(done[:k].all()):
            r = task.step(policy(obs), trace=trace_idx, trace_every=trace_every, signal_every=signal_every)
            live = ~done
            ret += torch.where(live, r.reward.double(), 0.0)
            played = torch.where(live, r.info["active_substeps"].double(), 0.0)
            silent += r.info["silence"].double() * played
            played_total += played
            effort += torch.where(live, r.info["effort"].double(), 0.0)
            work += torch.where(live, r.info["work"].double(), 0.0)
            if trace_idx is not None:
                traces.append({**r.info["trace"], "reward": r.reward[trace_idx], "live": live[trace_idx],
                               "head_distance": r.info["head_distance"][trace_idx]})
            closest = torch.where(live, torch.minimum(closest, r.info["head_distance"].double()), closest)
            done |= r.terminated | r.truncated
            obs = r.obs
        success = task.reached[:k].cpu().numpy()
        game_time = torch.where(task.reached, task.game_time, torch.full_like(task.game_time, limit))
        out["success"].append(success)
        out["game_time"].append(game_time[:k].double().cpu().numpy())
        out["total_reward"].append(ret[:k].cpu().numpy())
        out["silence"].append((silent / played_total.clamp(min=1))[:k].cpu().numpy())
        out["destroyed"].append(task.destroyed[:k].cpu().numpy())
        out["closest"].append(closest[:k].cpu().numpy())
        out["torque_mean"].append((effort / (played_total * m).clamp(min=1))[:k].cpu().numpy())
        # a destroyed rod's work is not defined: it may have spun at absurd rates before the check tripped
        out["work"].append(torch.where(task.destroyed, math.nan, work)[:k].cpu().numpy())
        # the non-silent (substep, segment) pairs: `silent` counts silent pairs / m
        out["spikes"].append((m * (played_total - silent)).round()[:k].cpu().numpy())
        if on_record is not None and traces:
            for j, env_i in enumerate(rec_idx):
                on_record(start + env_i, _episode_trace(traces, j, task, batch_targets[:, env_i], success[env_i]))
        if progress is not None:
            progress(k)
    cat = {k: np.concatenate(v) for k, v in out.items()}
    if not spiking:
        cat["spikes"] = None
    return Episodes(**cat, target=targets.T.cpu().numpy())


def _episode_trace(traces: list[dict], j: int, task: TargetReaching, target: Tensor, success: bool) -> dict:
    """One traced env's whole episode, cut at its end, as numpy arrays on substep and body timelines."""
    S, dt = task.substeps, task.snake.cfg.dt
    steps = [t for t in traces if bool(t["live"][j])]
    sub = {k: np.concatenate([t[k][:, j].cpu().numpy() for t in steps]) for k in steps[0]
           if k not in ("node_positions", "body_substep", "signal_substep", "reward", "live", "head_distance")}
    body = np.concatenate([t["node_positions"][:, j].cpu().numpy() for t in steps])
    body_t = np.concatenate([(i * S + t["body_substep"].cpu().numpy()) * dt for i, t in enumerate(steps)])
    signal_t = np.concatenate([(i * S + t["signal_substep"].cpu().numpy()) * dt for i, t in enumerate(steps)])
    n = len(steps)
    return {
        "substep_time": signal_t, "body_time": body_t, "node_positions": body,
        "step_time": (np.arange(n) + 1) * S * dt,
        "reward": np.array([float(t["reward"][j]) for t in steps]),
        "head_distance": np.array([float(t["head_distance"][j]) for t in steps]),
        "target": target.cpu().numpy(), "success": bool(success), "controller": task.controller.name,
        **sub,
    }


def random_policy(task: TargetReaching, seed: int) -> Policy:
    """Uniform random actions over the controller's bounds (the paper's 'Random action' row)."""
    lo, hi = task.controller.action_bounds
    g = torch.Generator(device=task.device).manual_seed(seed)

    def act(obs: Tensor) -> Tensor:
        u = torch.rand(obs.shape[0], task.action_dim, generator=g, device=task.device, dtype=task.dtype)
        return lo + (hi - lo) * u

    return act


def actor_policy(actor, sample: bool = False) -> Policy:
    """The trained actor's deterministic action (the Gaussian's mean, or the TanhNormal's mode for checkpoints of
    ppo=tanh_normal; the controller clips it to its box), or a sample of its action distribution."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    mode = ExplorationType.RANDOM if sample else ExplorationType.DETERMINISTIC

    def act(obs: Tensor) -> Tensor:
        with torch.no_grad(), set_exploration_type(mode):
            return actor(TensorDict({"observation": obs}, batch_size=obs.shape[:1]))["action"]

    return act


def checkpoint_policy(task: TargetReaching, ck: dict, sample: bool = False) -> Policy:
    """The policy of a loaded checkpoint for `task`: a train.py actor or an exported Stable-Baselines3 policy
    (`policy_format` "sb3", see `spikingsoft.sb3.policy`); its deterministic action (the Gaussian's mean or the
    TanhNormal's mode, SB3's clipped mean), or with `sample` draws from its action distribution (torch's global generator).
    A checkpoint whose policy holds NaN or infinite values is refused in one sentence (`checkpoint.check_finite`)."""
    from .training.checkpoint import check_finite

    check_finite(ck)
    if ck.get("policy_format", "torchrl") == "sb3":
        from .sb3 import policy as sb3_policy

        return sb3_policy.policy(sb3_policy.actor_from_state(task, ck["config"], ck["actor"]), sample)
    from .training.networks import trained_actor

    return actor_policy(trained_actor(task, ck["config"], ck["actor"]), sample)


# --- tables ----------------------------------------------------------------------------------------------------
def aggregate(runs: list[dict]) -> dict:
    """Mean ± std across runs (seeds) of each metric; runs are `Episodes.metrics()` dicts."""
    keys = ("success_rate", "game_time_mean", "total_reward_mean", "silence_rate", "destruction_rate")
    keys += tuple(k for k in EFFORT_KEYS if all(k in r for r in runs))
    out = {"seeds": len(runs)}
    for k in keys:
        vals = [r[k] for r in runs]
        out[k] = statistics.fmean(vals)
        out[k + "_seed_std"] = statistics.pstdev(vals) if len(vals) > 1 else 0.0
    return out


def table(rows: list[tuple[str, dict]], first_column: str) -> str:
    """A Markdown table in the paper's layout, then the effort columns (`effort_cells`) when a row has them.
    rows: (label, metrics) with either one run's metrics (± over episodes) or `aggregate`d metrics (± across
    seeds)."""
    effort = has_effort(m for _, m in rows)
    head = f"| {first_column} | Success Rate ↑ | Game Time (s) ↓ | Total Reward ↑ | Silence Rate ↑ |"
    lines = [head + (EFFORT_HEADER if effort else ""), "|---|---|---|---|---|" + (EFFORT_RULE if effort else "")]
    for label, m in rows:
        if "seeds" in m:
            sr = f"{m['success_rate']:.2%} ± {m['success_rate_seed_std']:.2%}"
            gt = f"{m['game_time_mean']:.2f} ± {m['game_time_mean_seed_std']:.2f}"
            tr = f"{m['total_reward_mean']:.2f} ± {m['total_reward_mean_seed_std']:.2f}"
            si = f"{m['silence_rate']:.2%} ± {m['silence_rate_seed_std']:.2%}"
        else:
            sr = f"{m['success_rate']:.2%}"
            gt = f"{m['game_time_mean']:.2f} ± {m['game_time_std']:.2f}"
            tr = f"{m['total_reward_mean']:.2f} ± {m['total_reward_std']:.2f}"
            si = f"{m['silence_rate']:.2%} ± {m['silence_rate_std']:.2%}"
        extra = md_cells(effort_cells(m)) if effort else ""
        lines.append(f"| {label} | {sr} | {gt} | {tr} | {si} |{extra}")
    return "\n".join(lines) + "\n"
