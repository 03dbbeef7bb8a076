"""Hand-run checks of what the default training reaches (`pytest -m slow`, about 30-45 minutes on 2 cores).

They run the commands a user runs, `train.py` then `evaluate.py`, at the default settings (dts 3x3, ppo=torchrl),
and read the evaluation back from metrics.json.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_default_training_beats_random_actions_by_far(tmp_path):
    run = tmp_path / "run"
    subprocess.run([sys.executable, "train.py", "ppo.total_frames=3000000", f"hydra.run.dir={run}"], cwd=ROOT,
                   check=True, stdout=subprocess.DEVNULL)
    ev = tmp_path / "eval"
    subprocess.run([sys.executable, "evaluate.py", f"checkpoint={run}", "episodes=1000", f"hydra.run.dir={ev}"],
                   cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    m = json.loads((ev / "metrics.json").read_text())["runs"][0]["metrics"]
    # measured at L = 3 (2026-12-16, ppo=sb3, seed 0, 3.0e6 frames): success 58.5% (the TorchRL recipe of
    # 2026-12-14, now ppo=tanh_normal, 3.1e6 frames: 33.9%, total reward -2835); random actions on the same 1000
    # targets: 3.8%, -11700. At L = 6, ppo=sb3 reached 80.8-85.6% at 3e6 frames (results/table1/ppo_sb3/)
    assert m["success_rate"] >= 0.2, m
    assert m["total_reward_mean"] > -5000, m
