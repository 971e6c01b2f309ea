"""How much the results report trains and tests: the paper's episode counts (full) and a small end-to-end run."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Plan:
    """How much to train and test: the full plan is the paper's episode counts."""

    name: str
    simplified_episodes: int
    simplified_cb_episodes: int
    simplified_seeds: tuple[int, ...]
    large_episodes: int
    large_cb_episodes: int
    large_group_specific_groups: tuple[int, ...]  # 1-based: one per year and group 20 (the paper's Fig. 10)
    large_seeds: tuple[int, ...]
    test_days_simplified: int
    test_days_large: int
    cb_eval_days: int


PLANS = {
    "full": Plan("full", 300, 300, (0, 1, 2, 3, 4), 200, 40, (1, 7, 13, 20), (0, 1, 2), 5, 2, 3),
    "quick": Plan("quick", 20, 10, (0,), 3, 2, (1, 20), (0,), 1, 1, 1),
}
