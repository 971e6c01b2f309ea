"""The small plans the sweep tests run serially here and on Ray in a subprocess (test/sweep_driver.py)."""

from pathlib import Path

from chute_mapper.learning.training.config import default_train_config
from chute_mapper.sweep.jobs import EvalSpec, Plan, TrainSpec


def _cfg():
    return default_train_config("simplified").with_overrides(episodes=3, learning_starts=20, eval_every=0)


def small_plan(root: Path) -> Plan:
    """Two short training jobs and an evaluation of the reactive rule."""
    jobs = [
        TrainSpec("marl", "marl", "simplified", 3, _cfg(), root / "marl", groups=(0, 1)),
        TrainSpec("drmarl_random", "drmarl", "simplified", 4, _cfg(), root / "drmarl_random",
                  group_selection="random"),
        EvalSpec("reactive", "reactive", "simplified", (0, 8), 1, (0,), root / "reactive.json"),
    ]
    return Plan(jobs, root / "logs")


def failing_plan(root: Path) -> Plan:
    """A job that cannot run (its exploration policy does not exist) before one that can."""
    jobs = [
        TrainSpec("cb_without_policy", "cb", "simplified", 0, _cfg(), root / "cb", marl_model=root / "nowhere"),
        TrainSpec("marl", "marl", "simplified", 3, _cfg(), root / "marl", groups=(0,)),
    ]
    return Plan(jobs, root / "logs")
