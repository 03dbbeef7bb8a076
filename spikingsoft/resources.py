"""What this process may use of the machine: CPU cores and memory, read before anything large is allocated."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigError

GiB = 1024**3


def usable_cores() -> int:
    """CPUs this process may run on: its affinity mask (taskset, SLURM), capped by a cgroup v2 CPU quota."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        n = os.cpu_count() or 1
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            n = min(n, int(quota) // int(period) or 1)
    except (OSError, ValueError):
        pass
    return max(1, n)


def available_memory() -> int | None:
    """Bytes of memory available to new allocations (MemAvailable, capped by a cgroup v2 limit), or None."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except (OSError, ValueError):
        return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if limit != "max" and avail is not None:
            avail = min(avail, int(limit) - used)
    except (OSError, ValueError):
        pass
    return avail


def check_memory(need: int, what: str, advice: str) -> None:
    """Refuse, in one sentence, a configuration whose estimated `need` (bytes) exceeds the available memory."""
    avail = available_memory()
    if avail is not None and need > avail:
        raise ConfigError(f"{what} needs about {need / GiB:.1f} GiB, more than the {max(avail, 0) / GiB:.1f} GiB "
                          f"of memory available here; {advice}.")
