"""The 3x6 screen's table: every screened run, whether it found the turn, and each candidate against the default.

    python results/turn_3x6/screen.py [--out results/turn_3x6/screen.md] [--plot results/turn_3x6/screen.png]

For each run in results/turn_3x6/runs/<candidate>_seed<S>/ (trained to 3e6 frames of the 1e7 schedule, evaluated on
the 1000 validation targets, eval_seed 7, by results/queue.sh): its validation success at 1e6 and 3e6 frames, its
success on the validation targets with x < 0 (results/failure_split.py), its training success over 0.75-1e6 and
2.75-3e6 frames, and whether it found the turn (README: >= 75% validation and >= 50% at x < 0). For each candidate:
runs found, Fisher's exact test (one-sided) against the default's 2 of 11, and Welch's t on validation success
against the default's six seeds 100-105 (measured at 3e6 with the same targets; the figures of the study's issue).
`--plot`: success against frames, one panel per candidate with the default's runs beside it: training success (the
sampled policy, mean over 16 iterations) as lines, validation success at 1e6 and 3e6 as dots.
"""

import argparse
import csv
import json
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))
sys.path.insert(0, str(HERE.parent))
from failure_split import split  # noqa: E402
from spikingsoft.files import save_figure, write_text  # noqa: E402
from spikingsoft.training.logs import read_scalars  # noqa: E402

FOUND_VALIDATION, FOUND_BEHIND = 0.75, 0.50
"""The decision rule (README): a run found the turn at 3e6 frames with both."""
DEFAULT_FOUND, DEFAULT_RUNS = 2, 11
"""The default recipe at 3e6: seeds 100-105 and Table II's 0-4."""
DEFAULT_VALIDATION = [0.530, 0.618, 0.669, 0.836, 0.671, 0.598]
"""The default's validation success at 3e6, seeds 100-105."""


def window_mean(series: list[tuple[int, float]], frames: dict[int, float], lo: float, hi: float) -> float:
    vals = [v for i, v in series if lo < frames.get(i, 0) <= hi]
    return sum(vals) / len(vals) if vals else float("nan")


def run_row(run: Path) -> dict:
    name = run.name
    ev = HERE / "evaluation" / f"{name}_7"
    entry = json.loads((ev / "metrics.json").read_text())["runs"][0]
    with open(entry["episodes_csv"] if Path(entry["episodes_csv"]).is_file()
              else next(ev.glob("episodes_*.csv")), newline="") as fh:
        s = split(list(csv.DictReader(fh)))
    curve = {}
    if (run / "success_vs_frames.csv").is_file():
        for r in csv.DictReader((run / "success_vs_frames.csv").open()):
            curve[int(r["frames"])] = float(r["success_rate"])
    at_1e6 = next((v for f, v in sorted(curve.items()) if f >= 1_000_000), float("nan"))
    sc = read_scalars(run)
    frames = dict(sc.get("frames", []))
    success = sc.get("success_rate", [])
    val = entry["metrics"]["success_rate"]
    return {"candidate": re.sub(r"_seed\d+$", "", name), "seed": entry.get("seed"), "frames": entry.get("frames"),
            "val_1e6": at_1e6, "val": val, "behind": s["success_behind"],
            "sides": f"{s['behind_left']} : {s['behind_right']}", "curve": curve,
            "train": [(frames[i], v) for i, v in success if i in frames],
            "train_1e6": window_mean(success, frames, 750_000, 1_000_000),
            "train_3e6": window_mean(success, frames, 2_750_000, 3_000_000),
            "found": val >= FOUND_VALIDATION and s["success_behind"] >= FOUND_BEHIND}


