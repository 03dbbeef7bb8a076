"""Copy finished training runs and their evaluation into a results folder, in the form the README describes.

    python results/collect.py results/table1 EVAL_DIR RUN_DIR[=NAME] [RUN_DIR[=NAME] ...]

For each run: results/<table>/runs/<NAME>/ gets checkpoint.pt (and a `ppo=sb3` run's sb3_model.zip and
vecnormalize.pkl, so `train.py resume=` continues it), logs/csv/scalars/*.csv, training_curves.png and
metrics.json (that run's entry of EVAL_DIR/metrics.json, which evaluate.py wrote for all of them together, plus
the frames of its checkpoint, which evaluate.py played, and the training wall time from its CSV logs). EVAL_DIR's table.md, metrics.json and episodes CSVs are
copied to results/<table>/evaluation/.

A RUN_DIR that is already results/<table>/runs/<NAME> (a run collected before and evaluated again with the others)
is not copied onto itself: only its metrics.json is rewritten from the new evaluation.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from spikingsoft.errors import WriteError  # noqa: E402
from spikingsoft.files import copy_file, make_folder, write_text  # noqa: E402
from spikingsoft.training import checkpoint as ckpt_io  # noqa: E402
from spikingsoft.training.logs import read_scalars  # noqa: E402


def main(argv: list[str]) -> None:
    out, ev, runs = Path(argv[0]), Path(argv[1]), argv[2:]
    summary = json.loads((ev / "metrics.json").read_text())
    by_ckpt = {str(Path(r["checkpoint"]).resolve().parent): r for r in summary["runs"] if r.get("checkpoint")}
    make_folder(out / "evaluation", parents=True)
    for f in [ev / "table.md", ev / "metrics.json", *ev.glob("episodes_*.csv")]:
        if f.resolve() != (out / "evaluation" / f.name).resolve():
            copy_file(f, out / "evaluation" / f.name)
    for spec in runs:
        src, _, name = spec.partition("=")
        src = Path(src).resolve()
        name = name or src.name
        dst = out / "runs" / name
        if str(src) not in by_ckpt:
            sys.exit(f"collect.py: {src} is not among the checkpoints evaluated in {ev / 'metrics.json'}; "
                     f"evaluate it there first (evaluate.py \"checkpoint=[...,{src},...]\").")
        if dst.resolve() != src:
            scalars = make_folder(dst / "logs" / "csv" / "scalars", parents=True)
            copy_file(src / "checkpoint.pt", dst / "checkpoint.pt")
            for f in (src / "logs" / "csv" / "scalars").glob("*.csv"):
                copy_file(f, scalars / f.name)
            for extra in ("training_curves.png", "sb3_model.zip", "vecnormalize.pkl"):  # SB3's: resume needs them
                if (src / extra).exists():
                    copy_file(src / extra, dst / extra)
        s = read_scalars(src)
        entry = dict(by_ckpt[str(src)])
        entry["frames"] = int(ckpt_io.load(src)["frames"])
        entry["training_seconds"] = sum(v for _, v in s.get("collect_s", [])) + sum(v for _, v in s.get("update_s", []))
        write_text(dst / "metrics.json", json.dumps(entry, indent=2) + "\n")
        print(f"{name}: {entry['frames']} frames, {entry['training_seconds'] / 60:.0f} min, "
              f"success {entry.get('metrics', {}).get('success_rate')}")


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except WriteError as e:
        sys.exit(f"collect.py: {e}")
