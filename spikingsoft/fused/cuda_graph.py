"""The inner loop of one env step on CUDA, captured once as a CUDA graph and replayed every step.

On a GPU the per-substep cost is kernel launches, not arithmetic: an env step is 500 calls of the compiled
`control_substep`, each a few Triton kernels. `GraphedLoop` captures all of them once (after a warm-up on a side
stream, which also compiles) into one `torch.cuda.CUDAGraph`; each env step then copies its inputs into the
graph's static tensors, replays, and clones the outputs. The substep function, and so the results, are the torch
path's own (within the round-off of the compiled kernels).

Not measured on a GPU by us yet (no GPU was available to this project when it was written): `tests/test_cuda_graph.py`
checks it against the eager torch loop where CUDA is present, and checks the static-buffer handling on any machine
with a stand-in graph that re-runs the captured function.
"""

from __future__ import annotations

from typing import Callable

import torch
from torch.utils._pytree import tree_map


def _clone(tree):
    return tree_map(lambda t: t.clone() if isinstance(t, torch.Tensor) else t, tree)


def _copy_into(dst, src) -> None:
    flat_dst, flat_src = [], []
    tree_map(lambda t: flat_dst.append(t), dst)
    tree_map(lambda t: flat_src.append(t), src)
    if len(flat_dst) != len(flat_src):
        raise ValueError("the inputs changed structure since the graph was captured")
    for d, s in zip(flat_dst, flat_src):
        if isinstance(d, torch.Tensor):
            if d.shape != s.shape or d.dtype != s.dtype:
                raise ValueError(f"an input changed from {tuple(d.shape)} {d.dtype} to {tuple(s.shape)} {s.dtype} "
                                 "since the graph was captured")
            d.copy_(s)


class CudaGraphCapture:
    """`torch.cuda.CUDAGraph` behind the two calls GraphedLoop needs."""

    def __init__(self):
        self.graph = torch.cuda.CUDAGraph()

    def capture(self, fn: Callable, warmup: int = 2):
        side = torch.cuda.Stream()
        side.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(side):
            for _ in range(warmup):  # compiles and allocates outside the capture
                fn()
        torch.cuda.current_stream().wait_stream(side)
        with torch.cuda.graph(self.graph):
            out = fn()
        return out

    def replay(self) -> None:
        self.graph.replay()


class GraphedLoop:
    """`substeps` calls of `step(ls, prep, target)` (e.g. the compiled control_substep with its constants bound)
    as one replayable graph. `run` has FusedLoop's signature, so the task uses either the same way."""

    def __init__(self, step: Callable, capture_factory: Callable = CudaGraphCapture):
        self.step = step
        self.capture_factory = capture_factory
        self._graph = None
        self._substeps = None
        self._static_in = None
        self._static_out = None

    def _loop(self, ls, prep, target, k: int):
        for _ in range(k):
            ls = self.step(ls, prep, target)
        return ls

    def run(self, ls, prep, target, substeps: int):
        """The LoopState after `substeps` substeps; inputs untouched, outputs new tensors."""
        if self._graph is None or self._substeps != substeps:
            self._static_in = _clone((ls, tuple(prep), target))
            self._graph = self.capture_factory()
            self._substeps = substeps
            self._static_out = self._graph.capture(lambda: self._loop(*self._static_in, substeps))
        _copy_into(self._static_in, (ls, tuple(prep), target))
        self._graph.replay()
        return _clone(self._static_out)
