"""One joint evaluation of Table I or Table II by the default recipe since 2026-12-21 (`ppo.mirror=true`), from the
run folders where each row was trained, into results/table1/mirror/ or results/table2/mirror/:

    python results/tables_joint.py table1 [--dry-run] [--episodes 1000] [--threads 1] [--root .]

It chains the project's own tools and reimplements none of them:
  1. evaluate.py on every run of the table at once, 1000 fixed targets (eval_seed 2024, 50 s, deterministic), into
     <out>/evaluation/ (metrics.json, table.md, one episodes CSV per run, with the effort figures);
  2. Table I only: the random-action rows at both torque bounds (policy=random), into <out>/evaluation/random_*/;
  3. `python -m spikingsoft.paper table1|table2` on them: <out>/table.md, beneath the paper's rows;
  4. Figure 4 (training reward, mean ± std over seeds; by method for Table I, by size for Table II) and the
     success-against-frames figure from each run's success_vs_frames.csv (written by results/queue.sh), in <out>/.
     The 3x3 rows' runs were trained by the 3x3 check, whose queue evaluated them on the validation targets
     (eval_seed 7), so their curves on the fixed targets are made here, once for both tables: each run's snapshots
     and final checkpoint evaluated together into results/turn_3x6/check_3x3/evaluation/<run>_curve_2024/, its
     curve written to results/turn_3x6/check_3x3/curves_2024/<run>.csv (skipped where that file exists).

The runs are not copied into <out>: each row is named by where it was trained (ROWS), so nothing is stored twice.
A row with an unfinished run (no checkpoint.pt, or no curve: success_vs_frames.csv, or for the 3x3 rows snapshots)
stops the script, naming the missing runs, before anything is evaluated.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

SEEDS = range(5)
CHECK_3X3 = "results/turn_3x6/check_3x3"
"""The 3x3 check: its runs were evaluated by their queue on the validation targets, so their curves on the fixed
targets are made here (evaluation/<run>_curve_2024/, curves_2024/<run>.csv)."""
ROWS = {  # table -> (row label, run folders relative to the repository root)
    "table1": [
        ("SpikingSoft (dts)", [f"{CHECK_3X3}/runs/mirror_3x3_seed{s}" for s in SEEDS]),
        ("vanilla, ±0.1 N·m", [f"results/table1/mirror/runs/torque_3x3_seed{s}" for s in SEEDS]),
        ("vanilla, ±50 N·m", [f"results/table1/mirror/runs/torque50_3x3_seed{s}" for s in SEEDS]),
        # cpg has no mirror symmetry: the new recipe trains it as the recipe before (tests/test_mirror.py)
        ("CPG", [f"results/table1/runs/cpg_3x3_seed{s}" for s in SEEDS]),
    ],
    "table2": [
        ("1x3, L 2 m", [f"results/table2/mirror/runs/dts_1x3_seed{s}" for s in SEEDS]),
        ("3x3, L 6 m", [f"{CHECK_3X3}/runs/mirror_3x3_seed{s}" for s in SEEDS]),
        ("5x3, L 10 m", [f"results/table2/mirror/runs/dts_5x3_seed{s}" for s in SEEDS]),
        ("3x6, L 6 m", [f"results/turn_3x6/confirm/runs/dts_3x6_seed{s}" for s in SEEDS]),
    ],
}
RANDOM_ROWS = {"random_torque": [], "random_torque50": ["controller.torque_limit=50"]}
FIGURE_BY = {"table1": "method", "table2": "size"}


def curve_here(run: str) -> bool:
    """Whether `run`'s success-against-frames curve on the fixed targets is made by this script."""
    return run.startswith(f"{CHECK_3X3}/runs/")


def curve_csv(run: str) -> str:
    """The curve CSV (python -m spikingsoft.paper curve) of `run` on the fixed targets."""
    return f"{CHECK_3X3}/curves_2024/{Path(run).name}.csv" if curve_here(run) else f"{run}/success_vs_frames.csv"


