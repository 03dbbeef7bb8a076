"""K runs' tensors of one name stacked into one (K, ...) tensor for a vmapped call, stacked again only when one of
them changed.

The collector's policy and the critics (`blocks.StackedNets`) and the gradient step's buffers (`sgd_step.StackedStep`)
read the runs' parameters and buffers as stacks, many times between the few moments they change (the update and the
normalisers write them once per iteration; the policy is called at every env step). A change shows in a tensor's
version counter (an in-place write) or its data pointer (new storage). A parameter whose `.data` was made a view of
another tensor (`sgd_step.stack_runs`) keeps a version counter of its own, so an in-place write through that tensor
shows only in that tensor's counter: pass it as `watch`.
"""

from __future__ import annotations

import torch


class RunStack:
    """named: name -> the K runs' tensors of that name (one shape each); calling it -> name -> (K, ...) their stack,
    a copy made again only when a tensor of `named` or of `watch` changed in place or was given new storage since
    the last call."""

    def __init__(self, named: dict[str, list[torch.Tensor]], watch: tuple[torch.Tensor, ...] = ()):
        self._named = named
        self._tensors = tuple(t for ts in named.values() for t in ts) + tuple(watch)
        self._versions: tuple = ()
        self._stack: dict[str, torch.Tensor] = {}

    def __call__(self) -> dict[str, torch.Tensor]:
        versions = tuple(t._version for t in self._tensors) + tuple(t.data_ptr() for t in self._tensors)
        if versions != self._versions:
            self._stack = {name: torch.stack(ts) for name, ts in self._named.items()}
            self._versions = versions
        return self._stack
