"""The paper's Tables I and II, and our evaluations beside them:

    python -m spikingsoft.paper table1 EVAL/metrics.json [EVAL2/metrics.json ...] [--out results/table1/table.md]
    python -m spikingsoft.paper table2 EVAL/metrics.json [...] [--out results/table2/table.md]
    python -m spikingsoft.paper curve EVAL/metrics.json [...] [--out RUN/success_vs_frames.csv]

Each metrics.json is what `evaluate.py` wrote (its `table` rows: one per method or snake size, mean ± std across
seeds). Rows are matched to the paper's by label, each of ours beneath the paper's row it begins with (a variant,
e.g. "Vanilla with PPO (torque_limit=50)", on a line of its own); a paper row we have not run shows "not run".

`curve` is success against training frames: evaluate a run's snapshots and final checkpoint in one call
(`evaluate.py "checkpoint=[RUN/snapshots/checkpoint_1007616.pt,...,RUN]" episodes=1000`), then list each
(controller, snake, seed)'s checkpoints by frames; `--out` writes the CSV (run, frames, success_rate,
game_time_mean).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .errors import WriteError
from .files import make_folder, write_text
from .labels import run_label

# (success %, ±), (game time s, ±), (total reward, ±), (silence %, ±); ± across the paper's five training seeds
TABLE1 = {
    "Random action": ((9.70, 2.28), (46.71, 10.19), (-13769.06, 9274.31), (0.0, None)),
    "Vanilla with PPO": ((66.00, 6.71), (26.95, 17.60), (-2391.28, 3745.52), (0.0, None)),
    "CPG controller with PPO": ((9.30, 3.13), (47.03, 9.90), (-4462.13, 3728.16), (13.46, 6.57)),
    "SpikingSoft controller with PPO": ((87.60, 3.32), (18.96, 12.15), (-843.81, 799.27), (28.48, 8.63)),
}
TABLE2 = {
    "3 node 1 segment": ((84.00, 2.16), (22.09, 13.05), (-920.43, 1072.01), (7.15, 4.06)),
    "3 node 3 segment": ((89.33, 0.47), (19.24, 11.09), (-805.18, 669.44), (26.42, 7.57)),
    "3 node 5 segment": ((79.33, 3.40), (23.01, 14.34), (-1043.82, 976.00), (49.59, 7.50)),
    "6 node 3 segment": ((91.33, 0.94), (21.34, 9.88), (-1004.14, 770.97), (21.46, 5.14)),
}
PAPER = {"table1": ("Algorithm", TABLE1), "table2": ("Snake Size", TABLE2)}

EFFORT_FORMATS = {"torque_mean": "{:.4f}", "work_mean": "{:.3f}", "spikes_mean": "{:.0f}"}
"""The effort figures of `episode_metrics` and how the tables print them: mean |Γ| (N·m), work (J) and spike count
per episode, each with its `_std` over episodes (and `_seed_std` once aggregated)."""
EFFORT_KEYS = tuple(EFFORT_FORMATS)
EFFORT_HEADER = " Mean \\|Γ\\| (N·m) | Work (J) | Spikes |"
EFFORT_RULE = "---|" * len(EFFORT_FORMATS)


def has_effort(metrics) -> bool:
    """Whether any of these rows' metrics carry the effort figures (evaluations made since they exist)."""
    return any("torque_mean" in m for m in metrics)


def effort_cells(m: dict) -> tuple[str, ...]:
    """The effort columns of one row's metrics, '-' where absent or undefined (the work of a row whose every episode
    was destroyed): mean ± std across seeds for aggregated metrics, else ± over episodes."""
    cells = []
    for key, fmt in EFFORT_FORMATS.items():
        if key not in m or m[key] != m[key]:  # absent or NaN
            cells.append("-")
            continue
        sd = m.get(key + "_seed_std") if "seeds" in m else m.get(key.removesuffix("_mean") + "_std")
        cells.append(fmt.format(m[key]) + ("" if sd is None else " ± " + fmt.format(sd)))
    return tuple(cells)


def md_cells(cells) -> str:
    """Markdown cells to append to a row that ends in '|': ' a | b |' (an empty cell as ' |')."""
    return "".join(f" {c} |" if c else " |" for c in cells)


def _pm(value: float, spread: float | None, pct: bool) -> str:
    f = (lambda v: f"{v:.2f}%") if pct else (lambda v: f"{v:.2f}")
    return f(value) if spread is None else f"{f(value)} ± {f(spread)}"


def _ours(m: dict) -> tuple[str, str, str, str, int]:
    """Our row from evaluate.py's metrics (aggregated across seeds, or one run's with ± over episodes)."""
    seeds = m.get("seeds", 1)
    if seeds > 1:
        return (_pm(100 * m["success_rate"], 100 * m["success_rate_seed_std"], True),
                _pm(m["game_time_mean"], m["game_time_mean_seed_std"], False),
                _pm(m["total_reward_mean"], m["total_reward_mean_seed_std"], False),
                _pm(100 * m["silence_rate"], 100 * m["silence_rate_seed_std"], True), seeds)
    return (_pm(100 * m["success_rate"], None, True), _pm(m["game_time_mean"], m["game_time_std"], False),
            _pm(m["total_reward_mean"], m["total_reward_std"], False),
            _pm(100 * m["silence_rate"], m.get("silence_rate_std", 0) * 100, True), 1)


def size_label(snake: str) -> str:
    """The paper's name of a snake size: "3x6" (segments x nodes) -> "6 node 3 segment"."""
    m, n = snake.split("x")
    return f"{n} node {m} segment"


