"""PPO gradient steps on minibatches: TorchRL's ClipPPOLoss, its gradient, the global-norm clip and Adam.

Two implementations of the same arithmetic, chosen by `ppo.compile`:

- `EagerStep`: the loss module's forward, `backward()`, `torch.nn.utils.clip_grad_norm_` and `torch.optim.Adam`
  (fused) on the flat parameter, as PyTorch runs them.
- `CompiledStep`: the same four as one function for `torch.compile`: the gradient comes from `torch.func.grad`
  over `torch.func.functional_call` of the same ClipPPOLoss module (bit for bit the gradient `backward()` gives),
  then the clip and torch's Adam update written out, in place on the flat parameter and on the optimiser's own
  state tensors (so checkpoints and resumes see a plain `torch.optim.Adam`). With 2x64 networks and minibatches of
  64 the arithmetic is tiny and a step is all per-call overhead, so one compiled call makes `STEPS_PER_CALL`
  consecutive steps (one after the other, each on its own minibatch, as separate calls would), and on the CPU
  inductor writes the graph's wrapper in C++ (`cpp_wrapper`) rather than Python. On a 2-core AMD EPYC: 0.96 ms per
  step for one step per call with the Python wrapper, 0.66 ms for two with the C++ one (the same minute, paired
  repetitions; about 30 s of compiling at the start instead of 8 s).

Both take minibatches as a tuple of tensors in `keys` order: called, one minibatch (each (batch, ...)); `steps`,
k consecutive ones (each (k, batch, ...)). They return the detached loss outputs that `MinibatchLoss` logs, (n,)
for one step and (k, n) for k.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import ClipPPOLoss

STEPS_PER_CALL = 2
"""Gradient steps one compiled call makes (CompiledStep)."""


class MinibatchLoss(nn.Module):
    """ClipPPOLoss on one minibatch -> (the total loss to minimise, the `keys` of its output as one detached
    vector for the logs)."""

    def __init__(self, loss: ClipPPOLoss, keys: tuple[str, ...]):
        super().__init__()
        self.loss, self.keys = loss, keys

    def forward(self, mb: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.loss(mb)
        total = out["loss_objective"] + out["loss_critic"]
        if "loss_entropy" in out.keys():
            total = total + out["loss_entropy"]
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


class CompiledStep:
    """The same steps as compiled functions (`ppo.compile=true`); see the module docstring.

    `flat` must be the flat parameter of which `loss`'s parameters are views (`flat_params.flatten_parameters`):
    the steps write the new values into it, so the modules see them. Its `.grad` is left untouched. One compiled
    function per number of steps per call (1 to STEPS_PER_CALL), each compiled on first use."""

    def __init__(self, loss: MinibatchLoss, flat: nn.Parameter, optim: torch.optim.Adam, max_grad_norm: float,
                 keys: tuple[str, ...]):
        if len(optim.param_groups) != 1 or len(optim.param_groups[0]["params"]) != 1:
            raise ValueError("CompiledStep needs an Adam over the one flat parameter")
        group = optim.param_groups[0]
        if group["amsgrad"] or group["weight_decay"] or group["maximize"]:
            raise ValueError("CompiledStep implements plain Adam (no amsgrad, weight decay or maximize)")
        self.loss, self.flat, self.optim, self.keys = loss, flat, optim, keys
        base = flat.data.storage_offset()
        self._views = []  # (name, offset in flat, shape) of each parameter of the loss module
        for name, p in loss.named_parameters():
            if p.data.untyped_storage().data_ptr() != flat.data.untyped_storage().data_ptr():
                raise ValueError(f"CompiledStep: parameter {name} is not a view of the flat parameter")
            self._views.append((name, p.data.storage_offset() - base, p.shape))
        self._lr = torch.zeros((), dtype=flat.dtype, device=flat.device)  # a tensor: no recompiles as lr anneals
        beta1, beta2 = group["betas"]
        eps, max_norm = float(group["eps"]), float(max_grad_norm)

        def one(theta: torch.Tensor, exp_avg: torch.Tensor, exp_avg_sq: torch.Tensor, step_t: torch.Tensor,
                lr: torch.Tensor, tensors: tuple[torch.Tensor, ...]) -> torch.Tensor:
            grad, parts = torch.func.grad(self._loss, has_aux=True)(theta, *tensors)
            # torch.nn.utils.clip_grad_norm_
            grad = grad * torch.clamp(max_norm / (torch.linalg.vector_norm(grad) + 1e-6), max=1.0)
            # torch.optim.Adam (_single_tensor_adam, no amsgrad, no weight decay)
            step_t.add_(1)
            exp_avg.lerp_(grad, 1 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            bias1 = 1 - beta1 ** step_t.to(theta.dtype)
            bias2 = 1 - beta2 ** step_t.to(theta.dtype)
            denom = (exp_avg_sq.sqrt() / bias2.sqrt()).add_(eps)
            theta.sub_(lr / bias1 * exp_avg / denom)
            return parts

        def several(theta, exp_avg, exp_avg_sq, step_t, lr, *tensors):
            return torch.stack([one(theta, exp_avg, exp_avg_sq, step_t, lr, tuple(t[j] for t in tensors))
                                for j in range(tensors[0].shape[0])])

        options = {"cpp_wrapper": True} if flat.device.type == "cpu" else None
        self._compiled = {}  # steps per call -> compiled function
        self._make = lambda: torch.compile(several, options=options)

    def _loss(self, theta: torch.Tensor, *tensors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        params = {name: theta[o:o + shape.numel()].view(shape) for name, o, shape in self._views}
        return torch.func.functional_call(self.loss, params, (_minibatch(self.keys, tensors),))

    def _run(self, k: int, tensors: tuple[torch.Tensor, ...]) -> torch.Tensor:
        fn = self._compiled.get(k)
        if fn is None:
            fn = self._compiled[k] = self._make()
        state = _adam_state(self.optim, self.flat)  # looked up each call: a resume replaces the state tensors
        self._lr.fill_(self.optim.param_groups[0]["lr"])
        return fn(self.flat.detach(), state["exp_avg"], state["exp_avg_sq"], state["step"], self._lr, *tensors)

    def __call__(self, *tensors: torch.Tensor) -> torch.Tensor:
        """One step on one minibatch (each tensor (batch, ...)) -> (n,) logged outputs."""
        return self.steps(*(t.unsqueeze(0) for t in tensors))[0]

    def steps(self, *tensors: torch.Tensor) -> torch.Tensor:
        """k <= STEPS_PER_CALL consecutive steps in one call, minibatch j from each tensor's [j] -> (k, n)."""
        k = tensors[0].shape[0]
        if not 1 <= k <= STEPS_PER_CALL:
            raise ValueError(f"CompiledStep.steps takes 1 to {STEPS_PER_CALL} minibatches per call, not {k}")
        return self._run(k, tensors)
