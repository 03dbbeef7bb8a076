"""PPO training on TorchRL's pieces: networks, checkpoints, the training loop and its curves."""
