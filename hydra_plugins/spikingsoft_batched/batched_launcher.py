"""A Hydra launcher that trains a sweep's runs of one configuration as one batch: `python train.py -m
hydra/launcher=batched seed=0,1,2,3,4` is one process training five seeds together, and `-m snake=1x3,3x3
seed=0,1,2,3,4` is one process per snake size.

The sweeper expands the sweep into jobs as usual; this launcher groups the jobs whose overrides differ only in the
keys of `batch_keys` (seed, ppo.lr, resume), sets each job up as Hydra does (its own folder under the sweep folder,
with `.hydra/`; its config composed and resolved), and then trains each group with
`spikingsoft.training.run.train_runs`: in this process one group after another (`backend: local`), or one job per
group through submitit (`backend: submitit_local` runs it in a local subprocess, `backend: slurm` submits one SLURM
job per group with the `slurm` settings). Every job's folder is an ordinary run folder.

(No `from __future__ import annotations` here: Hydra's plugin scan imports this module outside sys.modules, where
dataclasses cannot resolve string annotations; OmegaConf reads the config's typing annotations.)
"""

import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.core.utils import JobReturn, JobStatus, configure_log, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, open_dict

log = logging.getLogger(__name__)

BACKENDS = ("local", "submitit_local", "slurm")


@dataclass
class BatchedLauncherConf:
    _target_: str = "hydra_plugins.spikingsoft_batched.batched_launcher.BatchedLauncher"
    backend: str = "local"
    """local: every group in this process, one after another; submitit_local: one local subprocess per group;
    slurm: one SLURM job per group (needs the cluster extra: submitit)."""
    batch_keys: List[str] = field(default_factory=lambda: ["seed", "ppo.lr", "resume"])
    """Override keys the jobs of one group may differ in."""
    submitit_folder: str = "${hydra.sweep.dir}/.submitit/%j"
    timeout_min: int = 720
    cpus_per_task: int = 2
    gpus_per_node: int = 0
    mem_gb: int = 16
    partition: Optional[str] = None
    name: str = "spikingsoft"
    additional_parameters: Dict[str, Any] = field(default_factory=dict)
    """Other sbatch settings, passed to submitit as slurm_additional_parameters."""


ConfigStore.instance().store(group="hydra/launcher", name="spikingsoft_batched", node=BatchedLauncherConf,
                             provider="spikingsoft")


def group_key(overrides: Sequence[str], batch_keys: Sequence[str]) -> tuple[str, ...]:
    """What the jobs of one group share: their overrides less those of `batch_keys`."""
    return tuple(o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in batch_keys)


def capture(cfg: DictConfig) -> dict:
    """The task function each job runs here: not the training, only what it needs (its resolved config, its folder
    and its command-line overrides)."""
    from spikingsoft.cli import explicit_overrides
    from spikingsoft.config import to_dict

    return {"cfg": to_dict(cfg), "output_dir": HydraConfig.get().runtime.output_dir,
            "overrides": explicit_overrides()}


def train_group(jobs: list[dict]) -> str | None:
    """Train one group's runs as one batch; None, or a user error's one sentence (a submitit job returns it)."""
    from spikingsoft.errors import USER_ERRORS
    from spikingsoft.training.run import train_runs

    try:
        train_runs([j["cfg"] for j in jobs], [Path(j["output_dir"]) for j in jobs], [j["overrides"] for j in jobs])
    except USER_ERRORS as e:
        return str(e)
    return None


class BatchedLauncher(Launcher):
    def __init__(self, **kwargs: Any) -> None:
        self.config: Optional[DictConfig] = None
        self.task_function: Optional[TaskFunction] = None
        self.hydra_context: Optional[HydraContext] = None
        self.params = kwargs

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.config, self.task_function, self.hydra_context = config, task_function, hydra_context

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        setup_globals()
        assert self.config is not None and self.hydra_context is not None
        backend = self.params.get("backend", "local")
        if backend not in BACKENDS:
            sys.exit(f"error: hydra.launcher.backend={backend} is not valid; accepted: {', '.join(BACKENDS)}.")
        if self.config.hydra.job.get("config_name") != "config":  # train.py's; evaluate.py and drive.py have their own
            sys.exit("error: hydra/launcher=batched trains batches of runs: use it with train.py.")
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        keys = list(self.params.get("batch_keys", ["seed", "ppo.lr", "resume"]))
        returns: list[JobReturn] = []
        groups: dict[tuple, list[int]] = {}
        for idx, overrides in enumerate(job_overrides):
            num = initial_job_idx + idx
            sweep_config = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
            with open_dict(sweep_config):
                sweep_config.hydra.job.id = f"{sweep_config.hydra.job.name}_{num}"
                sweep_config.hydra.job.num = num
            HydraConfig.instance().set_config(sweep_config)
            ret = run_job(hydra_context=self.hydra_context, task_function=capture, config=sweep_config,
                          job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")
            if ret.status != JobStatus.COMPLETED:
                return [*returns, ret]
            returns.append(ret)
            groups.setdefault(group_key(overrides, keys), []).append(idx)
        log.info("batched launcher: %d jobs in %d batch(es): %s", len(job_overrides), len(groups),
                 "; ".join(f"{len(v)} run(s) with {' '.join(k) or 'the defaults'}" for k, v in groups.items()))
        batches = [[returns[i].return_value for i in members] for members in groups.values()]
        errors = self._run(batches, backend)
        for message in errors:
            if message:
                sys.exit(f"error: {message}")
        for ret in returns:
            ret.return_value = ret.return_value["output_dir"]
        return returns

    def _run(self, batches: list[list[dict]], backend: str) -> list[str | None]:
        if backend == "local":
            return [train_group(b) for b in batches]
        try:
            import submitit
        except ImportError:
            sys.exit(f"error: hydra.launcher.backend={backend} needs submitit, which is not installed; install it with "
                     "pip install -e '.[cluster]' (hydra-submitit-launcher).")
        p = self.params
        executor = submitit.AutoExecutor(folder=str(p.get("submitit_folder")),
                                         cluster="local" if backend == "submitit_local" else "slurm")
        params = {"timeout_min": int(p.get("timeout_min", 720)), "gpus_per_node": int(p.get("gpus_per_node", 0)),
                  "tasks_per_node": 1, "name": str(p.get("name", "spikingsoft"))}
        if backend == "slurm":
            params.update(cpus_per_task=int(p.get("cpus_per_task", 2)), mem_gb=int(p.get("mem_gb", 16)), nodes=1,
                          slurm_additional_parameters=dict(p.get("additional_parameters") or {}))
            if p.get("partition"):
                params["slurm_partition"] = str(p["partition"])
        executor.update_parameters(**params)
        jobs = [executor.submit(train_group, b) for b in batches]
        for job, b in zip(jobs, batches):
            log.info("submitted job %s: %d run(s) into %s", job.job_id, len(b), ", ".join(j["output_dir"] for j in b))
        return [job.result() for job in jobs]
