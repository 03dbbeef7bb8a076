"""Shared by the entry points: refuse unknown config-group choices in one sentence, before Hydra composes, and
read the overrides a command line gave."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# Idle OpenMP threads sleep instead of spinning: with training and evaluation sharing the cores, spinning threads
# steal the cores the other job computes on (set before torch loads its OpenMP runtime; the environment wins).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

CONF = Path(__file__).resolve().parent.parent / "conf"
GROUP_HINTS = {
    "snake": " (any other size: snake=3x3 snake.segments=M snake.nodes=N)",
}


def choices(group: str, conf: Path = CONF) -> list[str]:
    """The options of a config group, e.g. choices('controller') -> ['cpg', 'dts', 'torque']."""
    names = sorted(p.stem for p in (conf / group).glob("*.yaml"))
    return [n for n in names if n != "physics"]


def explicit_overrides() -> dict[str, str]:
    """The key=value overrides given on this command line (empty outside Hydra)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        items = HydraConfig.get().overrides.task
    except Exception:
        return {}
    out = {}
    for item in items:
        if "=" in item:
            k, v = item.split("=", 1)
            out[k.lstrip("+~")] = v
    return out


def check_group_overrides(argv: list[str], conf: Path = CONF) -> str | None:
    """The first `group=value` override naming an option that does not exist, as a one-sentence error."""
    for arg in argv:
        if "=" not in arg or arg.startswith(("-", "+", "~", "hydra")):
            continue
        key, value = arg.split("=", 1)
        if "." in key or not (conf / key).is_dir():
            continue
        ok = choices(key, conf)
        for v in value.split(","):
            if v not in ok:
                return f"{key}={v} is not a known {key}; accepted: {', '.join(ok)}{GROUP_HINTS.get(key, '')}."
    return None


_JOBLIB = ("hydra_plugins.hydra_joblib_launcher", "pip install -e '.[test]' (hydra-joblib-launcher)")
_SUBMITIT = ("hydra_plugins.hydra_submitit_launcher", "pip install -e '.[cluster]' (hydra-submitit-launcher)")
LAUNCHER_PLUGINS = {  # hydra/launcher choice -> (plugin module, how to install it)
    "local": _JOBLIB, "joblib": _JOBLIB, "slurm": _SUBMITIT, "submitit_slurm": _SUBMITIT, "submitit_local": _SUBMITIT,
}


def check_launcher(argv: list[str]) -> str | None:
    """`hydra/launcher=X` whose optional plugin is not installed, as a one-sentence error."""
    import importlib.util

    for arg in argv:
        if arg.startswith("hydra/launcher="):
            name = arg.split("=", 1)[1]
            module, how = LAUNCHER_PLUGINS.get(name, (None, ""))
            if module and importlib.util.find_spec(module) is None:
                return f"hydra/launcher={name} needs an optional plugin that is not installed; install it with {how}."
    return None


def unwritable(folder: str | Path) -> str | None:
    """Why `folder` cannot be created and written (the OS's reason, e.g. 'Permission denied'), or None if it can.

    The probe file is unique to this call: runs started together (two nohup jobs, a multirun's workers) share
    ./outputs, and a shared probe name let one run delete the other's probe under it.
    """
    import tempfile

    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write_test_"):
            pass
    except OSError as e:
        return e.strerror or str(e)
    return None


def check_output_dir(argv: list[str]) -> str | None:
    """Hydra creates its run folder before our code runs: test it first (a literal hydra.run.dir / sweep.dir, or
    ./outputs and ./multirun) so an unwritable folder gets one sentence instead of Hydra's traceback."""
    wanted = [a.split("=", 1)[1] for a in argv if a.startswith(("hydra.run.dir=", "hydra.sweep.dir="))]
    folders = [w for w in wanted if "${" not in w] or (["multirun"] if "-m" in argv or "--multirun" in argv
                                                       else ["outputs"])
    for folder in folders:
        reason = unwritable(folder)
        if reason:
            return (f"the output folder {folder!r} cannot be written ({reason}); choose another with "
                    "hydra.run.dir=... (or hydra.sweep.dir=... for -m).")
    return None


def check_run_dir_free(argv: list[str]) -> str | None:
    """A literal hydra.run.dir that a training is writing into (training.lock), as the one-sentence refusal: Hydra
    would write its .hydra/ files and log there before our code could refuse."""
    from .training.lock import holder, refusal

    for a in argv:
        if a.startswith("hydra.run.dir=") and "${" not in a:
            folder = a.split("=", 1)[1]
            owner = holder(folder)
            if owner:
                return refusal(folder, owner)
    return None


def guard_argv(training: bool = False) -> None:
    """Exit with a one-sentence error if the command line names an unknown group option or an unwritable folder (and,
    for `training`, a run folder another training holds)."""
    if any(a in ("--help", "-h", "--cfg", "-c", "--info", "--hydra-help") for a in sys.argv[1:]):
        return
    argv = sys.argv[1:]
    msg = check_group_overrides(argv) or check_launcher(argv) or check_output_dir(argv) or (
        check_run_dir_free(argv) if training else None)
    if msg:
        sys.exit(f"error: {msg}")


def hydra_entry(config_name: str, run) -> None:
    """Run `run(cfg, output_dir)` under Hydra with the project's configs; a ConfigError exits with its sentence.

    The thin entry points (train.py, evaluate.py, drive.py) are this call.
    """
    import hydra
    from hydra.core.hydra_config import HydraConfig

    from .errors import USER_ERRORS

    @hydra.main(config_path=str(CONF), config_name=config_name, version_base="1.3")
    def main(cfg) -> None:
        try:
            run(cfg, Path(HydraConfig.get().runtime.output_dir))
        except USER_ERRORS as e:
            sys.exit(f"error: {e}")

    guard_argv(training=config_name == "config")
    main()
