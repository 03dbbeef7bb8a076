"""The policy of a batch of K training runs as one TorchRL module for the collector: run k's actor acts for its own
block of snakes, rows [k·n, (k+1)·n) of the env's batch (n = num_envs per run, `TargetReaching.seed_blocks`).

The K actors' networks (observation -> the distribution's parameters) run as one call, `torch.func.vmap` over the
runs of `functional_call` with each run's own parameters and buffers (its observation statistics); then each run's
own distribution module (TorchRL's, as in its `ProbabilisticActor`) draws its actions under its own RNG
(`run_rng.RunRNG`) and scores them; for the default recipe's Gaussian the collector's random draws are made for all
runs in one pass instead, loc + scale · ε with each run's ε from its own RNG, scored by the Normal's log-density
(IndependentNormal's). One run is the case K = 1.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import InteractionType, ProbabilisticTensorDictSequential, TensorDictModuleBase
from tensordict.nn.probabilistic import interaction_type
from torch import nn
from torchrl.modules import IndependentNormal

from .run_rng import RunRNG
from .stacked import RunStack


class StackedPolicy(TensorDictModuleBase):
    """actors[k] (ProbabilisticActors of one architecture: a TensorDictModule net, then a distribution module) on
    rows [k·n, (k+1)·n) of the input's first dimension; their outputs written into the input TensorDict, in row
    order. Also callable with keyword tensors, as a TensorDictModule is (`policy(observation=obs)`)."""

    def __init__(self, actors: list[ProbabilisticTensorDictSequential], rngs: list[RunRNG], compile: bool = False,
                 watch: tuple[torch.Tensor, ...] = ()):
        super().__init__()
        if len(actors) != len(rngs) or not actors:
            raise ValueError("StackedPolicy needs one RNG per actor")
        self.actors = nn.ModuleList(actors)
        self.rngs = rngs
        net = actors[0].module[0]
        self.net_in_keys, self.net_out_keys = list(net.in_keys), list(net.out_keys)
        self.in_keys = list(actors[0].in_keys)
        self.out_keys = list(actors[0].out_keys)
        self.nets = StackedNets([a.module[0].module for a in actors], compile=compile, watch=watch)
        """The K actors' networks (observation -> the distribution's parameters) as one call (`watch`: there)."""
        dist = actors[0].module[1]
        self._log_prob_key = getattr(dist, "log_prob_key", "action_log_prob")
        head = getattr(self.nets.net, "__getitem__", None) and self.nets.net[-1]
        self._gaussian = (dist.distribution_class is IndependentNormal and not dist.distribution_kwargs
                          and set(self.out_keys) == {"loc", "scale", "action", self._log_prob_key}
                          and hasattr(head, "state_independent_scale"))
        """The default recipe's Gaussian: its draws are loc + scale · N(0, 1), made here for all runs in one pass."""
        self._action_shape = tuple(head.state_independent_scale.shape) if self._gaussian else ()
        self._draw = _compiled(_gaussian_draw, self.nets.net) if compile else _gaussian_draw

    def forward(self, td: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if td is None:  # TensorDictModule's keyword call: the outputs as a tuple, in out_keys order
            out = self(TensorDict(kwargs, batch_size=next(iter(kwargs.values())).shape[:1]))
            return tuple(out.get(k) for k in self.out_keys)
        K = len(self.actors)
        n, rem = divmod(td.shape[0], K)
        if rem:
            raise ValueError(f"a batch of {td.shape[0]} rows does not split into {K} runs' blocks")
        x = [td.get(k).unflatten(0, (K, n)) for k in self.net_in_keys]
        if self._gaussian and interaction_type() == InteractionType.RANDOM:  # the collector's draws, all runs at once
            x0 = x[0]
            eps = []
            for rng in self.rngs:
                with rng:  # the run's own action noise, (n, action_dim)
                    eps.append(torch.randn((n, *self._action_shape), dtype=x0.dtype, device=x0.device))
            out = dict(zip(("loc", "scale", "action", self._log_prob_key),
                           self._draw(self.nets.raw, self.nets.stacked(), torch.stack(eps), *x)))
            for key in self.out_keys:
                td.set(key, out[key].flatten(0, 1))
            return td
        outs = self.nets(*x)
        outs = outs if isinstance(outs, tuple) else (outs,)
        params = dict(zip(self.net_out_keys, outs))  # each (K, n, ...)
        dists = []
        for k, (actor, rng) in enumerate(zip(self.actors, self.rngs)):
            block = TensorDict({key: v[k] for key, v in params.items()}, batch_size=[n])
            with rng:  # the run's own action noise
                dists.append(actor.module[1](block))
        for key in self.out_keys:
            td.set(key, torch.cat([d.get(key) for d in dists]) if key not in params else params[key].flatten(0, 1))
        return td


class StackedNets:
    """K networks of one architecture (nn.Modules, their parameters and floating buffers each run's own) as one call:
    `torch.func.vmap` over the runs of `functional_call` of the first, with every run's parameters and buffers
    stacked. (K, rows, ...) inputs -> (K, rows, ...) outputs; with `compile`, torch.compile'd (fixed shapes; five
    mirrored 2x64 actors on 320 snakes: 1.7 ms a call instead of 2.9 ms eager in a collection, cProfile, 2-core AMD
    EPYC with AVX-512). `watch`: tensors the parameters are views of (the trainer's stacked parameters), whose
    in-place writes (a gradient step) renew the stack too (`stacked.RunStack`)."""

    def __init__(self, nets: list[nn.Module], compile: bool = False, watch: tuple[torch.Tensor, ...] = ()):
        self.net = nets[0]
        named = [list(n.named_parameters()) + [(k, b) for k, b in n.named_buffers() if b.is_floating_point()]
                 for n in nets]
        self.stacked = RunStack({name: [run[j][1] for run in named] for j, (name, _) in enumerate(named[0])}, watch)
        """() -> name -> (K, ...): every run's network parameters and floating buffers, stacked (a copy of a few
        kB), again only after one of them or a watched tensor changed (`stacked.RunStack`)."""
        net = self.net
        fn = lambda p, *xs: torch.func.vmap(lambda q, *ys: torch.func.functional_call(net, q, ys, tie_weights=False))(
            p, *xs)
        self.raw = fn
        """(stacked parameters, *inputs) -> outputs, eager (to trace into another compiled function)."""
        self.fn = _compiled(fn, net) if compile else fn
        """The call itself: `raw`, compiled with `compile`."""

    def __call__(self, *xs: torch.Tensor):
        return self.fn(self.stacked(), *xs)


def _compiled(fn, net: nn.Module):
    """torch.compile(fn) for fixed shapes, as C++ on a CPU (`net`'s device)."""
    options = {"cpp_wrapper": True} if next(net.parameters()).device.type == "cpu" else None
    return torch.compile(fn, dynamic=False, options=options)


def _gaussian_draw(nets, params: dict[str, torch.Tensor], eps: torch.Tensor, *x: torch.Tensor):
    """The Gaussian policy's draws for all runs: nets(params, *x) -> loc, scale (K, n, A); action = loc + scale ·
    eps; its log-density (K, n) summed over the action's dimensions, as IndependentNormal's."""
    loc, scale = nets(params, *x)
    action = loc + scale * eps
    log_prob = torch.distributions.Normal(loc, scale).log_prob(action).sum(-1)
    return loc, scale, action, log_prob
