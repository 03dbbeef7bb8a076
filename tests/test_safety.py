"""Safe to share, hard to break: a checkpoint is loaded as data, a diverging run stops with its last good
checkpoint, SB3's pickles are opened only when they are the run's own, one run folder has one writer."""

import hashlib
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from spikingsoft.errors import ConfigError
from spikingsoft.training import checkpoint as ckpt_io
from small_runs import SMALL
from spikingsoft.training.ppo import Trainer
from test_training import tiny_cfg

ROOT = Path(__file__).resolve().parent.parent


class RunsACommand:
    """Unpickling this object runs `touch <marker>` (what a malicious checkpoint would do with any command)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def crafted_checkpoint(folder: Path, marker: Path) -> Path:
    """A run folder whose checkpoint.pt is the shipped dts_3x3's plus one entry that runs a command when unpickled."""
    ck = torch.load(ROOT / "pretrained" / "dts_3x3" / "checkpoint.pt", weights_only=True)
    ck["extra"] = RunsACommand(marker)
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(ck, folder / "checkpoint.pt")
    return folder


def run(script: str, *args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, script, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout,
                          env=env)


def test_a_checkpoint_that_would_run_a_command_is_refused_everywhere(tmp_path):
    marker = tmp_path / "ran"
    run_dir = crafted_checkpoint(tmp_path / "run", marker)
    # the marker check is real: loading the file the old way runs the command
    torch.load(run_dir / "checkpoint.pt", weights_only=False)
    assert marker.exists()
    marker.unlink()
    from spikingsoft.pretrained import load_policy

    with pytest.raises(ConfigError, match=r"was not loaded: it names Python objects \(posix.system\) beyond the "
                                          "tensors and plain data"):
        load_policy(run_dir)
    r = run("evaluate.py", f"checkpoint={run_dir}", "episodes=2", "batch=2", f"hydra.run.dir={tmp_path / 'eval'}")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "was not loaded" in r.stderr and "could run code" in r.stderr
    r = run("train.py", f"resume={run_dir}", "ppo.total_frames=20000000", f"hydra.run.dir={tmp_path / 'out'}")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "was not loaded" in r.stderr
    assert not marker.exists()


def test_every_committed_and_shipped_checkpoint_loads_as_data():
    files = sorted([*ROOT.glob("pretrained/*/checkpoint.pt"), *ROOT.glob("results/**/*.pt")])
    assert len(files) >= 500  # 552 on 2026-12-25: the ppo=sb3 exports hold numpy arrays (safe_globals)
    for f in files:
        ck = ckpt_io.load(f)
        ckpt_io.check_finite(ck)
        assert ck["identity"]["snake"] in ("1x3", "3x3", "5x3", "3x6"), f