def compare(rows: list[dict]) -> tuple[float, float, float]:
    """(Fisher one-sided p against the default's count, Welch t, Welch p against its validation success)."""
    from scipy.stats import fisher_exact, ttest_ind

    k = sum(r["found"] for r in rows)
    p = fisher_exact([[k, len(rows) - k], [DEFAULT_FOUND, DEFAULT_RUNS - DEFAULT_FOUND]], alternative="greater")[1]
    vals = [r["val"] for r in rows]
    if len(vals) < 2:
        return p, float("nan"), float("nan")
    t = ttest_ind(vals, DEFAULT_VALIDATION, equal_var=False)
    return p, float(t.statistic), float(t.pvalue)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the markdown here too")
    ap.add_argument("--plot", help="write the success-against-frames figure here (PNG)")
    a = ap.parse_args(argv)
    runs = sorted((HERE / "runs").glob("*_seed*"))
    rows = [run_row(r) for r in runs if (HERE / "evaluation" / f"{r.name}_7").is_dir()]
    pct = lambda v: f"{100 * v:.1f}%"  # noqa: E731
    md = ["| candidate | seed | validation 1e6 / 3e6 | x < 0 at 3e6 (successes y > 0 : y < 0) | training success "
          "0.75-1e6 / 2.75-3e6 | found |", "|---|---|---|---|---|---|"]
    md += [f"| `{r['candidate']}` | {r['seed']} | {pct(r['val_1e6'])} / {pct(r['val'])} | {pct(r['behind'])} "
           f"({r['sides']}) | {pct(r['train_1e6'])} / {pct(r['train_3e6'])} | {'yes' if r['found'] else 'no'} |"
           for r in rows]
    md += ["", "| candidate | runs found | mean validation at 3e6 | Fisher p (vs 2 of 11) | Welch t, p (vs default) |",
           "|---|---|---|---|---|"]
    for cand in dict.fromkeys(r["candidate"] for r in rows):
        group = [r for r in rows if r["candidate"] == cand]
        p, t, tp = compare(group)
        mean = sum(r["val"] for r in group) / len(group)
        md.append(f"| `{cand}` | {sum(r['found'] for r in group)} of {len(group)} | {pct(mean)} | {p:.3f} | "
                  f"{t:.2f}, {tp:.3f} |")
    base = sum(DEFAULT_VALIDATION) / len(DEFAULT_VALIDATION)
    md.append(f"| default (seeds 100-105; 0-4 counted in the runs found) | {DEFAULT_FOUND} of {DEFAULT_RUNS} | "
              f"{pct(base)} | | |")
    text = "\n".join(md) + "\n"
    if a.out:
        write_text(a.out, text)
    if a.plot:
        plot(rows, a.plot)
    print(text)


def plot(rows: list[dict], out: str) -> None:
    """Success against frames per candidate (module docstring), into `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cands = [c for c in dict.fromkeys(r["candidate"] for r in rows) if c != "default"]
    cols = 3
    fig, axes = plt.subplots((len(cands) + cols - 1) // cols, cols, figsize=(4.2 * cols, 3.2 * ((len(cands) + 2) // 3)),
                             sharex=True, sharey=True, squeeze=False)
    for ax, cand in zip(axes.flat, cands):
        for r in rows:
            if r["candidate"] not in (cand, "default"):
                continue
            color = "tab:blue" if r["candidate"] == cand else "0.6"
            tr = r["train"]
            smooth = [(tr[i][0], sum(v for _, v in tr[max(0, i - 15): i + 1]) / len(tr[max(0, i - 15): i + 1]))
                      for i in range(len(tr))]
            ax.plot([f / 1e6 for f, _ in smooth], [100 * v for _, v in smooth], color=color, lw=1)
            pts = sorted(r["curve"].items())
            ax.plot([f / 1e6 for f, _ in pts], [100 * v for _, v in pts], "o", color=color, ms=4)
        ax.axhline(100 * FOUND_VALIDATION, color="tab:red", lw=0.8, ls=":")
        ax.set_title(f"{cand} (blue) vs default (grey)", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(cands):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("frames (millions)")
    for ax in axes[:, 0]:
        ax.set_ylabel("success %")
    fig.suptitle("3x6 screen: training success (lines) and validation success (dots; red: the rule's 75%)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