def _row_key(which: str, row: dict) -> str:
    """The paper's row a row of evaluate.py's table stands for. Table II's rows are snake sizes; an evaluation of
    one size alone is tabled by method (e.g. "SpikingSoft controller with PPO"), so its trained dts row is keyed by
    its snake ("6 node 3 segment" for 3x6)."""
    if which == "table2" and row.get("controller") == "dts" and row.get("policy") == "trained" and \
            row.get("snake") and not row["row"].endswith(" segment"):
        return size_label(row["snake"])
    return row["row"]


def compare(which: str, metrics_files: list[str | Path]) -> str:
    """Markdown: each paper row with ours beneath it (seeds, success, game time, reward, silence, then the effort
    columns when our evaluations have them)."""
    first, paper = PAPER[which]
    ours: dict[str, dict] = {}
    source: dict[str, str | Path] = {}
    episodes = set()
    for f in metrics_files:
        d = json.loads(Path(f).read_text())
        episodes.add((d["episodes"], d["eval_seed"], d["time_limit"]))
        for row in d["table"]:
            key = _row_key(which, row)
            if key in ours:  # a row's seeds are averaged within one evaluation; two of them would hide one
                raise SystemExit(f"error: {source[key]} and {f} both hold the row {key!r}: evaluate that row's "
                                 "runs together (evaluate.py \"checkpoint=[...]\") and give its metrics.json once.")
            ours[key], source[key] = row["metrics"], f
    effort = has_effort(ours.values())
    lines = [f"| {first} | | training seeds | Success Rate ↑ | Game Time (s) ↓ | Total Reward ↑ | Silence Rate ↑ |"
             + (EFFORT_HEADER if effort else ""), "|---|---|---|---|---|---|---|" + (EFFORT_RULE if effort else "")]
    more = lambda cells: md_cells(cells) if effort else ""  # noqa: E731
    for label, (sr, gt, tr, si) in paper.items():
        lines.append(f"| {label} | paper | 5 | {_pm(*sr, True)} | {_pm(*gt, False)} | {_pm(*tr, False)} | "
                     f"{_pm(si[0], si[1], True)} |" + more(("not reported",) * len(EFFORT_KEYS)))
        keys = sorted((k for k in ours if k.startswith(label)), key=lambda k: (k != label, k))
        if not keys:
            lines.append("| | **ours** | - | not run | | | |" + more(("",) * len(EFFORT_KEYS)))
        for key in keys:  # the row itself, then its variants ("Vanilla with PPO (torque_limit=50)", sampled actions)
            o_sr, o_gt, o_tr, o_si, seeds = _ours(ours[key])
            variant = key[len(label):].strip(" ,")
            first = f" {variant} " if variant else " "
            lines.append(f"|{first}| **ours** | {seeds if label != 'Random action' else '-'} | {o_sr} | {o_gt} | "
                         f"{o_tr} | {o_si} |" + more(effort_cells(ours[key])))
    notes = "; ".join(f"{e} episodes, eval_seed={s}, {t:g} s limit" for e, s, t in sorted(episodes))
    effort_note = (" Effort (not in the paper): mean |Γ| over the played (substep, segment) pairs, the torques' "
                   "absolute work per episode, over the episodes not destroyed (a destroyed rod's is undefined), and the "
                   "spikes per episode (evaluate.py's metrics)." if effort else "")
    return "\n".join(lines) + f"\n\nOurs: {notes}; ± is the std across training seeds where a row has several, " \
                              "else over episodes. The paper's ± is across its five seeds." + effort_note + "\n"


def curve(metrics_files: list[str | Path]) -> tuple[str, str]:
    """(markdown, csv): every evaluated checkpoint's success and game time by run (controller_snake_seedS) and
    frames, from evaluate.py's per-checkpoint entries (`runs`, which hold the checkpoint's frames)."""
    rows = []
    for f in metrics_files:
        runs = json.loads(Path(f).read_text()).get("runs")
        if not runs:
            raise SystemExit(f"error: {f} holds no evaluated runs: give the metrics.json files evaluate.py wrote.")
        for r in runs:
            if "frames" not in r:
                raise SystemExit(f"error: {f} has a run without frames ({r.get('label')!r}): evaluate checkpoints "
                                 "with this version of evaluate.py, which records them.")
            run = run_label(r.get("method", r["controller"]), r["snake"], r["seed"], r["policy"])
            rows.append((run, int(r["frames"]), r["metrics"]["success_rate"], r["metrics"]["game_time_mean"]))
    rows.sort()
    md = ["| run | frames | success | game time (s) |", "|---|---|---|---|"]
    md += [f"| {run} | {fr:.2e} | {sr:.1%} | {gt:.1f} |" for run, fr, sr, gt in rows]
    csv = "run,frames,success_rate,game_time_mean\n" + "".join(f"{run},{fr},{sr:.3f},{gt:.1f}\n" for run, fr, sr, gt in rows)
    return "\n".join(md) + "\n", csv


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m spikingsoft.paper", description=__doc__.splitlines()[0])
    ap.add_argument("which", choices=sorted(PAPER) + ["curve"])
    ap.add_argument("metrics", nargs="+", help="metrics.json files written by evaluate.py")
    ap.add_argument("--out", help="write the table here too")
    a = ap.parse_args(argv)
    for f in a.metrics:
        if not Path(f).is_file():
            raise SystemExit(f"error: {f!r} is not a file: give the metrics.json files evaluate.py wrote.")
    if a.which == "curve":
        md, text = curve(a.metrics)
    else:
        md = text = compare(a.which, a.metrics)
    if a.out:
        try:
            make_folder(Path(a.out).parent, parents=True)
            write_text(a.out, text)
        except WriteError as e:
            raise SystemExit(f"error: {e}") from None
    print(md)


if __name__ == "__main__":
    main()
