"""Every file the project writes goes through `write_atomic`: a temp file in the same folder, written, fsynced,
checked, then renamed over the final name. A failed write (a full disk, a quota, a file size limit, a read-only or
vanished folder, a check that the written file fails) leaves the final name as it was, removes the temp file and
raises `WriteError`, whose message is one sentence naming the file and what failed; the entry points print it alone.

Writers that take a file name (torch.save, SB3's model.save, Rerun's RecordingStream.save) may hide the OS's error
behind their own (torch's zip writer raises `RuntimeError: ... unexpected pos`; Rerun's writer does not raise at
all), so payloads that fit in memory are rendered to bytes first (`write_bytes`) and written by Python, whose errors
keep their errno, and files written by others are checked before the rename (`verify`).
"""

from __future__ import annotations

import errno
import io
import logging
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

from .errors import WriteError

log = logging.getLogger(__name__)

FULL = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
        errno.EFBIG: "the file would exceed the file size limit"}
"""The errno values of a disk that takes no more data, and how a sentence says each."""

LOW_SPACE = 1 << 20
"""Bytes free below which a failed write of unknown cause is put down to a full disk."""


def reason(e: BaseException, folder: str | Path) -> str:
    """Why a write into `folder` failed, in words: the disk is full, the folder is read-only or gone, or the OS's
    own message."""
    if isinstance(e, _FailedCheck):
        why = _full_or_gone(folder)
        return f"{why} and the file was cut short" if why else f"the written file failed its check ({e})"
    if isinstance(e, OSError) and e.errno is not None:
        if e.errno in FULL:
            return f"{FULL[e.errno]} ({os.strerror(e.errno)})"
        if e.errno == errno.EROFS:
            return "the folder is on a read-only filesystem"
        if e.errno in (errno.EACCES, errno.EPERM):
            return "the folder may not be written (permission denied)"
        if e.errno == errno.ENOENT and not Path(folder).is_dir():
            return "the folder no longer exists"
        return e.strerror or str(e)
    return _full_or_gone(folder) or f"{type(e).__name__}: {e}"


def _full_or_gone(folder: str | Path) -> str | None:
    """What the folder's own state says of a failed write: gone, or on a disk all but full (LOW_SPACE); else None."""
    if not Path(folder).is_dir():
        return "the folder no longer exists"
    free = free_bytes(folder)
    if free is not None and free < LOW_SPACE:
        return f"the disk is full ({free} bytes free)"
    return None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class _FailedCheck(Exception):
    """A written temp file that its `verify` refused (the message is the check's)."""


def free_bytes(folder: str | Path) -> int | None:
    """Bytes an unprivileged process may still write on the filesystem holding `folder` (None if it cannot tell)."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def write_atomic(path: str | Path, write: Callable[[str], Any], verify: Callable[[str], None] | None = None) -> Path:
    """`write(temp_path)`, fsync, `verify(temp_path)` (raises if the file is not whole), then rename the temp file,
    in the same folder, over `path`. Any failure removes the temp file, leaves `path` as it was and raises
    WriteError (one sentence). `path`'s folder must exist (`make_folder`): one that vanished mid-run is reported,
    not silently made again."""
    path = Path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide results from the rest of a shared group
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        if verify is not None:
            try:
                verify(tmp)
            except Exception as e:
                raise _FailedCheck(e) from e
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(e, WriteError) or not _is_write_failure(e, path.parent):
            raise  # e.g. a writer's own bug: its traceback, not a sentence about the disk
        raise WriteError(f"could not write {path}: {reason(e, path.parent)}.") from e
    return path


def _is_write_failure(e: BaseException, folder: Path) -> bool:
    """Whether `e`, raised while writing into `folder`, is the disk's or the folder's doing: an OS error, a file
    that failed its check, or any other error of a writer (torch's zip writer raises RuntimeError) when the folder
    is gone or its disk all but full."""
    if isinstance(e, (OSError, _FailedCheck)):
        return True
    if not isinstance(e, Exception):
        return False  # KeyboardInterrupt, SystemExit
    return _full_or_gone(folder) is not None


def put_bytes(tmp: str, data: bytes) -> None:
    """The one place Python writes a payload to disk (tests put a failing one here to fill the disk)."""
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()


def write_bytes(path: str | Path, data: bytes) -> Path:
    """`data` into `path` atomically (write_atomic), by Python's own writes."""
    return write_atomic(path, lambda tmp: put_bytes(tmp, data))


def write_text(path: str | Path, text: str) -> Path:
    """`text` (UTF-8) into `path` atomically."""
    return write_bytes(path, text.encode())


def copy_file(src: str | Path, dst: str | Path) -> Path:
    """`src`'s bytes into `dst` atomically (a results folder's copy of a run's file)."""
    return write_bytes(dst, Path(src).read_bytes())


def save_torch(obj: Any, path: str | Path) -> Path:
    """torch.save(obj) into `path` atomically: serialised in memory first (checkpoints are a few MB at most), so
    that a full disk raises the OS's error rather than torch's zip writer's."""
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return write_bytes(path, buf.getvalue())


def save_figure(fig, path: str | Path, **savefig_kw) -> Path:
    """A matplotlib figure into `path` atomically (its format from the suffix), rendered in memory first."""
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", **savefig_kw)
    return write_bytes(path, buf.getvalue())


def warn_if_short(folder: str | Path, need: int, what: str) -> bool:
    """Warn in one line (and return True) when the filesystem holding `folder` has less than `need` bytes free for
    `what` (e.g. "this training's checkpoints, snapshots and logs")."""
    free = free_bytes(folder)
    if free is None or free >= need:
        return False
    log.warning("%s has %s free, less than the about %s that %s will write: free space, or write elsewhere "
                "(hydra.run.dir=...)", folder, megabytes(free), megabytes(need), what)
    return True


def megabytes(n: int) -> str:
    """A byte count for a sentence: kB below 10 MB, else MB."""
    return f"{n / 1e3:.0f} kB" if n < 10_000_000 else f"{n / 1e6:.0f} MB"


def make_folder(folder: str | Path, parents: bool = False) -> Path:
    """Create `folder` (and, with `parents`, the folders above it) if it is missing; WriteError (one sentence) if it
    cannot be. Without `parents` the folder above must exist: a run folder that vanished mid-run is not made again."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=parents, exist_ok=True)
    except OSError as e:
        why = (f"{folder.parent} no longer exists" if e.errno == errno.ENOENT and not folder.parent.is_dir()
               else reason(e, folder.parent))
        raise WriteError(f"could not create {folder}: {why}.") from e
    return folder


def remove_stale_temps(folder: str | Path) -> int:
    """Delete the temp files a killed `write_atomic` left behind (`.<name>.<random>.tmp`: the real files are never
    touched); returns the count."""
    n = 0
    for f in Path(folder).glob(".*.tmp"):
        f.unlink(missing_ok=True)
        n += 1
    return n
