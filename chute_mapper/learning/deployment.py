"""Is a learned mapper worth deploying? Its figures next to the plain and the tuned reactive rule, and the tuned
induction rule (mapping/induction_rule.py) where the scenario has one, on validation days, kept in the shipped
model's manifest and said out loud where the model is used.

The rule (issue 10): a model beats a rule when both its mean and its worst-group recirculation rate are lower
on the same validation days: ``SELECTION_DAYS`` of every group from ``[SELECTION_SEED, day]``, never training or
test days, nor the days that chose the model's checkpoint or tuned the rules (``VALIDATION_SEED``): a model and a
rule picked on those days would each carry the luck of that pick. A shipped model that
does not beat the tuned reactive rule, or the tuned induction rule, is still shipped, with a warning that
``chute-mapper evaluate --model default`` prints and the mapper publishes on ``/mapper/info``; nothing hides it.
"""

from __future__ import annotations

from pathlib import Path

from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.manifest import Manifest
from chute_mapper.mapping.baselines import ReactivePolicy, make_baseline
from chute_mapper.mapping.evaluation import evaluate, summarise
from chute_mapper.mapping.tuning import load_tuned
from sim_node.config import ConfigError, ScenarioConfig
from sim_node.scenario import Scenario
from sim_node.seeds import SELECTION_SEED

KEY = "deployment_check"
# days per group: candidates for shipping differ by hundredths of a point, and 2 days per group (what checkpoint
# selection uses) picked on the large floor a model that was the worst of its lever on the test days
SELECTION_DAYS = 6


def _figures(scenario: Scenario, policy, days: int, seed: int) -> dict:
    groups = list(range(len(scenario.groups)))
    s = summarise(evaluate(scenario.floor(), policy, groups, days, [seed], scenario.groups.labels))
    return {"mean": round(s["mean"], 6), "worst": round(s["worst"], 6), "worst_group": int(s["worst_group"])}


def _beats(a: dict, b: dict) -> bool:
    return a["mean"] < b["mean"] and a["worst"] < b["worst"]


def deployment_check(scenario: Scenario, model: str | Path, days: int = SELECTION_DAYS,
                     seed: int = SELECTION_SEED) -> dict:
    """The model, the reactive rule, the tuned reactive rule and (if the scenario has it) the tuned induction rule on
    ``days`` validation days of every group from ``seed``."""
    cfg = scenario.config.floor
    fig = {
        "model": _figures(scenario, load_policy(model, cfg), days, seed),
        "reactive": _figures(scenario, ReactivePolicy(cfg), days, seed),
        "reactive (tuned)": _figures(scenario, ReactivePolicy(cfg, load_tuned(scenario.name)), days, seed),
    }
    try:
        induction = make_baseline("tuned_induction", cfg, scenario=scenario.name)
    except ConfigError:  # no tuned induction rule shipped for this scenario
        induction = None
    if induction is not None:
        fig["induction (tuned)"] = _figures(scenario, induction, days, seed)
    return {
        "seed": seed, "days_per_group": days, "groups": "all", **fig,
        "beats_reactive": _beats(fig["model"], fig["reactive"]),
        "beats_tuned_reactive": _beats(fig["model"], fig["reactive (tuned)"]),
        **({"beats_tuned_induction": _beats(fig["model"], fig["induction (tuned)"])} if induction is not None else {}),
        "rule": "beats a rule = lower mean AND lower worst-group recirculation rate on the same validation days",
    }


def beats_every_tuned_rule(check: dict) -> bool:
    return bool(check.get("beats_tuned_reactive")) and check.get("beats_tuned_induction", True) is not False


def warning(manifest: Manifest) -> str | None:
    """One line for users when the model is not better than a tuned rule it was checked against (None when it beats
    them all, or was never checked): the rules it does not beat, and the better one to run instead."""
    check = manifest.extra.get(KEY)
    if not isinstance(check, dict) or beats_every_tuned_rule(check):
        return None
    m = check["model"]
    lost = [(key, policy) for key, policy, flag in (("reactive (tuned)", "tuned_reactive", "beats_tuned_reactive"),
                                                    ("induction (tuned)", "tuned_induction", "beats_tuned_induction"))
            if check.get(flag) is False]
    rules = "; ".join(f"tuned {key.split()[0]}: mean {100 * check[key]['mean']:.2f}%, worst group "
                      f"{100 * check[key]['worst']:.2f}%" for key, _ in lost)
    best = min(lost, key=lambda kp: (check[kp[0]]["worst"], check[kp[0]]["mean"]))[1]
    names = " or ".join(f"the tuned {key.split()[0]} rule" for key, _ in lost)
    return (f"this model does not beat {names} on validation days (model: mean {100 * m['mean']:.2f}%, worst group "
            f"{100 * m['worst']:.2f}%; {rules}): the floor is better off with `{best}`")


def scenario_warning(manifest: Manifest, config: ScenarioConfig) -> str | None:
    """One line when the model was trained on a floor of the same shape but other parameters (another scenario
    digest): the mapper logs it, ``chute-mapper evaluate`` prints it; each after "model PATH "."""
    trained = manifest.scenario_digest
    if not trained or trained == config.digest():
        return None
    return (f"was trained on scenario '{manifest.scenario_name}' digest {trained}; this floor is '{config.name}' "
            f"digest {config.digest()} (same shape, other parameters)")
