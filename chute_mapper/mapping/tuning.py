"""The reactive rule with its knobs tuned: the heuristic a learned mapper has to beat (issue 10).

A grid search over ``ReactiveParams`` (sim_node/fallback.py) on validation days of the training groups
(``[VALIDATION_SEED, day]``: never a training or a test day), for the worst group first and the mean second,
the objective DRMARL is selected on. The result is a small YAML file per scenario, shipped in
``chute_mapper/mapping/tuned/`` and written by ``chute-mapper tune-reactive`` (the file records the command,
the grid and the validation figures next to the plain rule's).
"""

from __future__ import annotations

import datetime as dt
import itertools
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Callable, Sequence

import yaml

from chute_mapper.mapping.baselines import ReactivePolicy
from chute_mapper.mapping.evaluation import evaluate, summarise
from sim_node.config import ConfigError, load_yaml
from sim_node.fallback import PLAIN, ReactiveParams
from sim_node.scenario import Scenario
from sim_node.seeds import VALIDATION_SEED

FORMAT = "chute_mapper.tuned_reactive/1"
GRID: dict[str, tuple[float, ...]] = {  # 240 settings; the large floor's best is inside the grid on every knob
    "scale": (0.5, 1.0, 1.5, 2.0),
    "reserve": (0.0, 0.1, 0.25, 0.4, 0.55, 0.7),
    "memory": (0.0, 1.0, 2.0, 4.0, 8.0),
    "min_recirculated": (1.0, 3.0),
}


@dataclass(frozen=True)
class Score:
    params: ReactiveParams
    mean: float  # recirculation rate over the groups' validation days
    worst: float
    worst_group: int  # 1-based


def grid_params(grid: dict[str, Sequence[float]] = GRID) -> list[ReactiveParams]:
    names = [f.name for f in fields(ReactiveParams)]
    unknown = sorted(set(grid) - set(names))
    if unknown:
        raise ConfigError(f"tuning grid: unknown knob(s) {unknown}; the knobs are {names}")
    keys = list(grid)
    return [ReactiveParams(**dict(zip(keys, combo))) for combo in itertools.product(*(grid[k] for k in keys))]


def score(scenario: Scenario, params: ReactiveParams, groups: Sequence[int], days: int,
          seed: int = VALIDATION_SEED) -> Score:
    res = evaluate(scenario.floor(), ReactivePolicy(scenario.config.floor, params), list(groups), days, [seed],
                   scenario.groups.labels)
    s = summarise(res)
    return Score(params, s["mean"], s["worst"], int(s["worst_group"]))


def tune(scenario: Scenario, groups: Sequence[int], days: int, grid: dict[str, Sequence[float]] = GRID,
         progress: Callable[[str], None] | None = None) -> tuple[Score, list[Score]]:
    """Every grid point on the validation days; the best is the lowest worst group, then the lowest mean."""
    scores = []
    candidates = grid_params(grid)
    for i, params in enumerate(candidates):
        scores.append(score(scenario, params, groups, days))
        if progress is not None and (i + 1) % 10 == 0:
            progress(f"tune-reactive: {i + 1}/{len(candidates)} settings tried")
    best = min(scores, key=lambda s: (round(s.worst, 9), round(s.mean, 9), s.params != PLAIN))  # ties: the plain rule
    return best, scores


def write_tuned(path: Path, scenario: Scenario, best: Score, plain: Score, groups: Sequence[int], days: int,
                grid: dict[str, Sequence[float]], command: str) -> Path:
    doc = {
        "format": FORMAT,
        "scenario": {"name": scenario.name, "digest": scenario.config.digest()},
        "params": best.params.to_dict(),
        "validation": {
            "seed": VALIDATION_SEED, "days_per_group": days, "groups": [g + 1 for g in groups],
            "tuned": {"mean": round(best.mean, 6), "worst": round(best.worst, 6), "worst_group": best.worst_group},
            "plain": {"mean": round(plain.mean, 6), "worst": round(plain.worst, 6), "worst_group": plain.worst_group},
        },
        "grid": {k: list(v) for k, v in grid.items()},
        "command": command,
        "created": dt.date.today().isoformat(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def shipped_path(scenario_name: str) -> Path:
    return Path(str(resources.files("chute_mapper.mapping") / "tuned" / f"{scenario_name}.yaml"))


def load_tuned(scenario_name: str, path: Path | None = None) -> ReactiveParams:
    """The tuned knobs of a scenario (the shipped file unless ``path``); ConfigError names the file if wrong."""
    path = shipped_path(scenario_name) if path is None else Path(path)
    if not path.is_file():
        raise ConfigError(f"no tuned reactive rule for scenario '{scenario_name}' ({path} is missing; "
                          f"make it with `chute-mapper tune-reactive --scenario {scenario_name}`)")
    doc = load_yaml(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("params"), dict):
        raise ConfigError(f"{path}: not a tuned reactive rule (format {FORMAT!r} with a 'params' mapping)")
    try:
        return ReactiveParams(**doc["params"])
    except TypeError as exc:
        raise ConfigError(f"{path}: params: {exc}") from None


__all__ = ["GRID", "PLAIN", "Score", "grid_params", "load_tuned", "score", "tune", "write_tuned"]
