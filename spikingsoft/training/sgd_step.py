"""PPO gradient steps on minibatches: TorchRL's ClipPPOLoss, its gradient, the global-norm clip and Adam, for K
training runs at once.

- `StackedStep` (what the trainer runs): the K runs' parameters are the rows of one (K, P) tensor (`stack_runs`),
  and one call makes a gradient step of every run on its own minibatch: `torch.func.vmap` over the runs of the
  gradient (`torch.func.grad` over `torch.func.functional_call` of run 0's ClipPPOLoss module, with each run's own
  parameters and buffers: its observation statistics, its clip range; the gradient of each parameter tensor, joined
  into the run's flat gradient by one copy each), each run's own global-norm clip (its own
  gradient norm) and torch's Adam update written out, on each run's own moments and learning rate. Nothing is
  shared between runs but the arithmetic; a single run is K = 1. The moments are the rows of (K, P) tensors that are
  also the state of each run's own `torch.optim.Adam`, so checkpoints and resumes see a plain Adam per run. With
  `compile`, `STEPS_PER_CALL` consecutive steps are traced by `make_fx` into one aten graph and compiled by
  inductor (`torch._inductor.compile`, about 20 s at the start), which is then called directly, without dynamo's
  per-call frame evaluation and guards; without, the same function runs eagerly (slow: for tests).
- `EagerStep`: the reference, one run as PyTorch runs it: the loss module's forward, `backward()`,
  `torch.nn.utils.clip_grad_norm_` and `torch.optim.Adam` on the flat parameter (tests hold StackedStep to it).

On a 2-core AMD EPYC (AVX2), 2x64 mirrored networks, minibatches of 64, one thread, compiled: 0.73 ms per step for
one run, 2.2 ms for a step of five (0.44 ms a run-step); the single run's former compiled step, 0.60-0.86 ms. On an
AMD EPYC with AVX-512 (2 cores, 2026-12-25): 0.34-0.44 ms for one run on one thread, 0.72-0.89 ms for five on two
(0.89-1.0 ms before the gradient was taken per parameter tensor); the machine's speed drifts within that range.
Where a step of five went there under torch.compile (inductor's kernel profile, 2026-12-25): the 13 batched matrix
products about 45%, the elementwise kernels about 35%, dynamo's cache lookup (~2,000 guards, most on the loss
module's attributes) and the call wrappers the rest; the two Adam kernels took 167 and 163 us a call while Adam's
bias corrections were computed inside their (K, P) loops (a scalar pow per 16 elements), 71-76 us since `several`
computes them once per call. Both changes, paired and interleaved against the step before them: 0.95 -> 0.73 ms per
step of five on two threads, 0.31 -> 0.23 ms for one run on one thread.

Steps take minibatches as tuples of tensors in `keys` order: called, one minibatch per run (each (K, batch, ...));
`steps`, k consecutive ones (each (K, k, batch, ...)). They return the detached loss outputs that `MinibatchLoss`
logs, (K, n) for one step and (K, k, n) for k.
"""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict
from torch import nn
from torch.fx.experimental.proxy_tensor import make_fx
from torchrl.objectives import ClipPPOLoss

from .stacked import RunStack

STEPS_PER_CALL = 2
"""Gradient steps one compiled call makes (StackedStep)."""


