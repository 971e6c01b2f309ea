"""Seeds of a run's days. The in-process runner, the simulator node and the replay all draw a day from
these, so day ``d`` of seed ``s`` is the same day wherever it runs (the ROS-equals-in-process test relies on it)."""

from __future__ import annotations


def day_seed(seed: int, day: int) -> list[int]:
    """Seed of the floor's induction on day ``day`` of a run: every day differs, every run repeats."""
    return [int(seed), int(day)]


def policy_seed(seed: int, day: int) -> list[int]:
    """Seed of a policy's own randomness on that day (the random baseline, exploration)."""
    return [int(seed), int(day), 1]


VALIDATION_SEED = 900001  # validation days (checkpoint selection, tuning): [VALIDATION_SEED, day]
# choosing among trained models (the shipping rule, chute_mapper/reports/ship_models.py): validation days that no
# checkpoint selection or rule tuning saw, so the choice does not reward the luck of those selections
SELECTION_SEED = 900002
