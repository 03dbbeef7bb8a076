"""Where an evaluation's failures lie: near misses, and targets ahead of the snake's start against beside its body.

    python results/failure_split.py EPISODES_CSV [EPISODES_CSV ...]

For each `episodes_<run>.csv` that evaluate.py wrote (one row per episode: target_x, target_y in m, success,
closest = the head's closest approach to the target in m, destroyed), prints one line: the failed episodes, how many
of them came within 0.5 m (a near miss: closer than the r1 = 5 tier, not within the 0.25 m target) or stayed 2 m
or more away, the success rate over targets with x < 0 and with x >= 0, and the x < 0 successes on either side
(y > 0 : y < 0). A fresh snake lies straight along -x with its head at the origin, so a target with x < 0 lies
beside or behind its body and needs a turn; the task is mirror-symmetric (y -> -y), so a policy that turns only one
way shows as a lopsided side count.
"""

import csv
import sys
from pathlib import Path


NEAR_MISS = 0.5
"""m: a failure whose head came closer than this to the target at some time in the episode is a near miss."""


def split(rows: list[dict]) -> dict:
    """The counts and rates for one evaluation's episodes (rows of its episodes CSV, as strings)."""
    failed = [r for r in rows if r["success"] == "0"]
    behind = [r for r in rows if float(r["target_x"]) < 0]
    ahead = [r for r in rows if float(r["target_x"]) >= 0]

    def rate(group: list[dict]) -> float:
        return sum(r["success"] == "1" for r in group) / len(group) if group else float("nan")

    return {
        "episodes": len(rows),
        "failed": len(failed),
        "near_miss": sum(float(r["closest"]) < NEAR_MISS for r in failed),
        "far": sum(float(r["closest"]) >= 2.0 for r in failed),
        "destroyed": sum(r["destroyed"] == "1" for r in rows),
        "behind": len(behind),
        "success_behind": rate(behind),
        "success_ahead": rate(ahead),
        "behind_left": sum(r["success"] == "1" and float(r["target_y"]) > 0 for r in behind),
        "behind_right": sum(r["success"] == "1" and float(r["target_y"]) < 0 for r in behind),
    }


def main(argv: list[str]) -> None:
    if not argv:
        sys.exit(__doc__)
    for f in argv:
        with open(f, newline="") as fh:
            s = split(list(csv.DictReader(fh)))
        name = Path(f).stem.removeprefix("episodes_")
        print(f"{name}: {s['failed']} of {s['episodes']} failed ({s['near_miss']} within 0.5 m, {s['far']} 2 m or "
              f"more away, {s['destroyed']} destroyed); success {100 * s['success_behind']:.1f}% on the "
              f"{s['behind']} targets with x < 0 ({s['behind_left']} : {s['behind_right']} at y > 0 : y < 0), "
              f"{100 * s['success_ahead']:.1f}% on the others")


if __name__ == "__main__":
    main(sys.argv[1:])
