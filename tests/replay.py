"""Replaying committed episodes: whether they were played with today's arithmetic, and how far a replay's success
count may lie from the committed success rate when they were not (tests/test_results.py)."""

UNRECORDED = "fused-1"  # the arithmetic of the evaluations written before evaluate.py recorded it (fused.build)


def same_arithmetic(entry: dict, physics: str) -> bool:
    """Whether the episodes of an evaluation (its metrics.json entry or pretrained index entry) were played with
    `physics` (`TargetReaching.physics` of the replay)."""
    return entry.get("physics", UNRECORDED) == physics


def within_noise(got: int, n: int, rate: float) -> bool:
    """Whether `got` successes of n episodes, replayed with a different round-off, are a draw at `rate`, the success
    rate the committed evaluation measured on its 1000 episodes. On the chaotic rod a replay's episodes are all but
    new draws (measured at arithmetic 2 against 1: 39-53 of 64 dts outcomes agree), so the count may lie 3.5
    binomial standard deviations (plus one episode) from n·rate. Over the 28 committed runs evaluated under
    arithmetic 1 (replayed under 2 on 2026-12-20) the largest misses were 51 of 64 at a rate of 59.9% (+3.2
    standard deviations, +2.9 after the one episode) and 37 of 64 at 73.2% (-2.8)."""
    p = min(max(rate, 1 / n), 1 - 1 / n)
    return abs(got - n * rate) <= 3.5 * (n * p * (1 - p)) ** 0.5 + 1
