"""What the resume tests share: a training run that can be stopped at a chosen episode, as a kill would stop it."""

from __future__ import annotations

from chute_mapper.learning.training.groups import RandomGroups
from chute_mapper.learning.training.loop import train_vdn


class Stop(Exception):
    """Raised where the run is cut short."""


def stop_after(selector, calls: int):
    """Make ``selector`` raise Stop on its ``calls + 1``-th episode draw (in the episode that draw starts)."""
    done = {"n": 0}
    original = selector.episode_group

    def episode_group(rng, n):
        if done["n"] == calls:
            raise Stop
        done["n"] += 1
        return original(rng, n)

    selector.episode_group = episode_group
    return selector


def resumable_run(scenario, cfg, run_dir, stop_at=None):
    """DRMARL (random groups, seed 7) with its checkpoints in ``run_dir``; ``stop_at``: the episode draw it stops at."""
    selector = RandomGroups(len(scenario.groups), seed=[7, 5])
    if stop_at is not None:
        stop_after(selector, stop_at)
    return train_vdn(scenario, cfg, selector, 7, eval_groups=[0, 4, 8], curves_csv=run_dir / "curves.csv",
                     progress=False, run_dir=run_dir)
