"""The paper's target-reaching task over a batch of snakes, in plain torch (shared by the TorchRL and gymnasium
environments).

| | |
|---|---|
| action | the controller's (B, action_dim), held for one env step = `substeps` physics substeps (2 Hz: 500) |
| observation | target − node position for every node in x, then in y (2·(m·n+1) values), then the controller's extra (dts: m membrane potentials; 23 values for dts 3x3) |
| reward | r1 + r2 + r3 + r4 once per env step from the head distance l at its end: r1 = 10 / 5 / 1 for l < 0.25 / 0.5 / 1; r2 = 250 if l < 0.1; r3 = −l²; r4 = −5000 on destruction |
| terminated | the head touches the target (l < 0.25, checked every substep; unless `end_at_touch` is False) or the snake is destroyed |
| truncated | the time limit (`time_limit` s) is reached |
| targets | uniform over the disk of radius 8 around (4, 0), drawn from the task's seeded generator |

A snake that touches the target or is destroyed mid-step is frozen for the rest of that step: its state is the
one at the touch (or its last sound state), and the others carry on untouched.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from .controllers import Controller
from .errors import ConfigError
from .settings import from_dict, share
from .physics import RodState, Snake, SnakeConfig, is_destroyed, substep
from .physics.compiled import maybe_compiled
from .physics.forcing import segment_power
from .physics.stepper import SimParams
from .loop_state import LoopState

log = logging.getLogger(__name__)


KERNELS = ("auto", "fused", "cuda_graph", "torch")


@dataclass(frozen=True)
class TaskConfig:
    """The target-reaching task (the Hydra `env` group)."""

    time_limit: float = 50.0
    """Episode length, s (the paper evaluates with 50 s)."""
    control_hz: float = 2.0
    """Agent decisions per second; one env step is 1 / (control_hz · dt) substeps."""
    target_center: tuple[float, float] = (4.0, 0.0)
    target_radius: float = 8.0
    """Targets are uniform over the disk of this radius around target_center."""
    behind_share: float = 0.0
    """Share of targets drawn uniformly from the part of the disk behind the start (x < 0, where a fresh snake,
    which crawls head first toward +x, must turn round), the rest uniformly from the whole disk; 0 (the paper's
    task, and evaluation's always) draws every target from the whole disk, with the same random numbers as before
    this setting existed. The whole disk's own share behind the start is about 0.195 (radius 8 around (4, 0)).
    Training sets it through ppo.behind_share."""
    success_radius: float = 0.25
    """The target's radius: success when the head is closer."""
    reward_tiers: tuple[tuple[float, float], ...] = ((0.25, 10.0), (0.5, 5.0), (1.0, 1.0))
    """(distance, r1): the first tier whose distance l is below."""
    goal_distance: float = 0.1
    goal_bonus: float = 250.0
    destruction_penalty: float = -5000.0
    end_at_touch: bool = True
    """The touch ends the episode (terminated; the snake freezes at the touch), as in evaluation. False: the
    episode goes on to the time limit (or a destruction) and rewards keep coming (r2 is earned only this way: the
    touch at l < 0.25 comes before l < 0.1); `reached` still records the first touch, game_time the end of the env
    step in which it came (0.5 s resolution instead of a substep's)."""
    stagger_start: bool = False
    """After a reset of every snake, each one's first episode starts at a random step of its time budget (uniform
    over [0, time_limit)), so that time-limit resets do not all come at once (training with end_at_touch=False);
    later episodes are whole."""
    compile: bool = True
    """torch.compile the torch inner substep (10-60 s the first time per dtype)."""
    kernel: str = "auto"
    """Inner loop: `fused` (one C++ call per env step, CPU), `cuda_graph` (the compiled substeps of a step captured
    as one CUDA graph), `torch` (`control_substep` once per substep, compiled if `compile`), or `auto` (fused on
    CPU, cuda_graph on CUDA, torch where those cannot run)."""

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise ConfigError(f"env.kernel={self.kernel!r} is not valid; accepted: {', '.join(KERNELS)}.")
        for k in ("time_limit", "control_hz", "target_radius", "success_radius"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ConfigError(f"env.{k}={v!r} is not valid: it must be a positive number.")
        share(self.behind_share, "behind_share")
        if self.behind_share > 0 and self.target_center[0] - self.target_radius >= 0:
            raise ConfigError(f"behind_share={self.behind_share} needs targets behind the start (x < 0), but the "
                              f"target disk (radius {self.target_radius} around {tuple(self.target_center)}) has "
                              "none; use behind_share=0.")

    @classmethod
    def from_dict(cls, d: dict) -> "TaskConfig":
        """Build from a plain dict; unknown keys are refused by name."""
        return from_dict(cls, d, "env")


def control_substep(ls: LoopState, prep: tuple[Tensor, ...], target: Tensor, sim: SimParams, snake: Snake,
                    controller: Controller, success_radius: float, freeze_reached: bool = True) -> LoopState:
    """One substep of controller + physics for the batch; frozen snakes (destroyed, or reached when
    `freeze_reached`) stay put. `reached` records the first touch either way."""
    frozen = ls.destroyed | ls.reached if freeze_reached else ls.destroyed
    d = snake.deformation(ls.rod.x) if controller.needs_deformation else None
    gamma, ctrl = controller.torques(ls.ctrl, prep, d)
    new = substep(ls.rod, sim, gamma)
    bad = is_destroyed(new, sim) & ~frozen
    head = new.x[:2, 0]
    dist2 = (head[0] - target[0]) ** 2 + (head[1] - target[1]) ** 2
    reach = ~frozen & ~bad & (dist2 < success_radius**2)
    keep = frozen | bad
    rod = RodState.where(keep, ls.rod, new)
    ctrl = tuple(torch.where(keep, a, b) for a, b in zip(ls.ctrl, ctrl))
    live = (~frozen).to(ls.silent.dtype)
    power = segment_power(rod, sim.placement, gamma, sim.torque_axis).abs().sum(0)
    return LoopState(
        rod=rod, ctrl=ctrl, destroyed=ls.destroyed | bad, reached=ls.reached | reach,
        active=ls.active + live, silent=ls.silent + (gamma == 0).to(live.dtype).sum(0) * live,
        torque=torch.where(frozen, ls.torque, gamma),
        effort=ls.effort + torch.where(frozen, 0.0, gamma.abs().sum(0)),
        work=ls.work + torch.where(frozen, 0.0, power * sim.dt),
    )


def _bound_step(inner, sim: SimParams, snake: Snake, controller: Controller, success_radius: float,
                freeze_reached: bool, ls: LoopState, prep: tuple[Tensor, ...], target: Tensor) -> LoopState:
    """`inner` (control_substep, compiled or not) with the task's constants bound: (ls, prep, target) -> ls."""
    return inner(ls, prep, target, sim, snake, controller, success_radius, freeze_reached)


class StepResult(NamedTuple):
    obs: Tensor
    """(B, obs_dim)."""
    reward: Tensor
    """(B,)."""
    terminated: Tensor
    """(B,) bool."""
    truncated: Tensor
    """(B,) bool."""
    info: dict[str, Tensor]
    """Per-env readouts (B, ...): see `TargetReaching.readouts`."""


class TargetReaching:
    """B snakes, each with its own target, stepped together at the control rate.

    All tensors the task returns are batch first (B, ...); the rod inside is batch last.
    """

    def __init__(self, snake_cfg: SnakeConfig, controller: Controller, cfg: TaskConfig, num_envs: int,
                 dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu", seed: int = 0):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ConfigError(f"num_envs={num_envs!r} is not valid: it must be a whole number >= 1.")
        self.cfg, self.controller, self.num_envs = cfg, controller, num_envs
        self.dtype, self.device = dtype, torch.device(device)
        self.snake = Snake(snake_cfg, dtype=dtype, device=self.device)
        dt = snake_cfg.dt
        self.substeps = round(1.0 / (cfg.control_hz * dt))
        if self.substeps < 1 or abs(self.substeps * cfg.control_hz * dt - 1.0) > 1e-9:
            raise ConfigError(
                f"env.control_hz={cfg.control_hz} is not valid with snake.dt={dt}: one env step must be a whole "
                "number of substeps."
            )
        self.max_steps = round(cfg.time_limit * cfg.control_hz)
        self.step_seconds = self.substeps * dt
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        self.generators = [self.generator]
        """One generator per block of snakes (`seed_blocks`): block b, snakes [b·B/K, (b+1)·B/K), draws its targets
        (and staggered starts) from generators[b] alone, so a batch of K training runs gives each run the targets of
        its own seed. One block by default."""
        self._inner = maybe_compiled(control_substep, enable=cfg.compile, device=self.device)
        self._kernel, self._whole = self._whole_step_loop(cfg.kernel)
        self._fused = self._whole if self._kernel == "fused" else None
        """The fused loop also runs traced steps, in chunks between samples."""
        self.loop_threads: int | None = None
        """Worker threads of the fused loop; None: torch's thread count at each step. A trainer sets it to keep its
        own small tensor ops on one thread while the physics uses every core."""
        B, m = num_envs, snake_cfg.segments
        like = torch.zeros((), dtype=dtype, device=self.device)
        self.rod = self.snake.initial_state(B)
        self.ctrl = controller.init_state(B, like)
        self.prep = controller.prepare(torch.zeros(B, controller.action_dim, dtype=dtype, device=self.device))
        self.target = torch.zeros(2, B, dtype=dtype, device=self.device)
        self.steps = torch.zeros(B, dtype=torch.long, device=self.device)
        self.destroyed = torch.zeros(B, dtype=torch.bool, device=self.device)
        self.reached = torch.zeros(B, dtype=torch.bool, device=self.device)
        self.game_time = torch.zeros(B, dtype=dtype, device=self.device)
        self.silence = torch.zeros(B, dtype=dtype, device=self.device)
        self.active = torch.zeros(B, dtype=dtype, device=self.device)
        self.effort = torch.zeros(B, dtype=dtype, device=self.device)
        """(B,) sum of |Γ_s| over the (substep, segment) pairs played in the last env step, N·m."""
        self.work = torch.zeros(B, dtype=dtype, device=self.device)
        """(B,) absolute work of the segment torques in the last env step, J (`LoopState.work`)."""
        self.torque = torch.zeros(m, B, dtype=dtype, device=self.device)
        self.reset()

    def _whole_step_loop(self, kernel: str):
        """(name, loop) for `kernel`: a loop object running a whole env step per call (FusedLoop on CPU, GraphedLoop
        on CUDA), or ('torch', None) for one compiled substep per call. 'auto' picks fused on CPU and cuda_graph on
        CUDA, falling back to torch (with a log line) where those cannot run."""
        if kernel == "auto":
            kernel = "cuda_graph" if self.device.type == "cuda" else "fused"
            fallback = True
        else:
            fallback = False
        if kernel == "torch":
            return "torch", None
        if kernel == "cuda_graph":
            if self.device.type != "cuda":
                raise ConfigError(f"env.kernel=cuda_graph needs device=cuda (device is {self.device}); use "
                                  "env.kernel=auto.")
            from functools import partial

            from .fused.cuda_graph import GraphedLoop

            step = partial(_bound_step, self._inner, self.snake.params, self.snake, self.controller,
                           self.cfg.success_radius, self.cfg.end_at_touch)
            return "cuda_graph", GraphedLoop(step)
        from .fused import BuildError, FusedLoop, unsupported_reason

        reason = unsupported_reason(self.snake, self.controller)
        if reason is None:
            try:
                return "fused", FusedLoop(self.snake, self.controller, self.cfg.success_radius, self.cfg.end_at_touch)
            except BuildError as e:
                reason = f"it could not be built here ({e})"
        if not fallback:
            raise ConfigError(f"env.kernel=fused cannot run: {reason}; use env.kernel=torch or auto.")
        log.info("env.kernel=auto: using the torch inner loop because %s", reason)
        return "torch", None

    @property
    def kernel(self) -> str:
        """The inner loop in use: 'fused', 'cuda_graph' or 'torch'."""
        return self._kernel

    @property
    def physics(self) -> str:
        """The arithmetic that steps the rods, as evaluations record it: 'fused-<fused.build.ARITHMETIC>',
        'cuda_graph' or 'torch'. Episodes replay exactly only under the same arithmetic (and CPU rounding)."""
        if self._kernel == "fused":
            from .fused.build import ARITHMETIC

            return f"fused-{ARITHMETIC}"
        return self._kernel

    # --- sizes -------------------------------------------------------------------------------------------------
    @property
    def obs_dim(self) -> int:
        return 2 * self.snake.n_nodes + self.controller.obs_dim

    @property
    def action_dim(self) -> int:
        return self.controller.action_dim

    def mirror(self) -> tuple[list[float], list[float]] | None:
        """The task's mirror symmetry, the reflection y -> -y: (observation signs (obs_dim,), action signs
        (action_dim,)). The straight snake starts on the x axis and the targets come from a disk centred on it, so
        the mirror image of an episode (targets, node y and controller state negated, actions by the signs) is an
        episode as likely. None where the symmetry does not hold (a controller without one, an off-axis disk)."""
        ctrl = self.controller.mirror()
        if ctrl is None or self.cfg.target_center[1] != 0.0:
            return None
        act, extra = ctrl
        n = self.snake.n_nodes
        return [1.0] * n + [-1.0] * n + list(extra), list(act)

    # --- episode control ---------------------------------------------------------------------------------------
    def seed_blocks(self, seeds: list[int]) -> None:
        """Split the snakes into len(seeds) equal blocks, block b drawing from a generator seeded with seeds[b]
        (`generators`); one seed: the whole batch from one generator, as `seed` gives it."""
        if not seeds or self.num_envs % len(seeds):
            raise ValueError(f"{self.num_envs} snakes do not split into {len(seeds)} equal blocks")
        self.generators = [torch.Generator(device=self.device) for _ in seeds]
        for g, seed in zip(self.generators, seeds):
            g.manual_seed(int(seed))
        self.generator = self.generators[0]

    def sample_targets(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        """(2, n) targets uniform over the disk (area-uniform radius), or, with `behind_share` > 0, each one with
        that probability uniform over the disk's part at x < 0 instead (TaskConfig.behind_share); drawn from
        `generator` (default: the task's first)."""
        g = self.generator if generator is None else generator
        u = torch.rand(2, n, generator=g, dtype=self.dtype, device=self.device)
        r = self.cfg.target_radius * u[0].sqrt()
        th = 2 * math.pi * u[1]
        cx, cy = self.cfg.target_center
        targets = torch.stack((cx + r * torch.cos(th), cy + r * torch.sin(th)))
        if self.cfg.behind_share > 0:
            u_behind = torch.rand(n, generator=g, dtype=self.dtype, device=self.device)
            behind = u_behind < self.cfg.behind_share
            targets[:, behind] = self._sample_behind(int(behind.sum()), generator=g)
        return targets

    def _sample_behind(self, n: int, tries: int = 32, generator: torch.Generator | None = None) -> Tensor:
        """(2, n) targets uniform over the disk's part at x < 0: rejection from its bounding box, `tries` candidates a
        target (each accepted with probability >= 0.5 for any disk that reaches x < 0, so all 32 fail with
        probability < 3e-10; such a target keeps its last candidate, inside the box but perhaps outside the disk)."""
        R, (cx, cy) = self.cfg.target_radius, self.cfg.target_center
        x_lo, half = cx - R, math.sqrt(max(R * R - cx * cx, 0.0)) if cx > 0 else R
        g = self.generator if generator is None else generator
        u = torch.rand(2, n, tries, generator=g, dtype=self.dtype, device=self.device)
        x = x_lo + (min(0.0, cx + R) - x_lo) * u[0]
        y = cy + half * (2 * u[1] - 1)
        inside = (x - cx) ** 2 + (y - cy) ** 2 < R * R
        first = torch.where(inside.any(-1), inside.float().argmax(-1), tries - 1)
        pick = first[:, None]
        return torch.stack((x.gather(-1, pick)[:, 0], y.gather(-1, pick)[:, 0]))

    def reset(self, mask: Tensor | None = None, targets: Tensor | None = None) -> Tensor:
        """Restart the snakes where mask (B,) is True (all if None); the others are untouched. Returns obs.

        targets (2, k) for the k restarted snakes, or drawn from the generator.
        """
        B = self.num_envs
        if mask is None:
            mask = torch.ones(B, dtype=torch.bool, device=self.device)
        mask = mask.to(self.device).reshape(B)
        k = int(mask.sum())
        if k:
            fresh_rod = self.snake.initial_state(B)
            self.rod = RodState.where(mask, fresh_rod, self.rod)
            like = torch.zeros((), dtype=self.dtype, device=self.device)
            fresh = self.controller.init_state(B, like)
            self.ctrl = tuple(torch.where(mask, a, b) for a, b in zip(fresh, self.ctrl))
            new_t = self._block_targets(mask) if targets is None else targets.to(self.target)
            self.target = self.target.clone()
            self.target[:, mask] = new_t
            for name in ("steps", "game_time", "silence", "active", "effort", "work"):
                setattr(self, name, torch.where(mask, 0, getattr(self, name)))
            self.destroyed = self.destroyed & ~mask
            self.reached = self.reached & ~mask
            self.torque = torch.where(mask, 0.0, self.torque)
            if self.cfg.stagger_start and k == B:
                n = B // len(self.generators)
                self.steps = torch.cat([torch.randint(0, self.max_steps, (n,), generator=g, device=self.device)
                                        for g in self.generators])
        return self.observation()

    def _block_targets(self, mask: Tensor) -> Tensor:
        """(2, k) targets for the k snakes where mask (B,) is True, in index order, each block's from its own
        generator."""
        if len(self.generators) == 1:
            return self.sample_targets(int(mask.sum()))
        counts = mask.reshape(len(self.generators), -1).sum(1).tolist()
        return torch.cat([self.sample_targets(int(c), g) for c, g in zip(counts, self.generators)], 1)

    def step(self, action: Tensor, trace: Tensor | None = None, trace_every: int = 10,
             signal_every: int = 1) -> StepResult:
        """Hold `action` (B, action_dim) for one env step of `substeps` substeps.

        trace: indices (k,) of envs whose substeps to keep (for recordings): `info["trace"]` then holds `torque`
        (S / signal_every, k, m) and the controller's readouts (S / signal_every, k, ·) every `signal_every`
        substeps, with `signal_substep` (S / signal_every,), and `node_positions` (S / trace_every, k, N+1, 3) with
        `body_substep` (S / trace_every,): the substep index of each sample (1-based within the step). A traced
        step runs on the same inner loop as an untraced one, in chunks between samples.
        """
        action = action.to(device=self.device, dtype=self.dtype)
        if action.shape != (self.num_envs, self.action_dim):
            raise ValueError(f"action has shape {tuple(action.shape)}, expected {(self.num_envs, self.action_dim)}")
        if not torch.isfinite(action).all():
            action = torch.nan_to_num(action, nan=0.0)  # a NaN action must not reach the physics
        self.prep = prep = self.controller.prepare(action)
        zero = torch.zeros(self.num_envs, dtype=self.dtype, device=self.device)
        ls = LoopState(self.rod, self.ctrl, self.destroyed, self.reached, zero, zero.clone(), self.torque, zero.clone(),
                       zero.clone())
        sim, snake, ctrl, r = self.snake.params, self.snake, self.controller, self.cfg.success_radius
        reached_before = self.reached
        tr: dict[str, list[Tensor]] | None = {} if trace is not None else None
        if tr is None and self._fused is not None:
            ls = self._fused.run(ls, prep, self.target, self.substeps, threads=self.loop_threads)
        elif tr is None and self._whole is not None:
            ls = self._whole.run(ls, prep, self.target, self.substeps)
        else:
            chunk = math.gcd(trace_every, signal_every) if self._fused is not None else 1
            done = 0
            while done < self.substeps:
                n = min(chunk, self.substeps - done)
                if self._fused is not None:
                    ls = self._fused.run(ls, prep, self.target, n)
                else:
                    ls = self._inner(ls, prep, self.target, sim, snake, ctrl, r, self.cfg.end_at_touch)
                done += n
                if tr is not None:
                    self._trace(tr, ls, prep, trace, done, trace_every, signal_every)
        self.rod, self.ctrl, self.destroyed, self.reached, active, silent, self.torque, self.effort, self.work = ls
        dt = self.snake.cfg.dt
        newly = self.reached & ~reached_before
        self.game_time = torch.where(newly, self.steps * self.step_seconds + active * dt, self.game_time)
        self.active = active
        self.silence = silent / (active.clamp(min=1) * self.snake.segments)
        self.steps = self.steps + 1
        l = self.head_distance()
        reward = self.reward(l, self.destroyed)
        terminated = (self.reached & self.cfg.end_at_touch) | self.destroyed
        truncated = (self.steps >= self.max_steps) & ~terminated
        info = self.readouts()
        if tr is not None:
            info["trace"] = {k: torch.stack(v) for k, v in tr.items()}
        return StepResult(self.observation(), reward, terminated, truncated, info)

    def _trace(self, tr: dict, ls: LoopState, prep, idx: Tensor, done: int, every: int, signal_every: int) -> None:
        """Append the traced envs' samples after `done` substeps of this step to tr (lists of (k, ...) tensors)."""
        if done % signal_every == 0:
            tr.setdefault("torque", []).append(ls.torque[:, idx].T)
            for key, v in self.controller.readouts(ls.ctrl, prep).items():
                tr.setdefault(key, []).append(v[idx])
            tr.setdefault("signal_substep", []).append(torch.tensor(done))
        if done % every == 0:
            tr.setdefault("node_positions", []).append(ls.rod.x[..., idx].permute(2, 1, 0))
            tr.setdefault("body_substep", []).append(torch.tensor(done))

    # --- readouts ----------------------------------------------------------------------------------------------
    def head_distance(self) -> Tensor:
        """(B,) distance l from the head (node 0) to the target, m."""
        return (self.rod.x[:2, 0] - self.target).norm(dim=0)

    def reward(self, l: Tensor, destroyed: Tensor) -> Tensor:
        """r1 + r2 + r3 + r4 (module docstring) for distances l (B,) and destruction flags (B,)."""
        r1 = torch.zeros_like(l)
        for dist, value in reversed(self.cfg.reward_tiers):  # nearest tier wins
            r1 = torch.where(l < dist, value, r1)
        r2 = torch.where(l < self.cfg.goal_distance, self.cfg.goal_bonus, 0.0)
        r4 = torch.where(destroyed, self.cfg.destruction_penalty, 0.0)
        return r1 + r2 - l * l + r4

    def observation(self) -> Tensor:
        """(B, obs_dim): target − x_i for every node, then target − y_i, then the controller's extra."""
        rel = self.target[:, None, :] - self.rod.x[:2]  # (2, N+1, B)
        parts = [rel[0].T, rel[1].T]
        if self.controller.obs_dim:
            parts.append(self.controller.observation(self.ctrl))
        return torch.cat(parts, dim=1)

    def readouts(self) -> dict[str, Tensor]:
        """Batch-first tensors for evaluation and recording."""
        out = {
            "head_distance": self.head_distance(),
            "node_positions": self.rod.x.permute(2, 1, 0),  # (B, N+1, 3)
            "target": self.target.T,
            "silence": self.silence,
            "active_substeps": self.active,
            "effort": self.effort,
            "work": self.work,
            "torque": self.torque.T,
            "reached": self.reached,
            "destroyed": self.destroyed,
            "game_time": self.game_time,
            "time": (self.steps * self.step_seconds).to(self.dtype),
        }
        out.update(self.controller.readouts(self.ctrl, self.prep))
        return out
