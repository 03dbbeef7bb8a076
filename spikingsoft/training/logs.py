"""Per-iteration metrics to CSV and TensorBoard through TorchRL's loggers, and the training-curve PNG.

Layout in the run folder: `logs/csv/scalars/<metric>.csv` (rows `iteration,value`), `logs/tensorboard/`, and
`training_curves.png`. On resume, rows logged after the checkpoint's iteration (by a run that was killed before
it checkpointed again) are dropped, so every curve stays single-valued.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

from torchrl.record.loggers import CSVLogger, TensorboardLogger

CURVES = ("episode_reward", "success_rate", "destruction_rate", "silence_rate", "fps")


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
        self.tb = TensorboardLogger("tensorboard", log_dir=str(self.dir))

    def log(self, iteration: int, metrics: dict) -> None:
        for k, v in metrics.items():
            if isinstance(v, (int, float)) and math.isfinite(v):
                self.csv.log_scalar(k, float(v), step=iteration)
                self.tb.log_scalar(k, float(v), step=iteration)

    def close(self) -> None:
        for f in self.csv.experiment.files.values():
            f.close()
        self.tb.experiment.flush()


def truncate(csv_dir: Path, last_iteration: int) -> None:
    """Keep rows with iteration <= last_iteration in every scalar CSV (rewritten atomically)."""
    if not csv_dir.is_dir():
        return
    for f in csv_dir.glob("*.csv"):
        rows = [r for r in f.read_text().splitlines() if r and int(r.split(",")[0]) <= last_iteration]
        tmp = f.with_suffix(".tmp")
        tmp.write_text("".join(r + "\n" for r in rows))
        tmp.replace(f)


def read_scalars(run_dir: str | Path) -> dict[str, list[tuple[int, float]]]:
    """{metric: [(iteration, value), ...]} from a run folder's CSV logs."""
    d = Path(run_dir) / "logs" / "csv" / "scalars"
    out = {}
    for f in sorted(d.glob("*.csv")):
        rows = [r.split(",") for r in f.read_text().splitlines() if r]
        out[f.stem] = [(int(a), float(b)) for a, b in rows]
    return out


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
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