def snapshots(run: str, root: Path) -> list[str]:
    """`run`'s snapshot checkpoints, by frames."""
    found = sorted((root / run / "snapshots").glob("checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    return [f"{run}/snapshots/{p.name}" for p in found]


def missing_runs(table: str, root: Path) -> list[str]:
    """The run folders of `table` that are not finished: no checkpoint.pt, or no curve (success_vs_frames.csv;
    for a run whose curve is made here, no snapshots)."""
    return [run for _, runs in ROWS[table] for run in runs
            if not ((root / run / "checkpoint.pt").is_file()
                    and (snapshots(run, root) if curve_here(run) else (root / run / "success_vs_frames.csv").is_file()))]


def commands(table: str, episodes: int = 1000, threads: int = 1, python: str = sys.executable,
             root: Path = Path(".")) -> list[list[str]]:
    """The commands that make `table`'s joint evaluation, in order, run from the repository root `root`."""
    out = f"results/{table}/mirror"
    ev = f"{out}/evaluation"
    runs = [run for _, rs in ROWS[table] for run in rs]
    common = [f"episodes={episodes}", "eval_seed=2024", f"threads={threads}"]
    cmds = [[python, "evaluate.py", f"checkpoint=[{','.join(runs)}]", *common, f"hydra.run.dir={ev}"]]
    metrics = [f"{ev}/metrics.json"]
    if table == "table1":
        for name, extra in RANDOM_ROWS.items():
            cmds.append([python, "evaluate.py", "policy=random", "controller=torque", *extra, *common,
                         f"hydra.run.dir={ev}/{name}"])
            metrics.append(f"{ev}/{name}/metrics.json")
    cmds.append([python, "-m", "spikingsoft.paper", table, *metrics, "--out", f"{out}/table.md"])
    for run in [r for r in runs if curve_here(r) and not (root / curve_csv(r)).is_file()]:
        at = f"{CHECK_3X3}/evaluation/{Path(run).name}_curve_2024"
        cmds.append([python, "evaluate.py", f"checkpoint=[{','.join([*snapshots(run, root), run])}]", *common,
                     f"hydra.run.dir={at}"])
        cmds.append([python, "-m", "spikingsoft.paper", "curve", f"{at}/metrics.json", "--out", curve_csv(run)])
    cmds.append([python, "-m", "spikingsoft.figures", "figure4", *runs, "--by", FIGURE_BY[table], "--out", out])
    groups = [f"{label}={','.join(curve_csv(run) for run in rs)}" for label, rs in ROWS[table]]
    cmds.append([python, "-m", "spikingsoft.figures", "success", *groups, "--out", f"{out}/success_vs_frames.png",
                 "--title", f"{'Table I' if table == 'table1' else 'Table II'}: success on the 1000 fixed targets "
                            "against training frames"])
    return cmds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python results/tables_joint.py", description=__doc__.splitlines()[0])
    ap.add_argument("table", choices=sorted(ROWS))
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run none")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per run (default 1000: the paper's)")
    ap.add_argument("--threads", type=int, default=1, help="evaluate.py's threads (default 1)")
    ap.add_argument("--root", default=str(Path(__file__).resolve().parent.parent),
                    help="the repository root the run folders are relative to (default: this checkout)")
    a = ap.parse_args(argv)
    root = Path(a.root)
    todo = missing_runs(a.table, root)
    if todo:
        print(f"tables_joint.py: {len(todo)} run(s) of {a.table} are not finished (a checkpoint.pt and a "
              f"success_vs_frames.csv or snapshots): {', '.join(todo)}; train them with results/queue.sh "
              "(results/tables_mirror_plan.txt, results/turn_3x6/check_3x3_plan.txt) first.", file=sys.stderr)
        return 1
    for cmd in commands(a.table, a.episodes, a.threads, root=root):
        print("+", shlex.join(cmd), flush=True)
        if not a.dry_run and subprocess.run(cmd, cwd=root).returncode != 0:
            print(f"tables_joint.py: {shlex.join(cmd[:3])} ... failed; nothing after it was run.", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
