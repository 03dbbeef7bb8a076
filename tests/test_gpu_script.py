"""benchmarks/gpu.sh's CPU fallback: the batched-training benchmark's path at a small size, what a machine
without CUDA (CI) can run of the GPU check."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_gpu_script_cpu_check_times_a_batch_of_one_and_of_two():
    env = {**os.environ, "PY": sys.executable}
    out = subprocess.run(["bash", "benchmarks/gpu.sh", "--cpu-check"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = re.findall(r"^K=(\d+)\s+(\d+) snakes\s+(\d+) frames/s .* per iteration of (\d+) frames", out.stdout, re.M)
    # K runs of 8 snakes x 16 steps: K x 8 snakes, K x 128 frames per iteration, a positive rate
    assert [(int(k), int(s), int(f)) for k, s, _, f in rows] == [(1, 8, 128), (2, 16, 256)], out.stdout
    assert all(int(r) > 0 for _, _, r, _ in rows)
    ratio = re.search(r"^batch_2_vs_1: (\d+\.\d+)$", out.stdout, re.M)
    assert ratio and float(ratio.group(1)) > 0, out.stdout


def _spin_env(extra: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")} | extra
    code = "import os, spikingsoft, torch; print(os.environ.get('GOMP_SPINCOUNT'), os.environ.get('OMP_WAIT_POLICY'))"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                          timeout=120).stdout.split()


def test_importing_spikingsoft_pins_libgomps_default_spin_unless_the_user_set_one():
    # libgomp's default spin (300,000), not its throttled one, which made a launcher's batched update 3x slower
    assert _spin_env({}) == ["300000", "None"]
    assert _spin_env({"GOMP_SPINCOUNT": "1000"}) == ["1000", "None"]
    assert _spin_env({"OMP_WAIT_POLICY": "PASSIVE"}) == ["None", "PASSIVE"]
