"""Compiled substep: `torch.compile` fuses one guarded substep into a single C++ (CPU) or Triton (CUDA) kernel.

Compile one substep, loop in Python (compiling the 500-substep loop would unroll it). Shapes start static: a
training run keeps one batch size, and a static batch gives the fastest kernel; a second batch size in the same
process makes torch recompile once with a dynamic batch dimension. The C++ wrapper (`cpp_wrapper`) cuts the
per-call overhead from ~230 µs to ~70 µs, which is most of the cost below B ≈ 256. A compilation takes 10-60 s
the first time and is cached on disk by inductor afterwards.

Measured on 2 cores, float32, rod-substeps/s (B = 256 / 1024 / 4096): dynamic batch + Python wrapper
0.65e6 / 1.2e6 / 1.4e6; static batch + C++ wrapper 1.15e6 / 1.7e6 / 2.0e6.
"""

from __future__ import annotations

import logging
from typing import Callable

from .stepper import guarded_substep

log = logging.getLogger(__name__)


def compiled(fn: Callable = guarded_substep, device: str = "cpu") -> Callable:
    """`fn` compiled for tensors on `device`; the C++ wrapper on CPU only (measured there; CUDA keeps inductor's
    default Python wrapper, untested on a GPU with the C++ one)."""
    import torch

    cpu = torch.device(device).type == "cpu"
    return torch.compile(fn, options={"cpp_wrapper": True} if cpu else None)


def maybe_compiled(fn: Callable = guarded_substep, enable: bool = True, device: str = "cpu") -> Callable:
    """`compiled(fn, device)` when enabled, else `fn` itself (eager)."""
    return compiled(fn, device) if enable else fn
