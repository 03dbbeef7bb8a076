"""All trainable tensors of the actor and critic as views of one flat parameter, so that Adam, the gradient clip and
zeroing the gradients are one tensor operation each instead of one per layer.

With 2x64 networks a minibatch of 64 costs little arithmetic, and the per-tensor work of the optimiser step
(Python and dispatch for 13 tensors) was a quarter of a gradient step on a 2-core CPU. The arithmetic is the same:
Adam is elementwise, the clip uses the norm over all gradients either way.
"""

from __future__ import annotations

import torch
from torch import nn


def flatten_parameters(params: list[nn.Parameter]) -> nn.Parameter:
    """Return one flat Parameter holding `params` (which become views of it) and give it a zeroed `.grad` of which
    each param's `.grad` is a view; backward accumulates into those views in place.

    Zero the gradients with `flat.grad.zero_()` (never `set_to_none`, which would cut the views loose). Loading a
    state_dict into the modules afterwards copies into the views, so it updates the flat parameter."""
    params = list(dict.fromkeys(params))  # a tensor shared by two modules once
    if len({p.dtype for p in params}) != 1 or len({p.device for p in params}) != 1:
        raise ValueError("flatten_parameters needs parameters of one dtype and device")
    flat = nn.Parameter(torch.cat([p.detach().reshape(-1) for p in params]))
    flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat.data[offset:offset + n].view_as(p)
        p.grad = flat.grad[offset:offset + n].view_as(p)
        offset += n
    return flat
