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

    def log(self, iteration: int, metrics: dict) -> None:
        if not self.dir.parent.is_dir():  # the loggers would make it again, and the checkpoints would follow them
            raise WriteError(f"could not write the logs in {self.dir}: the run folder no longer exists.")
        for name, backend in (("csv", self.csv), ("tensorboard", self.tb)):
            if name in self.failed:
                continue
            try:
                for k, v in metrics.items():
                    if isinstance(v, (int, float)) and math.isfinite(v):
                        backend.log_scalar(k, float(v), step=iteration)
            except OSError as e:
                self._failed(name, e)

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
    keys = [k for k in CURVES if k in s]
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.2), squeeze=False)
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
