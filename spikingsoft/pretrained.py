"""Trained policies shipped with the project (`pretrained/<name>/checkpoint.pt`, listed in `pretrained/INDEX.md`),
and a loader that turns any checkpoint into a plain callable policy, for the gymnasium adapter or your own loop.

    from spikingsoft.pretrained import load_policy
    policy = load_policy("dts_3x3")            # a shipped name, a run folder or a checkpoint.pt
    action = policy(obs)                       # obs (B, obs_dim) numpy or torch -> action (B, action_dim), same kind

The policy is the actor's deterministic action (the Gaussian's mean; the TanhNormal's mode for `ppo=tanh_normal`
runs), as `evaluate.py` plays it; the checkpoint's observation normaliser is part of it.

Maintainers ship a run and update the index, or play the shipped policies' 8-episode checks again after a change of
the kernel's arithmetic (`fused.build.ARITHMETIC`; tests/test_pretrained.py asks for it):

    python -m spikingsoft.pretrained NAME RUN EVALUATION/metrics.json --command "python train.py ..."
    python -m spikingsoft.pretrained --recheck NAME [NAME ...]
    python -m spikingsoft.pretrained --remove NAME [NAME ...]   # no longer shipped: folder and index entry go
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from .controllers import method_settings, settings_text
from .errors import USER_ERRORS, ConfigError
from .files import write_text
from .training import checkpoint as ckpt_io

REPOSITORY = Path(__file__).resolve().parent.parent
"""The repository's root, where evaluate.py is."""
PRETRAINED = REPOSITORY / "pretrained"
"""The shipped policies' folder (in the repository, beside `spikingsoft/`)."""


def shipped() -> list[str]:
    """Names of the shipped policies (folders of `pretrained/` holding a checkpoint.pt)."""
    if not PRETRAINED.is_dir():
        return []
    return sorted(p.parent.name for p in PRETRAINED.glob(f"*/{ckpt_io.FILENAME}"))


def resolve(name: str | Path) -> Path:
    """A shipped name (e.g. 'dts_3x3'), a run folder or a checkpoint file -> the checkpoint file."""
    p = Path(name).expanduser()
    if not p.exists() and (PRETRAINED / str(name)).is_dir():
        p = PRETRAINED / str(name)
    if not p.exists():
        names = ", ".join(shipped()) or "none"
        raise ConfigError(f"no policy named {str(name)!r}: give a run folder, a checkpoint.pt or a shipped name "
                          f"({names}).")
    return ckpt_io.resolve(p)


def load_policy(name: str | Path, device: str = "cpu") -> Callable:
    """The deterministic policy of a checkpoint as `policy(obs) -> action` (numpy in, numpy out; or torch)."""
    from .config import build_task
    from .evaluation import checkpoint_policy

    ck = ckpt_io.load(resolve(name), map_location=device)
    cfg = ck["config"]
    task = build_task({**cfg, "device": device}, num_envs=1)
    act = checkpoint_policy(task, ck)

    def policy(obs):
        as_numpy = isinstance(obs, np.ndarray)
        x = torch.as_tensor(obs, dtype=task.dtype, device=device)
        if x.ndim != 2 or x.shape[1] != task.obs_dim:
            raise ValueError(f"observations must be (batch, {task.obs_dim}), got {tuple(x.shape)}")
        a = act(x)
        return a.cpu().numpy().astype(np.float32) if as_numpy else a

    policy.identity = ck["identity"]
    policy.config = cfg
    return policy


# --- shipping a policy (maintainers) ---------------------------------------------------------------------------

INDEX_JSON = PRETRAINED / "index.json"
INDEX_MD = PRETRAINED / "INDEX.md"
CHECK_EPISODES = 8
"""The index keeps the outcomes of this many episodes (eval_seed 2024) for the test that re-evaluates each policy."""


def _trainer(ck: dict) -> str:
    """Who trained a checkpoint, for the index: train.py (TorchRL), train.py ppo=sb3, or SB3 through the earlier
    benchmarks/sb3_compare.py."""
    if ck.get("trainer") == "sb3":
        return "train.py ppo=sb3"
    return "Stable-Baselines3 PPO" if ck.get("policy_format") == "sb3" else "train.py"


