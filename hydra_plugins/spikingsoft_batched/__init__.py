"""Hydra launcher `batched` (conf/hydra/launcher/batched.yaml): a sweep's jobs that differ only in their seed train as
one batch in one process (spikingsoft.training.run.train_runs)."""
