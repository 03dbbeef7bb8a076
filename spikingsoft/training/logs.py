"""Per-iteration metrics to CSV and TensorBoard through TorchRL's loggers, and the training-curve PNG.

Layout in the run folder: `logs/csv/scalars/<metric>.csv` (rows `iteration,value`), `logs/tensorboard/`, and
`training_curves.png`. On resume, rows logged after the checkpoint's iteration (by a run that was killed before
it checkpointed again) are dropped, so every curve stays single-valued.

The logs never stop a training: a backend whose write fails (a full disk) says so in one line and logs no more in
this call of train(), the rows it wrote before stay, and a row it wrote in part (the disk filled mid-row) is
skipped by the readers below. The checkpoint write that follows on a full disk is what ends the run.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import threading
from pathlib import Path

from torchrl.record.loggers import CSVLogger, TensorboardLogger

from ..errors import WriteError
from ..files import reason, save_figure, write_text

log = logging.getLogger(__name__)

CURVES = ("episode_reward", "success_rate", "destruction_rate", "silence_rate", "fps")


def _quiet_writer_thread_errors() -> None:
    """TensorBoard writes from a thread of its own; a full disk or a vanished folder ends that thread with an OSError
    that Python would print as a traceback. Such an error is logged as one line instead (its next write from the
    training raises it again, and RunLogger.log stops logging to TensorBoard); any other thread error is left to the
    hook that was there."""
    previous = threading.excepthook
    if getattr(previous, "_spikingsoft", False):
        return

    def hook(args) -> None:
        tb, in_tensorboard = args.exc_traceback, False
        while tb is not None:
            in_tensorboard |= "tensorboard" in tb.tb_frame.f_code.co_filename
            tb = tb.tb_next
        if isinstance(args.exc_value, OSError) and in_tensorboard:
            log.warning("the tensorboard logs could not be written (%s)", args.exc_value)
            return
        previous(args)

    hook._spikingsoft = True
    threading.excepthook = hook


class RunLogger:
    def __init__(self, run_dir: str | Path, first_iteration: int = 0):
        self.dir = Path(run_dir) / "logs"
        self.csv_dir = self.dir / "csv" / "scalars"
        # a fresh run in a reused folder starts its curves from scratch; a resumed one keeps those up to its
        # checkpoint
        truncate(self.csv_dir, first_iteration)
        if first_iteration == 0:
            shutil.rmtree(self.dir / "tensorboard", ignore_errors=True)
        self.csv = CSVLogger("csv", log_dir=str(self.dir))
        _quiet_writer_thread_errors()
        self.tb = TensorboardLogger("tensorboard", log_dir=str(self.dir))
        self.failed: set[str] = set()
        """The backends ("csv", "tensorboard") whose writes failed: they log no more."""
        self._run_fd = _open_folder(self.dir.parent)
        """An open descriptor of the run folder: while it is held, a folder deleted and made again at the same path
        has another inode, so `_run_folder_gone` tells the two apart (None where folders cannot be opened)."""

    def _run_folder_gone(self) -> bool:
        """Whether the run folder was deleted since this logger opened it, made again at its path or not."""
        run = self.dir.parent
        if self._run_fd is None:
            return not run.is_dir()
        try:
            return not os.path.samestat(os.fstat(self._run_fd), os.stat(run))  # nlink is not trusted: btrfs, FUSE
        except OSError:
            return True

    def _vanished(self) -> WriteError:
        """The error that ends a run whose folder vanished, after removing what TorchRL's CSV logger makes again
        when it writes into a vanished folder (os.makedirs on a metric's path, and the CSV of a metric first logged
        then): the run folder is not left behind, made again, with nothing of the run in it. Only this logger's own
        files (the same inode as a handle it holds) and empty folders are removed."""
        run = self.dir.parent
        if run.is_dir() and self._run_fd is not None:  # a new folder at the path, not the run's
            for path, f in self.csv.experiment.files.items():
                try:
                    if os.path.samestat(os.stat(path), os.fstat(f.fileno())):
                        f.close()
                        os.remove(path)
                except (OSError, ValueError):  # not there, or closed
                    pass
            for folder, _, _ in os.walk(run, topdown=False):  # deepest first, the run folder last
                try:
                    os.rmdir(folder)
                except OSError:
                    pass
        return WriteError(f"could not write the logs in {self.dir}: the run folder no longer exists.")

    def log(self, iteration: int, metrics: dict) -> None:
        if self._run_folder_gone():  # the loggers would make it again, and the checkpoints would follow them
            raise self._vanished()
        for name, backend in (("csv", self.csv), ("tensorboard", self.tb)):
            if name in self.failed:
                continue
            try:
                for k, v in metrics.items():
                    if isinstance(v, (int, float)) and math.isfinite(v):
                        backend.log_scalar(k, float(v), step=iteration)
            except OSError as e:
                self._failed(name, e)
        if self._run_folder_gone():  # deleted while these rows were written (the CSV logger may have made it again)
            raise self._vanished()

    def _failed(self, name: str, e: OSError) -> None:
        self.failed.add(name)
        log.warning("the %s logs in %s could not be written (%s): training goes on without them", name, self.dir,
                    reason(e, self.dir))

    def close(self) -> None:
        closers = [("csv", f.close) for f in self.csv.experiment.files.values()]
        for name, close in closers + [("tensorboard", self.tb.experiment.flush)]:
            try:
                close()
            except OSError as e:
                if name not in self.failed:
                    self._failed(name, e)
        if self._run_fd is not None:
            os.close(self._run_fd)
            self._run_fd = None


def _open_folder(folder: Path) -> int | None:
    """A read-only descriptor of `folder`, or None where the platform cannot open folders (Windows)."""
    try:
        return os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return None


def truncate(csv_dir: Path, last_iteration: int) -> None:
    """Keep rows with iteration <= last_iteration in every scalar CSV (rewritten atomically)."""
    if not csv_dir.is_dir():
        return
    for f in csv_dir.glob("*.csv"):
        rows = [f"{i},{v}" for i, v in parse_rows(f.read_text()) if i <= last_iteration]
        write_text(f, "".join(r + "\n" for r in rows))


def parse_rows(text: str) -> list[tuple[int, float]]:
    """The (iteration, value) rows of a scalar CSV; a last row without its newline (cut short: the disk filled
    mid-row) and any row that does not parse are skipped."""
    out = []
    lines = text.split("\n")
    for r in lines[:-1]:  # each whole row ends in a newline: the last piece is empty, or a row cut short
        a, _, b = r.partition(",")
        try:
            out.append((int(a), float(b)))
        except ValueError:
            continue
    return out


def read_scalars(run_dir: str | Path) -> dict[str, list[tuple[int, float]]]:
    """{metric: [(iteration, value), ...]} from a run folder's CSV logs."""
    d = Path(run_dir) / "logs" / "csv" / "scalars"
    return {f.stem: parse_rows(f.read_text()) for f in sorted(d.glob("*.csv"))}


def plot_curves(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Training curves (reward, success, destruction, silence, fps against frames) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = read_scalars(run_dir)
    frames = dict(s.get("frames", []))
    keys = [k for k in CURVES if s.get(k)]
    fig, axes = plt.subplots(1, max(1, len(keys)), figsize=(4 * max(1, len(keys)), 3.2), squeeze=False)
    if not keys:  # a run folder without logged iterations (e.g. a shipped policy's)
        axes[0, 0].text(0.5, 0.5, "no training iterations logged", ha="center", va="center")
        axes[0, 0].set_axis_off()
    for ax, k in zip(axes[0], keys):
        it, val = zip(*s[k])
        x = [frames.get(i, i) for i in it]
        ax.plot(x, val)
        ax.set_title(k.replace("_", " "))
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(out) if out else Path(run_dir) / "training_curves.png"
    try:
        save_figure(fig, out, dpi=100)
    finally:
        plt.close(fig)
    return out
