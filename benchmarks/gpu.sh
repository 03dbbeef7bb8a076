#!/usr/bin/env bash
# Training frames/s of batches of K = 1, 8 and 64 dts 3x3 runs (64 snakes each) on one GPU, in under 10 minutes:
#   bash benchmarks/gpu.sh                 # on a machine with CUDA; save its output under results/throughput/
#   bash benchmarks/gpu.sh --cpu-check     # the same path on the CPU at a small size (10 s): what CI runs (tests/test_gpu_script.py)
# Needs the project's .venv (make setup) with a CUDA build of torch on the GPU machine.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
if [[ "${1:-}" == "--cpu-check" ]] || ! "$PY" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)"; then
    [[ "${1:-}" == "--cpu-check" ]] || echo "no CUDA device: running the CPU check instead"
    exec timeout 300 "$PY" benchmarks/batch_throughput.py --runs 1 2 --iterations 1 --warmup 1 device=cpu \
        num_envs=8 ppo.steps_per_env=16 ppo.compile=false threads=2
fi
"$PY" -c "import torch; print(torch.cuda.get_device_name(), torch.version.cuda)"
timeout 570 "$PY" benchmarks/batch_throughput.py --runs 1 8 64 --iterations 2 --warmup 1 device=cuda threads=4
