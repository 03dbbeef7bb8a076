"""Compiled substep: `torch.compile` fuses one guarded substep into a single C++ (CPU) or Triton (CUDA) kernel.

Compile one substep, loop in Python (compiling the 500-substep loop would unroll it). The batch dimension is
dynamic, so one compilation serves every batch size >= 2 of a dtype; it takes 20-60 s the first time and is
cached on disk by inductor afterwards.
"""

from __future__ import annotations

import functools
import logging
from typing import Callable

from .stepper import guarded_substep

log = logging.getLogger(__name__)


@functools.cache
def compiled(fn: Callable = guarded_substep) -> Callable:
    """`fn` compiled with a dynamic batch dimension (cached per function)."""
    import torch

    return torch.compile(fn, dynamic=True)


def maybe_compiled(fn: Callable = guarded_substep, enable: bool = True) -> Callable:
    """`compiled(fn)` when enabled, else `fn` itself (eager)."""
    return compiled(fn) if enable else fn