def _evaluation_of(src: Path, ck: dict, evaluation: Path) -> dict:
    """The metrics of checkpoint `src` in `evaluation`: evaluate.py's metrics.json (its one run, or the run whose
    checkpoint is `src`) or a results run's metrics.json (results/collect.py: one run's entry). ConfigError when
    the file is not such a file, or is the evaluation of another checkpoint (other frames)."""
    import json

    try:
        summary = json.loads(evaluation.read_text())
    except (OSError, ValueError) as e:
        raise ConfigError(f"cannot read the evaluation {str(evaluation)!r} ({e}); give the metrics.json evaluate.py "
                          "wrote for this run.") from None
    entries = summary.get("runs", [summary]) if isinstance(summary, dict) else []
    entries = [e for e in entries if isinstance(e, dict) and isinstance(e.get("metrics"), dict)]
    if not entries:
        raise ConfigError(f"{evaluation} holds no run's metrics; give the metrics.json evaluate.py wrote for this run.")
    if len(entries) > 1:
        same = lambda c: src.resolve() in (Path(c).resolve(), (Path(c) / ckpt_io.FILENAME).resolve())  # noqa: E731
        mine = [e for e in entries if e.get("checkpoint") and same(e["checkpoint"])]
        if len(mine) != 1:
            raise ConfigError(f"{evaluation} holds {len(entries)} runs; give the metrics.json of this run's evaluation.")
        entries = mine
    e = entries[0]
    if "frames" in e and int(e["frames"]) != int(ck["frames"]):
        raise ConfigError(f"{evaluation} is the evaluation of a checkpoint at {int(e['frames'])} frames, not of "
                          f"{src} ({int(ck['frames'])} frames).")
    return e["metrics"]


def read_index() -> dict:
    """The shipped policies' index (`pretrained/index.json`), {} before the first is shipped."""
    import json

    return json.loads(INDEX_JSON.read_text()) if INDEX_JSON.exists() else {}


def write_index(index: dict) -> None:
    """Write the shipped policies' index: `pretrained/index.json` (what the tests check) and `INDEX.md` (its table)."""
    import json

    write_text(INDEX_JSON, json.dumps(index, indent=1, sort_keys=True) + "\n")
    lines = ["# Shipped policies", "",
             "Each is the best seed of its configuration, evaluated on the 1000 fixed targets (eval_seed 2024, "
             "50 s, deterministic policy). Use `evaluate.py checkpoint=pretrained/NAME` or "
             "`spikingsoft.pretrained.load_policy(\"NAME\")`.", "",
             "| name | what | frames | success | game time (s) | total reward | command |", "|---|---|---|---|---|---|---|"]
    for k, e in sorted(index.items()):
        by = f", {e['trainer']}" if e.get("trainer", "train.py") != "train.py" else ""
        settings = settings_text(e.get("method_settings", {}))
        lines.append(f"| `{k}` | {e['controller']}{settings} {e['snake']} (L = {e['length']:g} m), seed {e['seed']}{by} | {e['frames']:.2e} | "
                     f"{e['success']:.1%} | {e['game_time']:.1f} | {e['total_reward']:.0f} | `{e['command']}` |")
    write_text(INDEX_MD, "\n".join(lines) + "\n")