def test_damaged_file_is_not_taken_for_a_malicious_one(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(pickle.dumps({"a": 1})[:-3])
    with pytest.raises(ConfigError, match="cannot be read .*damaged"):
        ckpt_io.load(tmp_path)


def small_run(run_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    return run("train.py", *SMALL, "ppo.checkpoint_every=1", f"hydra.run.dir={run_dir}", *extra)


def test_a_diverging_run_stops_with_its_last_checkpoint_unchanged(tmp_path):
    run_dir = tmp_path / "run"
    Trainer(tiny_cfg(total=32), run_dir).train(progress=False)  # two iterations of 16 frames, a checkpoint each
    digest = hashlib.sha256((run_dir / "checkpoint.pt").read_bytes()).hexdigest()
    # a learning rate far too large: the first update of the resume turns the parameters non-finite
    r = run("train.py", f"resume={run_dir}", "ppo.total_frames=320", "ppo.lr=1e8")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: training diverged in iteration 3 (at 48 frames): ")
    assert "became non-finite, so the run stopped without saving it; the last checkpoint, " \
           f"{run_dir / 'checkpoint.pt'} (32 frames), is left as it was: continue with a smaller learning rate, " \
           f"e.g. python train.py resume={run_dir} ppo.lr=5e+07." in line
    assert hashlib.sha256((run_dir / "checkpoint.pt").read_bytes()).hexdigest() == digest
    ck = ckpt_io.load(run_dir)
    ckpt_io.check_finite(ck)
    assert ck["frames"] == 32 and not list(run_dir.glob(".*.tmp"))
    # the run continues from it with a gentler learning rate
    r = run("train.py", f"resume={run_dir}", "ppo.total_frames=48", "ppo.lr=1e-4")
    assert r.returncode == 0, r.stderr[-2000:]
    ck = ckpt_io.load(run_dir)
    assert ck["frames"] == 48 and ck["config"]["ppo"]["lr"] == 1e-4


def test_update_guard_puts_back_the_parameters_and_adam_state_of_a_nonfinite_update():
    from spikingsoft.training.diverge import UpdateGuard

    flat = torch.nn.Parameter(torch.arange(4.0))
    opt = torch.optim.Adam([flat], lr=0.1)
    flat.grad = torch.ones(4)
    opt.step()
    before = flat.detach().clone(), opt.state[flat]["exp_avg"].clone(), opt.state[flat]["step"].clone()
    guard = UpdateGuard(flat, opt)
    guard.snapshot()
    assert guard.check(torch.zeros(3, 2), ("a", "b")) is None
    flat.grad = torch.tensor([1.0, float("nan"), 1.0, 1.0])
    opt.step()
    losses = torch.tensor([[0.5, 0.1], [float("inf"), 0.2]])
    assert guard.check(losses, ("loss_objective", "kl")) == \
        "the minibatch loss terms (loss_objective) at gradient step 2 of the update"
    assert torch.equal(flat.detach(), before[0]) and torch.equal(opt.state[flat]["exp_avg"], before[1])
    assert torch.equal(opt.state[flat]["step"], before[2])
    flat.grad = torch.full((4,), float("nan"))
    opt.step()
    assert guard.check(torch.zeros(1, 2), ("a", "b")).startswith("the gradient or the step after it (the parameters")


def test_evaluate_refuses_a_policy_with_nonfinite_parameters(tmp_path):
    ck = torch.load(ROOT / "pretrained" / "dts_3x3" / "checkpoint.pt", weights_only=True)
    name = next(k for k, v in ck["actor"].items() if v.is_floating_point() and v.numel() > 1)
    ck["actor"][name] = torch.full_like(ck["actor"][name], float("nan"))
    (tmp_path / "run").mkdir()
    torch.save(ck, tmp_path / "run" / "checkpoint.pt")
    r = run("evaluate.py", f"checkpoint={tmp_path / 'run'}", "episodes=2", "batch=2",
            f"hydra.run.dir={tmp_path / 'eval'}")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"checkpoint '{tmp_path / 'run' / 'checkpoint.pt'}' holds non-finite policy values (in {name}): its " \
           "training diverged" in r.stderr
    assert not (tmp_path / "eval" / "table.md").exists()


def test_a_second_writer_is_refused_and_a_killed_holder_frees_the_folder(tmp_path):
    from spikingsoft.training.lock import RunLock, holder

    run_dir = tmp_path / "run"
    Trainer(tiny_cfg(total=16), run_dir).train(progress=False)
    ck_bytes = (run_dir / "checkpoint.pt").read_bytes()
    # a process that holds the run folder as a training does, until it is killed
    holder_proc = subprocess.Popen([sys.executable, "-c", "import sys, time; from spikingsoft.training.lock import "
                                    "RunLock; RunLock(sys.argv[1]).__enter__(); print('held', flush=True); "
                                    "time.sleep(600)", str(run_dir)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder_proc.stdout.readline().strip() == "held"
        before = sorted(str(p.relative_to(run_dir)) for p in run_dir.rglob("*"))
        assert holder(run_dir) == f"process {holder_proc.pid} on {os.uname().nodename}"
        for args in ([f"resume={run_dir}", "ppo.total_frames=32"], [*SMALL, f"hydra.run.dir={run_dir}"]):
            r = run("train.py", *args)
            assert r.returncode == 1 and "Traceback" not in r.stderr
            assert f"error: the run folder '{run_dir}' is in use by a training (process {holder_proc.pid} on " in \
                r.stderr
        with pytest.raises(ConfigError, match="is in use by a training"):
            RunLock(run_dir).__enter__()
        assert sorted(str(p.relative_to(run_dir)) for p in run_dir.rglob("*")) == before  # the refused runs wrote nothing
        assert (run_dir / "checkpoint.pt").read_bytes() == ck_bytes
    finally:
        holder_proc.kill()
        holder_proc.wait()
    deadline = time.time() + 10
    while holder(run_dir) is not None and time.time() < deadline:
        time.sleep(0.05)
    assert holder(run_dir) is None  # SIGKILL released it: nothing to clean up
    r = run("train.py", f"resume={run_dir}", "ppo.total_frames=32")
    assert r.returncode == 0 and f"resuming {run_dir} at iteration 1" in r.stdout, r.stderr[-2000:]


def test_resume_with_nothing_left_to_train_says_so(tmp_path):
    run_dir = tmp_path / "copy"
    run_dir.mkdir()
    (run_dir / "checkpoint.pt").write_bytes((ROOT / "pretrained" / "dts_3x3" / "checkpoint.pt").read_bytes())
    r = run("train.py", f"resume={run_dir}", "ppo.total_frames=1")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    frames = ckpt_io.load(run_dir)["frames"]
    assert r.stdout.strip().splitlines()[-1] == (
        f"nothing is left to train: {run_dir} has trained {frames} frames, as many as ppo.total_frames=1 asks (to "
        f"train it longer: python train.py resume={run_dir} ppo.total_frames=N, N > {frames})")


def test_a_crafted_sb3_sidecar_is_refused_at_resume(tmp_path):
    pytest.importorskip("stable_baselines3")
    from spikingsoft.training.run import make_trainer
    from test_sb3_trainer import tiny_cfg

    make_trainer(tiny_cfg(total=12), tmp_path).train(progress=False)
    ck = ckpt_io.load(tmp_path)
    assert set(ck["sidecars"]) == {"sb3_model.zip", "vecnormalize.pkl"}
    marker = tmp_path / "ran"
    (tmp_path / "vecnormalize.pkl").write_bytes(pickle.dumps(RunsACommand(marker)))
    with pytest.raises(ConfigError, match=r"vecnormalize.pkl' is not the file this run's checkpoint was written "
                                          r"with \(its SHA-256 differs\)"):
        make_trainer(ck["config"], tmp_path, resume=ck)
    assert not marker.exists()
    del ck["sidecars"]  # a checkpoint written before the digests were: its pickles are not opened either
    with pytest.raises(ConfigError, match="records no digests of sb3_model.zip and vecnormalize.pkl"):
        make_trainer(ck["config"], tmp_path, resume=ck)
    assert not marker.exists()
