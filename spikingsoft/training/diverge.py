"""A diverging training stops with its last good checkpoint: the checks that end a run whose update turned
non-finite, and the one sentence that says so.

Where the torchrl trainer checks (`ppo.Trainer._update`), each with at most one host sync per iteration, none per
gradient step:
- the rollout's rewards and observations, before the reward and observation normalisers learn from them;
- the update: the logged loss of every gradient step, the flat parameter and Adam's moments after the last step.
  `UpdateGuard` keeps a copy of the parameter and Adam's state from before the update (a few tens of kB for 2x64
  networks) and puts it back when the check fails, so a non-finite minibatch poisons neither the parameters nor
  the moments, and the run stops in `TrainingDiverged` before anything is written;
- `save` refuses non-finite parameters: a diverged state never overwrites a checkpoint.
A non-finite gradient makes the parameters and moments NaN through the clip (its norm is NaN or inf) and Adam, so
checking them after the update catches every step's gradient without a check per step.
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..errors import ConfigError, TrainingDiverged
from . import checkpoint as ckpt_io


def nonfinite_names(named: dict[str, torch.Tensor]) -> list[str]:
    """The names of the tensors in `named` that hold a NaN or an infinity (one host sync for all of them)."""
    if not named:
        return []
    ok = torch.stack([torch.isfinite(t).all() for t in named.values()]).tolist()
    return [name for name, good in zip(named, ok) if not good]


class UpdateGuard:
    """The flat parameter and its Adam state from before an update, to check the update against and to put back.

    `flat`: the flat parameter (flat_params) of actor and critic; `optim`: the Adam over it."""

    def __init__(self, flat: torch.nn.Parameter, optim: torch.optim.Optimizer):
        self.flat, self.optim = flat, optim
        self._theta: torch.Tensor | None = None
        self._state: dict[str, torch.Tensor] = {}
        self._lr: list[float] = []

    def snapshot(self) -> None:
        """Copy the parameter, Adam's state and learning rates as they are now (before the update)."""
        self._theta = self.flat.detach().clone()
        self._state = {k: v.clone() for k, v in self.optim.state.get(self.flat, {}).items()}
        self._lr = [g["lr"] for g in self.optim.param_groups]

    def restore(self) -> None:
        """Put the snapshot back (the parameter in place: the modules' views see it)."""
        with torch.no_grad():
            self.flat.copy_(self._theta)
        if self._state:
            for k, v in self._state.items():
                self.optim.state[self.flat][k].copy_(v)
        else:
            self.optim.state.pop(self.flat, None)
        for g, lr in zip(self.optim.param_groups, self._lr):
            g["lr"] = lr

    def check(self, losses: torch.Tensor, loss_names: tuple[str, ...]) -> str | None:
        """After the update: what became non-finite, in words, or None. `losses`: (steps, n) logged outputs of every
        gradient step, columns named by `loss_names`. On a failure the snapshot is put back."""
        state = self.optim.state.get(self.flat, {})
        named = {"loss": losses, "parameters": self.flat.detach(),
                 **{f"Adam's {k}": v for k, v in state.items() if torch.is_tensor(v) and v.is_floating_point()}}
        bad = nonfinite_names(named)
        if not bad:
            return None
        if "loss" in bad:
            rows = (~torch.isfinite(losses)).any(1).nonzero()
            step = int(rows[0]) + 1
            cols = [loss_names[j] for j in (~torch.isfinite(losses[step - 1])).nonzero().flatten().tolist()]
            what = f"the minibatch loss terms ({', '.join(cols)}) at gradient step {step} of the update"
        else:  # finite losses, then a non-finite gradient or an overflowing step
            what = f"the gradient or the step after it (the {' and '.join(bad)} after the update)"
        self.restore()
        return what


def diverged(run_dir: str | Path, iteration: int, frames: int, what: str, lr: float) -> TrainingDiverged:
    """The error that ends a diverging run: one sentence naming the iteration and its frames, what became
    non-finite, the last checkpoint (left as it was) and how to continue with a smaller learning rate."""
    run_dir = Path(run_dir)
    smaller = f"{lr / 2:.3g}"
    try:
        last = ckpt_io.load(run_dir)
        ckpt_io.check_finite(last)
        tail = (f"the last checkpoint, {run_dir / ckpt_io.FILENAME} ({int(last['frames'])} frames), is left as it "
                f"was: continue with a smaller learning rate, e.g. python train.py resume={run_dir} ppo.lr={smaller}")
    except ConfigError:
        tail = (f"no checkpoint of this run was written before it: start it again with a smaller learning rate, "
                f"e.g. ppo.lr={smaller}")
    return TrainingDiverged(f"training diverged in iteration {iteration} (at {frames} frames): {what} became "
                            f"non-finite, so the run stopped without saving it; {tail}.")
