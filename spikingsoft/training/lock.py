"""One writer per run folder: `train.py` holds an exclusive lock on its run folder for as long as it trains.

The lock is `fcntl.flock` on the file `.train.lock` inside the folder. The kernel releases it when the process
ends however it ends (SIGKILL, a crash, a node lost to the scheduler), so a killed run leaves nothing to clean up and
`train.py resume=RUN` can follow at once; the file itself stays, holding the last holder's process id and host for
the sentence that refuses a second writer. Evaluations only read a run's checkpoint and take no lock.

No torch import here: `cli.guard_argv` asks `holder` before Hydra writes into a `hydra.run.dir` in use.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
from pathlib import Path

from ..errors import ConfigError

LOCKFILE = ".train.lock"


def _owner(fd: int) -> str:
    """The 'process PID on HOST' a lock file names (what its holder wrote), or 'another process'."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        pid, host = os.read(fd, 256).decode().split()[:2]
        return f"process {int(pid)} on {host}"
    except (OSError, ValueError, UnicodeDecodeError):
        return "another process"


def holder(run_dir: str | Path) -> str | None:
    """Who holds `run_dir`'s lock ('process PID on HOST'), or None when nobody trains into it (or it has no lock
    file). Takes the lock for an instant to tell."""
    path = Path(run_dir) / LOCKFILE
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return _owner(fd)
        return None
    finally:
        os.close(fd)  # closing releases a lock this call took
    return None


def refusal(run_dir: str | Path, owner: str) -> str:
    """The one sentence that refuses a second writer of `run_dir`."""
    return (f"the run folder {str(run_dir)!r} is in use by a training ({owner}); wait for it to end or stop it "
            f"(kill -TERM <pid> writes a checkpoint), then continue it with: python train.py resume={run_dir}")


class RunLock:
    """Context manager: the exclusive lock on `run_dir` (made if missing) while entered; ConfigError in one
    sentence naming the holder when another process has it."""

    def __init__(self, run_dir: str | Path):
        self.run_dir = Path(run_dir)
        self._fd: int | None = None

    def __enter__(self) -> "RunLock":
        from ..files import make_folder

        make_folder(self.run_dir, parents=True)
        path = self.run_dir / LOCKFILE
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as e:
            from ..errors import WriteError
            from ..files import reason

            raise WriteError(f"could not create the lock file {path}: {reason(e, self.run_dir)}.") from e
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            owner = _owner(fd) if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES) else None
            os.close(fd)
            if owner is None:
                raise ConfigError(f"the run folder {str(self.run_dir)!r} cannot be locked ({e.strerror}); train "
                                  "into a folder on a filesystem that supports file locks.") from None
            raise ConfigError(refusal(self.run_dir, owner)) from None
        try:  # the holder's name for the sentence above; best effort (a full disk still trains)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        except OSError:
            pass
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None
