"""SpikingSoft: a batched PyTorch soft snake, spiking-neuron controllers and a TorchRL PPO pipeline."""

import os

# GNU OpenMP (torch's CPU threads) lets a worker spin this many times on a barrier before it sleeps. Without the
# variable, libgomp sometimes picks its short "throttled" spin (1,000), and then a batch of runs' compiled gradient
# steps, about a hundred small parallel regions each, wait on the kernel to wake the other thread: 6.5 s against
# 2.0 s per update of five 3x3 runs on a 2-core AMD EPYC (python train.py -m hydra/launcher=batched seed=0,1,2,3,4
# threads=2; the same update in a plain script did not throttle). 300,000 is libgomp's own default spin. It must be
# set before torch loads libgomp: this package is imported first by train.py, evaluate.py and drive.py; a user who
# imports torch before spikingsoft, or sets GOMP_SPINCOUNT or OMP_WAIT_POLICY, keeps theirs.
if "OMP_WAIT_POLICY" not in os.environ:
    os.environ.setdefault("GOMP_SPINCOUNT", "300000")

__version__ = "0.1.0"
