"""The pre-registered seed sets (docs/ARCHITECTURE.md, "Seeds"): development seeds are for tests,
tuning and commit messages; evaluation seeds are only ever measured, so a number reported on them
was not tuned on them. Every bench report says which set its seeds came from."""

from __future__ import annotations

from collections.abc import Sequence

DEVELOPMENT = range(0, 1000)
EVALUATION = range(1000, 2000)
DEFAULT_BENCH_SEEDS = "1000-1019"  # the first 20 evaluation seeds


def seed_set(seeds: Sequence[int]) -> str:
    """Which pre-registered set `seeds` belong to, in words for a report."""
    if seeds and all(s in EVALUATION for s in seeds):
        return (
            f"evaluation seeds (the set {EVALUATION.start}–{EVALUATION.stop - 1}, never used in "
            "development: no task, physics, rendering or parameter was tuned on them)"
        )
    if seeds and all(s in DEVELOPMENT for s in seeds):
        return (
            f"development seeds (the set {DEVELOPMENT.start}–{DEVELOPMENT.stop - 1}, used for tests and "
            "tuning: read these numbers as a check, not as a result)"
        )
    return (
        "a mix of development and other seeds: not a pre-registered set, so these numbers may reflect tuning"
    )
