"""SpikingSoft: a batched PyTorch soft snake, spiking-neuron controllers and a TorchRL PPO pipeline."""

__version__ = "0.1.0"
