"""Two recipes' runs side by side: success against frames per seed, the targets behind the start, near misses, and a
significance figure for each frame count both recipes were evaluated at.

    python results/recipe_compare.py --group mirror 'results/turn_3x6/confirm/evaluation/dts_3x6_seed*_*' \\
        --group default 'results/table2/evaluation/dts_3x6_seed*_*' [--bar 0.88] [--out F.md] [--plot F.png]

Each `--group NAME GLOB [GLOB ...]` names evaluate.py output folders (each with a metrics.json; quote the globs);
the first group is the one compared, the second its baseline. Every evaluated checkpoint in them is one point
(run label, frames, success); the same label in two folders at the same frames is refused. A run's last point is
its final evaluation, and where that folder also holds the episodes CSV, the final's failures are split
(results/failure_split.py): success at x < 0 (beside or behind the start), x < 0 successes by side, near misses.
Per frame count evaluated in both groups: mean ± std across seeds and Welch's t (two-sided). `--bar B`: the count of
each group's runs whose final success is >= B, with Fisher's exact test (one-sided, the first group more). All
rates come from the evaluation the folders hold: compare groups evaluated on the same targets (eval_seed).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from failure_split import split  # noqa: E402
from spikingsoft.files import save_figure, write_text  # noqa: E402


def load_group(patterns: list[str]) -> dict[int, dict]:
    """{seed: {"label", "points": {frames: success}, "split": failure_split's dict of the final, or None,
    "eval_seed"}} from the evaluation folders the globs name."""
    runs: dict[int, dict] = {}
    folders = sorted({f for p in patterns for f in glob.glob(p) if (Path(f) / "metrics.json").is_file()})
    if not folders:
        sys.exit(f"recipe_compare.py: no evaluation folder (with a metrics.json) matches {' '.join(patterns)}")
    for folder in folders:
        m = json.loads((Path(folder) / "metrics.json").read_text())
        for r in m["runs"]:
            if r.get("frames") is None:
                continue
            run = runs.setdefault(r["seed"], {"label": r["label"], "points": {}, "csv": {}, "eval_seed":
                                              m.get("eval_seed")})
            if r["frames"] in run["points"]:
                sys.exit(f"recipe_compare.py: {r['label']} at {r['frames']} frames is evaluated twice "
                         f"(again in {folder}); name one evaluation of it.")
            run["points"][r["frames"]] = r["metrics"]["success_rate"]
            episodes = Path(folder) / Path(r.get("episodes_csv") or "none").name
            if episodes.is_file():
                run["csv"][r["frames"]] = episodes
    for run in runs.values():
        final = max(run["points"])
        run["final"] = run["points"][final]
        run["split"] = None
        if final in run["csv"]:
            with open(run["csv"][final], newline="") as fh:
                run["split"] = split(list(csv.DictReader(fh)))
    return runs


def bucket(frames: int) -> int:
    """The snapshot mark a frame count stands for, rounded to one significant digit: a snapshot is taken at the
    first iteration at or past its mark, so runs differ by up to an update (8192 frames for the default, 1007616;
    131,072 for ppo=gpu, 5111808 -> 5e6, 10092544 -> 1e7)."""
    if frames <= 0:
        return 0
    unit = 10 ** (len(str(int(frames))) - 1)  # the leading digit's place, in integers
    return round(frames / unit) * unit


def by_bucket(g: dict[int, dict]) -> dict[int, list[float]]:
    """{snapshot frames (bucketed): the group's success at it, one per run evaluated there}."""
    out: dict[int, list[float]] = {}
    for r in g.values():
        for f, v in r["points"].items():
            out.setdefault(bucket(f), []).append(v)
    return out


def label(frames: int) -> str:
    """1000000 -> '1e6', 10000000 -> '1e7'."""
    return f"{frames:.0e}".replace("e+0", "e").replace("e+", "e")


def welch(a: list[float], b: list[float]) -> tuple[float, float]:
    from scipy.stats import ttest_ind

    if len(a) < 2 or len(b) < 2:
        return float("nan"), float("nan")
    t = ttest_ind(a, b, equal_var=False)
    return float(t.statistic), float(t.pvalue)


def report(groups: dict[str, dict[int, dict]], bar: float | None) -> str:
    pct = lambda v: "-" if v is None else f"{100 * v:.1f}%"  # noqa: E731
    names = list(groups)
    frames = sorted({bucket(f) for g in groups.values() for r in g.values() for f in r["points"]})
    md = ["| recipe | seed | " + " | ".join(label(f) for f in frames) + " | x < 0 (y > 0 : y < 0) | "
          "failures: within 0.5 m / 2 m or more / destroyed |", "|---|---|" + "---|" * len(frames) + "---|---|"]
    for name, g in groups.items():
        for seed in sorted(g):
            r = g[seed]
            by = {bucket(f): v for f, v in r["points"].items()}
            s = r["split"]
            md.append(f"| {name} | {seed} | " + " | ".join(pct(by.get(f)) for f in frames) + " | "
                      + (f"{pct(s['success_behind'])} ({s['behind_left']} : {s['behind_right']}) | {s['failed']}: "
                         f"{s['near_miss']} / {s['far']} / {s['destroyed']} |" if s else "- | - |"))
    bucketed = {name: by_bucket(g) for name, g in groups.items()}
    md += ["", "| frames | " + " | ".join(f"{n}: mean ± std (seeds)" for n in names) + " | Welch t, p |",
           "|---|" + "---|" * len(names) + "---|"]
    for f in frames:
        vals = [bucketed[name].get(f, []) for name in names]
        if not all(vals):
            continue
        cells = [f"{pct(statistics.fmean(v))} ± {100 * statistics.pstdev(v):.1f} ({len(v)})" for v in vals]
        t, p = welch(vals[0], vals[1]) if len(vals) > 1 else (float("nan"), float("nan"))
        md.append(f"| {label(f)} | " + " | ".join(cells) + f" | {t:.2f}, {p:.3f} |")
    if bar is not None and len(groups) > 1:
        from scipy.stats import fisher_exact

        counts = [(sum(r["final"] >= bar for r in g.values()), len(g)) for g in groups.values()]
        p = fisher_exact([[k, n - k] for k, n in counts[:2]], alternative="greater")[1]
        md += ["", f"Final success >= {pct(bar)}: " + ", ".join(f"{n} {k} of {m}" for n, (k, m) in zip(names, counts))
               + f" (Fisher exact, one-sided: p = {p:.3f})."]
    seeds = {r["eval_seed"] for g in groups.values() for r in g.values()}
    md += ["", f"Evaluation targets: eval_seed {', '.join(map(str, sorted(seeds, key=str)))}."]
    return "\n".join(md) + "\n"


def plot(groups: dict[str, dict[int, dict]], out: str, title: str) -> None:
    """Success against frames, one line per run, a colour per recipe, the recipe's mean bold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for (name, g), color in zip(groups.items(), ("tab:blue", "0.5", "tab:orange", "tab:green")):
        for r in g.values():
            pts = sorted(r["points"].items())
            ax.plot([f / 1e6 for f, _ in pts], [100 * v for _, v in pts], "o-", color=color, lw=0.8, ms=3,
                    alpha=0.6)
        means = by_bucket(g)
        fs = sorted(f for f, v in means.items() if len(v) == len(g))
        ax.plot([f / 1e6 for f in fs], [100 * statistics.fmean(means[f]) for f in fs], color=color, lw=2.5,
                label=f"{name} ({len(g)} seeds)")
    ax.set_xlabel("frames (millions)")
    ax.set_ylabel("success %")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--group", nargs="+", action="append", required=True, metavar=("NAME", "GLOB"),
                    help="a recipe's name, then globs of its evaluation folders")
    ap.add_argument("--bar", type=float, help="count the runs whose final success reaches this (0-1)")
    ap.add_argument("--out", help="write the markdown here too")
    ap.add_argument("--plot", help="write success against frames here (PNG)")
    ap.add_argument("--title", default="success against frames", help="the figure's title")
    a = ap.parse_args(argv)
    for g in a.group:
        if len(g) < 2:
            ap.error(f"--group {g[0]} needs at least one glob of evaluation folders after its name")
    if a.bar is not None and not 0 <= a.bar <= 1:
        ap.error(f"--bar {a.bar} is not a success rate: give it in [0, 1], e.g. 0.88")
    groups = {g[0]: load_group(g[1:]) for g in a.group}
    text = report(groups, a.bar)
    if a.out:
        write_text(a.out, text)
    if a.plot:
        plot(groups, a.plot, a.title)
    print(text)


if __name__ == "__main__":
    main()
