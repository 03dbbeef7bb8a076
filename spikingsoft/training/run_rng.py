"""Each training run of a batch draws its random numbers from its own seed: its initial networks, its action noise and
its minibatch order, though torch's samplers (`dist.sample()`, `torch.randperm`, `nn.init`) draw from torch's one
global generator.

A `RunRNG` holds a run's own copy of torch's global generator state (the CPU one, and CUDA's on a CUDA device) and
swaps it in while the run draws: `with rng: ...` sets the global state to the run's, and on leaving keeps what the
draws left as the run's state and puts the outer state back. A single run (K = 1) draws exactly what it drew from
`torch.manual_seed(seed)` before batches existed; run k of a batch draws what a single run of its seed draws. The
state is a few kB and is saved with each run's checkpoint, so a resumed run draws on where it stopped.
"""

from __future__ import annotations

import torch


class RunRNG:
    """A run's own torch RNG state, seeded with `seed`, swapped in while entered (module docstring)."""

    def __init__(self, seed: int, device: torch.device | str = "cpu"):
        self.cuda = torch.device(device).type == "cuda"
        outer = self._get()
        torch.manual_seed(int(seed))
        self.state = self._get()
        """(cpu ByteTensor, cuda ByteTensor or None): the run's generator state between draws."""
        self._set(outer)
        self._outer: list = []

    def _get(self):
        return torch.get_rng_state(), (torch.cuda.get_rng_state() if self.cuda else None)

    def _set(self, state) -> None:
        torch.set_rng_state(state[0])
        if self.cuda and state[1] is not None:
            torch.cuda.set_rng_state(state[1])

    def __enter__(self) -> "RunRNG":
        self._outer.append(self._get())
        self._set(self.state)
        return self

    def __exit__(self, *exc) -> None:
        self.state = self._get()
        self._set(self._outer.pop())

    def get_state(self) -> torch.Tensor:
        """The CPU generator state, as `torch.get_rng_state()` gives it (what checkpoints keep under rng.torch)."""
        return self.state[0]

    def set_state(self, cpu: torch.Tensor, cuda: torch.Tensor | None = None) -> None:
        self.state = (cpu.clone(), cuda.clone() if cuda is not None else self.state[1])