class MinibatchLoss(nn.Module):
    """ClipPPOLoss on one minibatch -> (the total loss to minimise, the `keys` of its output as one detached
    vector for the logs). The loss terms are averaged here: build the ClipPPOLoss with reduction="none" (its own
    mean reduction squeezes a 0-d tensor, which vmap refuses); the mean is the same arithmetic."""

    def __init__(self, loss: ClipPPOLoss, keys: tuple[str, ...]):
        super().__init__()
        self.loss, self.keys = loss, keys

    def forward(self, mb: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.loss(mb)
        total = out["loss_objective"].mean() + out["loss_critic"].mean()
        if "loss_entropy" in out.keys():
            total = total + out["loss_entropy"].mean()
        return total, torch.stack([out[k].detach().mean().to(total.dtype) for k in self.keys])


def _minibatch(keys: tuple[str, ...], tensors: tuple[torch.Tensor, ...]) -> TensorDict:
    return TensorDict(dict(zip(keys, tensors)), batch_size=[tensors[0].shape[0]])


def _adam_state(optim: torch.optim.Adam, flat: nn.Parameter) -> dict:
    """The optimiser's state for `flat`, created as torch's Adam creates it on its first step when still empty."""
    state = optim.state[flat]
    if not state:
        fused = bool(optim.param_groups[0].get("fused"))
        state["step"] = torch.zeros((), dtype=torch.float32, device=flat.device if fused else "cpu")
        state["exp_avg"] = torch.zeros_like(flat, memory_format=torch.preserve_format)
        state["exp_avg_sq"] = torch.zeros_like(flat, memory_format=torch.preserve_format)
    return state


class EagerStep:
    """Loss forward, backward, clip and Adam as PyTorch runs them (`ppo.compile=false`)."""

    def __init__(self, loss: MinibatchLoss, flat: nn.Parameter, optim: torch.optim.Adam, max_grad_norm: float,
                 keys: tuple[str, ...]):
        self.loss, self.flat, self.optim, self.max_grad_norm, self.keys = loss, flat, optim, max_grad_norm, keys

    def __call__(self, *tensors: torch.Tensor) -> torch.Tensor:
        total, parts = self.loss(_minibatch(self.keys, tensors))
        self.flat.grad.zero_()  # the layers' grads are views of it (flat_params)
        total.backward()
        torch.nn.utils.clip_grad_norm_(self.flat, self.max_grad_norm)
        self.optim.step()
        return parts

    def steps(self, *tensors: torch.Tensor) -> torch.Tensor:
        """len(tensors[0]) consecutive steps, minibatch j from each tensor's [j] -> (k, n) logged outputs."""
        return torch.stack([self(*(t[j] for t in tensors)) for j in range(tensors[0].shape[0])])




def stack_runs(losses: list[nn.Module]) -> tuple[torch.Tensor, list[nn.Parameter]]:
    """Make the trainable parameters of K runs' loss modules (of one architecture) views of one (K, P) tensor.

    Returns (theta, flats): theta (K, P); flats[k], run k's flat Parameter (P,), a view of theta[k] whose `.grad`
    (zeroed) is a view of one (K, P) gradient; each parameter of losses[k] is a view of flats[k] (as
    `flat_params.flatten_parameters` makes it for one run), so the modules, their state_dicts and each run's Adam
    over flats[k] see every step written into theta."""
    per_run = [list(dict.fromkeys(loss.parameters())) for loss in losses]
    shapes = [[p.shape for p in ps] for ps in per_run]
    if any(s != shapes[0] for s in shapes):
        raise ValueError("stack_runs needs runs of one architecture")
    ref = per_run[0][0]
    theta = torch.stack([torch.cat([p.detach().reshape(-1) for p in ps]) for ps in per_run]).to(ref.dtype)
    grad = torch.zeros_like(theta)
    flats = []
    for k, ps in enumerate(per_run):
        flat = nn.Parameter(theta[k])  # shares theta's storage
        flat.grad = grad[k]
        offset = 0
        for p in ps:
            n = p.numel()
            p.data = theta[k, offset:offset + n].view_as(p)
            p.grad = grad[k, offset:offset + n].view_as(p)
            offset += n
        flats.append(flat)
    return theta, flats


class StackedStep:
    """K runs' gradient steps, one call for all (module docstring).

    losses[k]: run k's MinibatchLoss (parameters made views of `theta` by `stack_runs`); flats[k], optims[k]: its
    flat Parameter and its Adam (one param group over flats[k], no amsgrad, weight decay or maximize; betas and eps
    alike across runs; the learning rates are each run's own). max_grad_norm: each run clips its own gradient to it."""

    def __init__(self, losses: list[MinibatchLoss], theta: torch.Tensor, flats: list[nn.Parameter],
                 optims: list[torch.optim.Adam], max_grad_norm: float, keys: tuple[str, ...], compile: bool = True):
        groups = [o.param_groups for o in optims]
        if any(len(g) != 1 or len(g[0]["params"]) != 1 for g in groups):
            raise ValueError("StackedStep needs one Adam per run over its one flat parameter")
        g0 = groups[0][0]
        if any(g[0]["amsgrad"] or g[0]["weight_decay"] or g[0]["maximize"] for g in groups):
            raise ValueError("StackedStep implements plain Adam (no amsgrad, weight decay or maximize)")
        if any((g[0]["betas"], g[0]["eps"]) != (g0["betas"], g0["eps"]) for g in groups):
            raise ValueError("StackedStep needs the same Adam betas and eps in every run")
        self.losses, self.theta, self.flats, self.optims, self.keys = losses, theta, flats, optims, keys
        self.K = len(losses)
        template = losses[0]
        base = flats[0].data.storage_offset()
        self._views = []  # (name, offset in a run's row, shape) of each parameter of the loss module
        for name, p in template.named_parameters():
            if p.data.untyped_storage().data_ptr() != theta.untyped_storage().data_ptr():
                raise ValueError(f"StackedStep: parameter {name} is not a view of the stacked parameters")
            self._views.append((name, p.data.storage_offset() - base, p.shape))
        self._views.sort(key=lambda v: v[1])
        if [o for _, o, _ in self._views] != [sum(s.numel() for _, _, s in self._views[:i]) for i in range(len(self._views))] \
                or sum(s.numel() for _, _, s in self._views) != theta.shape[1]:
            raise ValueError("StackedStep: the parameters do not tile a run's row of the stacked parameters")
        # one name per floating buffer: actor and critic share the observation normaliser (one module), which
        # functional_call then sets and puts back once (given under each alias, it puts back a vmapped tensor)
        self._buffer_names = [n for n, b in template.named_buffers() if b.is_floating_point()]
        self.exp_avg = torch.zeros_like(theta)
        self.exp_avg_sq = torch.zeros_like(theta)
        fused = bool(g0.get("fused"))
        self.step_t = torch.zeros(self.K, dtype=torch.float32, device=theta.device if fused else "cpu")
        """(K,) Adam's step counts; with exp_avg and exp_avg_sq (K, P), the rows of each run's Adam state."""
        self._lr = torch.zeros(self.K, dtype=torch.float64, device=theta.device)
        self._lrs: list[float] = []  # the learning rates in _lr
        self._buffers: RunStack | None = None  # the runs' buffers, stacked (`_stacked_buffers`)
        beta1, beta2 = g0["betas"]
        eps, max_norm = float(g0["eps"]), float(max_grad_norm)
        self.bind()

        def one(theta, exp_avg, exp_avg_sq, step_size, bias2_sqrt, buffers, tensors):
            # the gradient of each parameter tensor, joined into one flat vector (one copy per piece): the gradient
            # of theta itself would be a sum of every piece's slice_backward, which inductor fuses into each kernel
            # that reads it as a cascade of masked loads per element
            pieces = tuple(theta[o:o + shape.numel()].view(shape) for _, o, shape in self._views)
            grads, parts = torch.func.grad(self._loss, has_aux=True)(pieces, buffers, *tensors)
            grad = torch.cat([g.reshape(-1) for g in grads])
            # torch.nn.utils.clip_grad_norm_, on this run's gradient
            grad = grad * torch.clamp(max_norm / (torch.linalg.vector_norm(grad) + 1e-6), max=1.0)
            # torch.optim.Adam (no amsgrad, no weight decay), its step size and bias correction given (`several`)
            exp_avg = torch.lerp(exp_avg, grad, 1 - beta1)
            exp_avg_sq = exp_avg_sq * beta2 + grad * grad * (1 - beta2)
            denom = exp_avg_sq.sqrt() / bias2_sqrt + eps
            theta = theta - step_size * exp_avg / denom
            return theta, exp_avg, exp_avg_sq, parts

        stepped = torch.func.vmap(one)

        def several(theta, exp_avg, exp_avg_sq, step_t, lr, buffers, *tensors):
            k = tensors[0].shape[1]
            # Adam's step numbers of the k steps and, in double precision as torch's Adam has them, each run's step
            # size lr / (1 - beta1^t) and sqrt(1 - beta2^t), (K, k): returned, so that inductor computes them once
            # into a buffer; otherwise it inlines them into the (K, P) update loop, a pow per vector of 16 elements
            # (130 -> 50 us an Adam step of five runs, about half of the stacked step's elementwise time)
            t = step_t.to(device=theta.device, dtype=torch.float64)[:, None] + torch.arange(
                1, k + 1, dtype=torch.float64, device=theta.device)
            step_size = (lr.to(torch.float64)[:, None] / (1 - beta1 ** t)).to(theta.dtype)
            bias2_sqrt = (1 - beta2 ** t).sqrt().to(theta.dtype)
            parts = []
            th, m, v = theta, exp_avg, exp_avg_sq
            for j in range(k):
                th, m, v, p = stepped(th, m, v, step_size[:, j], bias2_sqrt[:, j], buffers,
                                      tuple(t_[:, j] for t_ in tensors))
                parts.append(p)
            theta.copy_(th)
            exp_avg.copy_(m)
            exp_avg_sq.copy_(v)
            step_t.copy_(t[:, -1].to(step_t.dtype))
            return torch.stack(parts, 1), step_size, bias2_sqrt

        self._several = several
        self._compile = compile
        self._options = {"cpp_wrapper": True} if theta.device.type == "cpu" else None
        self._graphs: dict[tuple, Callable] = {}
        """The compiled graphs, one per input signature (the minibatches' shapes; training has one or two)."""

    def _loss(self, pieces: tuple[torch.Tensor, ...], buffers: dict, *tensors: torch.Tensor):
        params = {name: piece for (name, _, _), piece in zip(self._views, pieces)}
        # tie_weights=False: the shared normaliser's buffers are given under one name and set once (tying would
        # set them under every alias and put a vmapped tensor back)
        return torch.func.functional_call(self.losses[0], {**params, **buffers}, (_minibatch(self.keys, tensors),),
                                          tie_weights=False)

    def bind(self) -> None:
        """Make each run's Adam state the rows of the stacked moments, taking over what its Adam holds (a state
        loaded from a checkpoint) or zeros when it holds none yet (Adam's own first-step state)."""
        for k, (optim, flat) in enumerate(zip(self.optims, self.flats)):
            state = optim.state[flat]
            if state:
                self.exp_avg[k].copy_(state["exp_avg"])
                self.exp_avg_sq[k].copy_(state["exp_avg_sq"])
                self.step_t[k] = float(state["step"])
            state["step"] = self.step_t[k]
            state["exp_avg"] = self.exp_avg[k]
            state["exp_avg_sq"] = self.exp_avg_sq[k]

    def _bound(self) -> bool:
        ptr = self.exp_avg.untyped_storage().data_ptr()
        return all(o.state[f].get("exp_avg") is not None
                   and o.state[f]["exp_avg"].untyped_storage().data_ptr() == ptr for o, f in zip(self.optims, self.flats))

    def _run(self, tensors: tuple[torch.Tensor, ...]) -> torch.Tensor:
        if not self._bound():  # an Adam state was loaded or reset since: take it over
            self.bind()
        lrs = [o.param_groups[0]["lr"] for o in self.optims]
        if lrs != self._lrs:
            self._lr.copy_(torch.tensor(lrs, dtype=self._lr.dtype))
            self._lrs = lrs
        buffers = self._stacked_buffers()
        with torch.no_grad():
            if not self._compile:
                return self._several(self.theta, self.exp_avg, self.exp_avg_sq, self.step_t, self._lr, buffers,
                                     *tensors)[0]
            key = tuple((t.shape, t.stride(), t.dtype, t.device) for t in tensors)  # the rest is its own, alike
            graph = self._graphs.get(key)
            flat = (self.theta, self.exp_avg, self.exp_avg_sq, self.step_t, self._lr, *buffers.values(), *tensors)
            if graph is None:
                graph = self._graphs[key] = self._compiled(flat, list(buffers))
            return graph(*flat)[0]

    def _compiled(self, flat: tuple[torch.Tensor, ...], names: list[str]) -> Callable:
        """`several` on inputs like `flat` (theta, exp_avg, exp_avg_sq, step_t, lr, the buffers named `names`, the
        minibatch tensors), traced into one aten graph by make_fx and compiled by inductor: called without dynamo,
        so without its per-call frame evaluation and guards on the loss module's ~2,000 attributes (0.3 ms a call
        of two steps). The graph is this StackedStep's alone: `_run` hands it its own state and buffers and
        minibatches of the traced shapes (one graph per signature), and the trace must read no tensor but its
        inputs (a module's tensor read that is not an input would be frozen into the graph)."""
        n = len(names)
        fn = lambda *xs: self._several(*xs[:5], dict(zip(names, xs[5:5 + n])), *xs[5 + n:])
        gm = make_fx(fn, tracing_mode="fake")(*flat)
        frozen = [node.target for node in gm.graph.nodes if node.op == "get_attr"]
        if frozen:
            raise RuntimeError(f"StackedStep: the traced gradient step reads tensors that are not its inputs ({frozen})")
        return torch._inductor.compile(gm, [x.clone() for x in flat], options=self._options)

    def _stacked_buffers(self) -> dict[str, torch.Tensor]:
        """name -> (K, ...) the runs' buffers: normaliser statistics, clip range, loss coefficients, mirror signs;
        stacked again only when one of them changed (`stacked.RunStack`: the normaliser learns once per iteration,
        not between gradient steps)."""
        if self._buffers is None:  # the modules' buffers as they stand at the first step
            per_run = [dict(loss.named_buffers()) for loss in self.losses]
            self._buffers = RunStack({name: [run[name] for run in per_run] for name in self._buffer_names})
        return self._buffers()

    def __call__(self, *tensors: torch.Tensor) -> torch.Tensor:
        """One step of every run, each on its own minibatch (each tensor (K, batch, ...)) -> (K, n) logged outputs."""
        return self.steps(*(t.unsqueeze(1) for t in tensors))[:, 0]

    def steps(self, *tensors: torch.Tensor) -> torch.Tensor:
        """k <= STEPS_PER_CALL consecutive steps of every run in one call, minibatch j of run r from each tensor's
        [r, j] (each (K, k, batch, ...)) -> (K, k, n)."""
        k = tensors[0].shape[1]
        if not 1 <= k <= STEPS_PER_CALL or tensors[0].shape[0] != self.K:
            raise ValueError(f"StackedStep.steps takes ({self.K}, 1 to {STEPS_PER_CALL}, batch, ...) minibatches, "
                             f"not {tuple(tensors[0].shape[:2])}")
        return self._run(tensors)
