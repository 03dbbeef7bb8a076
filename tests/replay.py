"""Replaying committed episodes: whether they were played with today's arithmetic, and how far two success counts
may lie apart when they were not (tests/test_results.py, tests/test_pretrained.py)."""

UNRECORDED = "fused-1"  # the arithmetic of the evaluations written before evaluate.py recorded it (fused.build)


def same_arithmetic(entry: dict, physics: str) -> bool:
    """Whether the episodes of an evaluation (its metrics.json entry or pretrained index entry) were played with
    `physics` (`TargetReaching.physics` of the replay)."""
    return entry.get("physics", UNRECORDED) == physics


def within_noise(got: int, want: int, n: int) -> bool:
    """Two success counts of n episodes played with different round-off: on the chaotic rod the episodes are all but
    independent draws (measured at arithmetic 2 against 1: 39-53 of 64 dts outcomes agree), so the counts may
    differ by the binomial noise of both, here 3.5 standard deviations at their pooled rate (the largest difference
    measured, 37 against 50 of 64, is 2.5)."""
    p = min(max((got + want) / (2 * n), 1 / n), 1 - 1 / n)
    return abs(got - want) <= 3.5 * (2 * n * p * (1 - p)) ** 0.5 + 1