def add(name: str, run: str | Path, evaluation: str | Path, command: str) -> dict:
    """Ship `run`'s checkpoint as pretrained/<name>/checkpoint.pt with its 1000-target evaluation
    (`evaluation`: the metrics.json evaluate.py wrote for it) and the training command, then rewrite the index.

    The small check the tests repeat (CHECK_EPISODES episodes of eval_seed 2024) is run here and stored.
    """
    import shutil

    src = ckpt_io.resolve(run)
    ck = ckpt_io.load(src)
    m = _evaluation_of(src, ck, Path(evaluation))
    dst = PRETRAINED / name / ckpt_io.FILENAME
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dst)
    check = _check(dst)
    index = read_index()
    ident = ck["identity"]
    index[name] = {
        "controller": ident["controller"], "method_settings": method_settings(ck["config"]["controller"]),
        "snake": ident["snake"], "seed": ck["config"].get("seed", 0),
        "length": float(ck["config"]["snake"]["length"]),
        "frames": int(ck["frames"]), "episodes": int(m["episodes"]), "eval_seed": 2024,
        "success": m["success_rate"], "game_time": m["game_time_mean"], "total_reward": m["total_reward_mean"],
        "silence": m["silence_rate"], "command": command, "trainer": _trainer(ck), **check,
    }
    write_index(index)
    return index[name]


def _check(checkpoint: Path) -> dict:
    """The small check the tests repeat: the outcomes of CHECK_EPISODES episodes of eval_seed 2024, with the
    run's label and the arithmetic they were played with (TargetReaching.physics)."""
    import json
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        subprocess.run([sys.executable, str(REPOSITORY / "evaluate.py"), f"checkpoint={checkpoint}",
                        f"episodes={CHECK_EPISODES}", f"batch={CHECK_EPISODES}", "eval_seed=2024", "threads=1",
                        f"hydra.run.dir={d}"], check=True, cwd=REPOSITORY, capture_output=True)
        run = json.loads((Path(d) / "metrics.json").read_text())["runs"][0]
        rows = (Path(d) / f"episodes_{run['label']}.csv").read_text().splitlines()[1:]
    return {"label": run["label"], "first_episodes": [int(r.split(",")[3]) for r in rows], "physics": run["physics"]}


def _index_naming(name: str) -> dict:
    """The shipped policies' index, which must list `name` (else ConfigError, in one sentence)."""
    index = read_index()
    if name not in index:
        raise ConfigError(f"{name!r} is not a shipped policy; shipped: {', '.join(sorted(index))}")
    return index


def recheck(name: str) -> dict:
    """Play a shipped policy's check again under today's kernel arithmetic and store its outcomes (after a change of
    `fused.build.ARITHMETIC`; the index's 1000-target figures stay those of its evaluation)."""
    index = _index_naming(name)
    index[name].update(_check(PRETRAINED / name / ckpt_io.FILENAME))
    write_index(index)
    return index[name]


def remove(name: str) -> None:
    """Stop shipping `name`: delete pretrained/<name>/ and its index entry (a policy no table uses any more)."""
    import shutil

    index = _index_naming(name)
    del index[name]
    write_index(index)
    shutil.rmtree(PRETRAINED / name, ignore_errors=True)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m spikingsoft.pretrained",
        description="Ship a trained run as pretrained/NAME and update the index (NAME RUN EVALUATION --command ...), "
                    "or play shipped policies' 8-episode checks again after a change of the kernel's arithmetic "
                    "(--recheck NAME ...), or stop shipping policies (--remove NAME ...).")
    ap.add_argument("name", nargs="+", help="the policy's name (--recheck, --remove: one or more shipped names)")
    what = ap.add_mutually_exclusive_group()
    what.add_argument("--recheck", action="store_true", help="play the named shipped policies' checks again")
    what.add_argument("--remove", action="store_true", help="delete the named shipped policies and their index entries")
    ap.add_argument("--command", help="the command that trained the run (to ship one)")
    a = ap.parse_args()
    try:
        if a.recheck:
            for name in a.name:
                print(name, recheck(name))
        elif a.remove:
            for name in a.name:
                remove(name)
                print(f"removed pretrained/{name}")
        else:
            if len(a.name) != 3 or not a.command:
                ap.error("to ship a run: NAME RUN EVALUATION --command COMMAND (RUN: the run folder or "
                         "checkpoint.pt; EVALUATION: the metrics.json of its 1000-episode evaluation)")
            print(add(*a.name, a.command))
    except USER_ERRORS as e:  # a user's mistake or a failed write: its sentence, no traceback
        raise SystemExit(f"error: {e}") from None
