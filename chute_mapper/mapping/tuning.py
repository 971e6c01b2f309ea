"""The heuristics with their knobs tuned: what a learned mapper has to beat (issue 10).

Two rules (``RULES``): ``reactive`` (``ReactiveParams``, sim_node/fallback.py: the rule the floor falls back on) and
``induction`` (``InductionParams``, mapping/induction_rule.py: sized from the previous step's induction, the input
the ``induction`` observation gives a learned policy). A grid search over a rule's knobs on validation days of the
training groups (``[VALIDATION_SEED, day]``: never a training or a test day), for the worst group first and the mean
second, the objective DRMARL is selected on. The result is a small YAML file per scenario and rule, shipped in
``chute_mapper/mapping/tuned/`` (``<scenario>.yaml`` for reactive, ``<scenario>_induction.yaml``) and written by
``chute-mapper tune-reactive [--rule induction]`` (the file records the command, the grid and the validation figures
next to the plain rule's).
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
from chute_mapper.mapping.induction_rule import PLAIN_INDUCTION, InductionParams, InductionRulePolicy
from chute_mapper.mapping.policy import Policy
from sim_node.config import ConfigError, FloorConfig, load_yaml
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
INDUCTION_GRID: dict[str, tuple[float, ...]] = {  # 168 settings; the load share matters most (docs/results.md)
    "scale": (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.1, 1.25, 1.5, 2.0, 3.0),
    "reserve": (0.0, 0.1, 0.25),
    "recirc_weight": (0.0, 0.5, 1.0, 2.0),
}


@dataclass(frozen=True)
class Rule:
    """A tunable heuristic: its knobs, their grid and plain setting, its file format and shipped file's suffix."""

    name: str
    params: type
    plain: object
    grid: dict[str, tuple[float, ...]]
    format: str
    suffix: str

    def policy(self, cfg: FloorConfig, params) -> Policy:
        return ReactivePolicy(cfg, params) if self.name == "reactive" else InductionRulePolicy(cfg, params)


RULES: dict[str, Rule] = {
    "reactive": Rule("reactive", ReactiveParams, PLAIN, GRID, FORMAT, ""),
    "induction": Rule("induction", InductionParams, PLAIN_INDUCTION, INDUCTION_GRID, "chute_mapper.tuned_induction/1",
                      "_induction"),
}


def rule_of(params) -> Rule:
    for rule in RULES.values():
        if isinstance(params, rule.params):
            return rule
    raise TypeError(f"no tunable rule has parameters of type {type(params).__name__}")


def get_rule(name: str) -> Rule:
    if name not in RULES:
        raise ConfigError(f"rule must be one of {sorted(RULES)}, got {name!r}")
    return RULES[name]


@dataclass(frozen=True)
class Score:
    params: ReactiveParams | InductionParams
    mean: float  # recirculation rate over the groups' validation days
    worst: float
    worst_group: int  # 1-based


def grid_params(grid: dict[str, Sequence[float]] = GRID, rule: str = "reactive") -> list:
    params = get_rule(rule).params
    names = [f.name for f in fields(params)]
    unknown = sorted(set(grid) - set(names))
    if unknown:
        raise ConfigError(f"tuning grid: unknown knob(s) {unknown}; the knobs are {names}")
    keys = list(grid)
    return [params(**dict(zip(keys, combo))) for combo in itertools.product(*(grid[k] for k in keys))]


def score(scenario: Scenario, params, groups: Sequence[int], days: int, seed: int = VALIDATION_SEED) -> Score:
    policy = rule_of(params).policy(scenario.config.floor, params)
    res = evaluate(scenario.floor(), policy, list(groups), days, [seed], scenario.groups.labels)
    s = summarise(res)
    return Score(params, s["mean"], s["worst"], int(s["worst_group"]))


def tune(scenario: Scenario, groups: Sequence[int], days: int, grid: dict[str, Sequence[float]] | None = None,
         progress: Callable[[str], None] | None = None, rule: str = "reactive") -> tuple[Score, list[Score]]:
    """Every grid point on the validation days; the best is the lowest worst group, then the lowest mean."""
    r = get_rule(rule)
    scores = []
    candidates = grid_params(r.grid if grid is None else grid, rule)
    for i, params in enumerate(candidates):
        scores.append(score(scenario, params, groups, days))
        if progress is not None and (i + 1) % 10 == 0:
            progress(f"tune-reactive: {i + 1}/{len(candidates)} settings of the {rule} rule tried")
    best = min(scores, key=lambda s: (round(s.worst, 9), round(s.mean, 9), s.params != r.plain))  # ties: plain
    return best, scores


def write_tuned(path: Path, scenario: Scenario, best: Score, plain: Score, groups: Sequence[int], days: int,
                grid: dict[str, Sequence[float]], command: str) -> Path:
    doc = {
        "format": rule_of(best.params).format,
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


def shipped_path(scenario_name: str, rule: str = "reactive") -> Path:
    name = f"{scenario_name}{get_rule(rule).suffix}.yaml"
    return Path(str(resources.files("chute_mapper.mapping") / "tuned" / name))


def load_tuned(scenario_name: str, path: Path | None = None, rule: str = "reactive"):
    """The tuned knobs of a scenario's rule (the shipped file unless ``path``); ConfigError names the file if wrong."""
    r = get_rule(rule)
    path = shipped_path(scenario_name, rule) if path is None else Path(path)
    if not path.is_file():
        flag = "" if rule == "reactive" else f" --rule {rule}"
        raise ConfigError(f"no tuned {rule} rule for scenario '{scenario_name}' ({path} is missing; "
                          f"make it with `chute-mapper tune-reactive --scenario {scenario_name}{flag}`)")
    doc = load_yaml(path)
    if not isinstance(doc, dict) or doc.get("format") != r.format or not isinstance(doc.get("params"), dict):
        raise ConfigError(f"{path}: not a tuned {rule} rule (format {r.format!r} with a 'params' mapping)")
    try:
        return r.params(**doc["params"])
    except TypeError as exc:
        raise ConfigError(f"{path}: params: {exc}") from None


__all__ = ["GRID", "INDUCTION_GRID", "PLAIN", "RULES", "Rule", "Score", "get_rule", "grid_params", "load_tuned",
           "rule_of", "score", "shipped_path", "tune", "write_tuned"]
