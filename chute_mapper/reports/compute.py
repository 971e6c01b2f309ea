"""The results report's training and evaluation, returned as plain data: nothing here writes Markdown or plots,
so a section's numbers can be checked (or rendered another way) without training again."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.model_io import load_model, read_manifest
from chute_mapper.learning.training.cb import CBEvaluation, evaluate_cb
from chute_mapper.learning.training.config import TrainConfig, default_train_config
from chute_mapper.mapping.baselines import ForecastStaticPolicy, ReactivePolicy, make_baseline
from chute_mapper.mapping.evaluation import GroupResult, evaluate
from chute_mapper.mapping.policy import Policy
from chute_mapper.mapping.tuning import load_tuned
from chute_mapper.reports.plan import Plan
from chute_mapper.reports.runs import (
    RunSet,
    cb_training_curve,
    own_and_prerequisite_s,
    simulated_steps,
    validation_curve,
    wall_s,
)
from sim_node.induction import GroupSet
from sim_node.scenario import Scenario

Curve = tuple[list[float], list[float]]
SIMPLIFIED_METHODS = ("MARL", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)", "MARL (group-specific)")
LARGE_TRAINING_ROWS = ("MARL (Year 4)", "MARL (all groups)", "DRMARL (random)", "DRMARL (with Q_CB)",
                       "DRMARL (exhaustive)", "MARL (group-specific), all its groups")
TUNED_INDUCTION = "induction (tuned)"


def tuned_induction(sc: Scenario) -> Policy:
    """The induction rule with the knobs tuned for ``sc`` (the shipped file), named ``TUNED_INDUCTION``."""
    return make_baseline("tuned_induction", sc.config.floor, scenario=sc.name)


def group_rates(results: list[GroupResult]) -> np.ndarray:
    """Mean recirculation rate of each group, in the order evaluated."""
    return np.array([r.mean("recirculation_rate") for r in results])


def relative(base: GroupResult, new: GroupResult) -> tuple[float, float, float]:
    """Relative improvement of ``new`` over ``base`` in % (rate reduction, throughput increase, amount reduction)."""
    br, nr = base.mean("recirculation_rate"), new.mean("recirculation_rate")
    bt, nt = base.mean("throughput"), new.mean("throughput")
    ba, na = base.mean("recirculation_amount"), new.mean("recirculation_amount")
    return (100 * (br - nr) / br if br else 0.0, 100 * (nt - bt) / bt if bt else 0.0,
            100 * (ba - na) / ba if ba else 0.0)


# ---------------------------------------------------------------------------------------------- simplified
@dataclass
class SimplifiedResults:
    """The simplified floor's measurements: per method one entry per training seed, the baselines once."""

    plan: Plan
    labels: list[str]  # group labels, in group order
    per_seed: dict[str, list[np.ndarray]]  # method -> recirculation rate per group, one array per seed
    metrics: dict[str, list[dict]]  # method -> mean throughput and recirculation amount over groups, per seed
    walls: dict[str, list[float]]  # method -> training wall time (s), prerequisites included, per seed
    sim_steps: dict[str, list[int]]  # method -> simulated steps per seed (none for group-specific MARL)
    cb_evals: list[CBEvaluation]  # per seed: Q_CB on the MARL policy's trajectories
    cb_evals_own: list[CBEvaluation]  # per seed: Q_CB on DRMARL (with Q_CB)'s own
    split: list[tuple[float, float]]  # per seed: DRMARL (with Q_CB)'s own wall time and its prerequisites'
    baselines: dict[str, list[GroupResult]]  # baseline -> its evaluation
    curves: dict[str, Curve]  # the first seed's validation curves, by method
    cb_curve: Curve  # the first seed's Q_CB training error by episode


def _train_simplified_seed(sc: Scenario, base: TrainConfig, seed: int, d: Path, runs: RunSet) -> dict[str, Path]:
    """One seed's runs by method; DRMARL with Q_CB trains first."""
    # DRMARL with Q_CB trains its own prerequisites (MARL on all groups, then Q_CB), exactly as
    # `chute-mapper train --algo drmarl --group-selection cb` does; that MARL policy is the MARL row
    drcb = runs("drmarl", sc, base, seed, d / "drmarl_cb", group_selection="cb")
    return {
        "MARL": drcb / "prereq_cb" / "marl",
        "DRMARL (random)": runs("drmarl", sc, base, seed, d / "drmarl_random",
                                          group_selection="random"),
        "DRMARL (with Q_CB)": drcb,
        "DRMARL (exhaustive)": runs("drmarl", sc, base, seed, d / "drmarl_exhaustive",
                                              group_selection="exhaustive"),
        "MARL (group-specific)": runs("group-marl", sc, base, seed, d / "group_specific"),
    }


def _evaluate_simplified_seed(sc: Scenario, base: TrainConfig, plan: Plan, paths: dict[str, Path],
                              r: SimplifiedResults) -> None:
    """Test one seed's policies on every group and judge its Q_CB, appending to ``r``."""
    floor, G = sc.floor(), len(sc.groups)
    for m, p in paths.items():
        pol = load_policy(p, sc.config.floor)
        res = evaluate(floor, pol, list(range(G)), plan.test_days_simplified, [0], sc.groups.labels)
        r.per_seed[m].append(group_rates(res))
        r.metrics[m].append({k: np.mean([x.mean(k) for x in res]) for k in ("throughput", "recirculation_amount")})
        r.walls[m].append(wall_s(p))  # DRMARL with Q_CB: includes its MARL exploration policy and Q_CB
        if m != "MARL (group-specific)":
            r.sim_steps[m].append(int(read_manifest(p).training.simulated_steps))
    drcb = paths["DRMARL (with Q_CB)"]
    cb_net = load_model(drcb / "prereq_cb", sc.config.floor).net
    marl_net = load_model(paths["MARL"], sc.config.floor).net
    r.cb_evals.append(evaluate_cb(sc, base, cb_net, marl_net, plan.cb_eval_days, seed=0))
    own_net = load_model(drcb, sc.config.floor).net
    r.cb_evals_own.append(evaluate_cb(sc, base, cb_net, own_net, plan.cb_eval_days, seed=0, value_net=marl_net))
    r.split.append(own_and_prerequisite_s(drcb))


def _simplified_baselines(sc: Scenario, plan: Plan) -> dict[str, list[GroupResult]]:
    """The static plans (own forecast, mixture forecast), the reactive rule (plain and tuned) and the tuned
    induction rule on every group."""
    baselines = {
        "static (own group's forecast)": ForecastStaticPolicy(sc.config.floor, sc.groups, sc.years(), "group"),
        "static (mixture forecast)": ForecastStaticPolicy(sc.config.floor, sc.groups, sc.years(), "mixture"),
        "reactive": ReactivePolicy(sc.config.floor),
        "reactive (tuned)": ReactivePolicy(sc.config.floor, load_tuned(sc.name), name="reactive (tuned)"),
        TUNED_INDUCTION: tuned_induction(sc),
    }
    floor, groups = sc.floor(), list(range(len(sc.groups)))
    return {n: evaluate(floor, p, groups, plan.test_days_simplified, [0], sc.groups.labels)
            for n, p in baselines.items()}


def _simplified_config(plan: Plan) -> TrainConfig:
    return (default_train_config("simplified").with_overrides(episodes=plan.simplified_episodes)
            .with_cb(episodes=plan.simplified_cb_episodes))


def simplified_paths(plan: Plan, runs: RunSet) -> dict[int, dict[str, Path]]:
    """Every seed's runs by method (while ``runs`` collects, this only lists them)."""
    sc, base = Scenario.load("simplified"), _simplified_config(plan)
    return {seed: _train_simplified_seed(sc, base, seed, runs.root / "simplified" / f"seed_{seed}", runs)
            for seed in plan.simplified_seeds}


def compute_simplified(plan: Plan, runs: RunSet) -> SimplifiedResults:
    """Test every method of every seed of the plan (its runs finished) and the baselines."""
    sc, base = Scenario.load("simplified"), _simplified_config(plan)
    def by_method() -> dict:
        return {m: [] for m in SIMPLIFIED_METHODS}

    r = SimplifiedResults(plan, list(sc.groups.labels), per_seed=by_method(), metrics=by_method(), walls=by_method(),
                          sim_steps=by_method(), cb_evals=[], cb_evals_own=[], split=[], baselines={}, curves={},
                          cb_curve=([], []))
    root = runs.root / "simplified"
    for paths in simplified_paths(plan, runs).values():
        _evaluate_simplified_seed(sc, base, plan, paths, r)
    r.baselines = _simplified_baselines(sc, plan)
    first = root / f"seed_{plan.simplified_seeds[0]}"
    r.curves = {m: validation_curve(p) for m, p in (
        ("MARL", first / "drmarl_cb" / "prereq_cb" / "marl"), ("DRMARL (random)", first / "drmarl_random"),
        ("DRMARL (with Q_CB)", first / "drmarl_cb"), ("DRMARL (exhaustive)", first / "drmarl_exhaustive"))}
    r.cb_curve = cb_training_curve(first / "drmarl_cb" / "prereq_cb")
    return r


# ---------------------------------------------------------------------------------------------- large scale
@dataclass
class LargeResults:
    """The large-scale floor's measurements (one training seed) and the relative numbers the paper reports."""

    plan: Plan
    seed: int
    years: list[int]  # each group's year, in group order
    gs_groups: list[int]  # 0-based groups that have a group-specific MARL policy
    res: dict[str, list[GroupResult]]  # policy -> its evaluation on every group
    gs_res: list[GroupResult]  # each group-specific policy on its own group
    rel: dict[str, np.ndarray]  # policy -> (group, 3) improvement over MARL (Year 4), as ``relative``
    gs_rel: np.ndarray  # the same for the group-specific policies, on their groups
    degr: np.ndarray  # MARL (Year 4)'s rate per group against its Year-4 mean, in %
    outside: list[str]  # names of the distributions outside the ambiguity set
    ores: dict[str, list[GroupResult]]  # policy -> its evaluation on those distributions
    cbe: CBEvaluation  # Q_CB on the MARL (all groups) policy's trajectories
    cbe_own: CBEvaluation  # Q_CB on DRMARL (with Q_CB)'s own
    training: list[tuple[str, float, object]]  # Fig. 10: method, training wall time (s), simulated steps
    dr_split: tuple[float, float]  # DRMARL (with Q_CB)'s own wall time and its prerequisites'
    exhaustive_s: float  # exhaustive DRMARL's training wall time
    curves: dict[str, Curve]  # validation curves, by method


def _train_large(sc: Scenario, cfg: TrainConfig, seed: int, gs_groups: list[int], d: Path,
                 runs: RunSet) -> tuple[dict[str, Path], Path]:
    """The runs by method (in the report's row order) and the group-specific run."""
    years = sc.years()
    y4 = [g for g in range(len(sc.groups)) if years[g] == 4]
    paths = {"MARL (Year 4)": runs("marl", sc, cfg, seed, d / "marl_year4", groups=y4)}
    paths["DRMARL (with Q_CB)"] = runs("drmarl", sc, cfg, seed, d / "drmarl_cb",
                                                 group_selection="cb")
    paths["MARL (all groups)"] = paths["DRMARL (with Q_CB)"] / "prereq_cb" / "marl"
    for name, sel in (("DRMARL (random)", "random"), ("DRMARL (exhaustive)", "exhaustive")):
        paths[name] = runs("drmarl", sc, cfg, seed, d / f"drmarl_{sel}", group_selection=sel)
    gs_path = runs("group-marl", sc, cfg, seed, d / "group_specific", groups=gs_groups)
    return paths, gs_path


def _evaluate_large(sc: Scenario, plan: Plan, paths: dict[str, Path], gs_path: Path,
                    gs_groups: list[int]) -> tuple[dict[str, list[GroupResult]], list[GroupResult]]:
    """Every policy on every group (learners first, then the baselines), and group-specific MARL on its groups."""
    floor, fcfg, years, days, labels = sc.floor(), sc.config.floor, sc.years(), plan.test_days_large, sc.groups.labels
    groups = list(range(len(sc.groups)))
    res = {m: evaluate(floor, load_policy(p, fcfg), groups, days, [0], labels) for m, p in paths.items()}
    gs_res = evaluate(floor, load_policy(gs_path, fcfg), gs_groups, days, [0], labels)
    res["static (own group's forecast)"] = evaluate(floor, ForecastStaticPolicy(fcfg, sc.groups, years, "group"),
                                                    groups, days, [0], labels)
    res["static (Year-4 forecast)"] = evaluate(floor, ForecastStaticPolicy(fcfg, sc.groups, years, "year4"),
                                               groups, days, [0], labels)
    res["reactive"] = evaluate(floor, ReactivePolicy(fcfg), groups, days, [0], labels)
    res["reactive (tuned)"] = evaluate(floor, ReactivePolicy(fcfg, load_tuned(sc.name), name="reactive (tuned)"),
                                       groups, days, [0], labels)
    res[TUNED_INDUCTION] = evaluate(floor, tuned_induction(sc), groups, days, [0], labels)
    return res, gs_res


def _outside_set(sc: Scenario, plan: Plan, paths: dict[str, Path]) -> tuple[list[str], dict[str, list[GroupResult]]]:
    """The learners and the rules (reactive, plain and tuned; tuned induction) on the distributions outside the
    ambiguity set (Fig. 8)."""
    outside = sc.history.out_of_set_distributions()
    osc = Scenario(sc.config, groups=GroupSet(outside))
    ofloor, groups = osc.floor(), list(range(len(outside)))
    ores = {m: evaluate(ofloor, load_policy(paths[m], sc.config.floor), groups, plan.test_days_large, [0],
                        osc.groups.labels)
            for m in ("MARL (Year 4)", "MARL (all groups)", "DRMARL (with Q_CB)")}
    ores["reactive"] = evaluate(ofloor, ReactivePolicy(sc.config.floor), groups, plan.test_days_large, [0],
                                osc.groups.labels)
    ores["reactive (tuned)"] = evaluate(ofloor, ReactivePolicy(sc.config.floor, load_tuned(sc.name)), groups,
                                        plan.test_days_large, [0], osc.groups.labels)
    ores[TUNED_INDUCTION] = evaluate(ofloor, tuned_induction(sc), groups, plan.test_days_large, [0],
                                     osc.groups.labels)
    return [dist.name for dist in outside], ores


def _relative_numbers(res: dict[str, list[GroupResult]], gs_res: list[GroupResult], gs_groups: list[int],
                      years: list[int]) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Improvements over MARL (Year 4) per policy and group, the group-specific ones, and MARL (Year 4)'s
    degradation on the other years (Fig. 6)."""
    base = res["MARL (Year 4)"]
    rel = {m: np.array([relative(b, n) for b, n in zip(base, rr)]) for m, rr in res.items() if m != "MARL (Year 4)"}
    gs_rel = np.array([relative(base[g], r) for g, r in zip(gs_groups, gs_res)])
    y, base_rates = np.array(years), group_rates(base)
    y4_mean = base_rates[y == 4].mean()
    return rel, gs_rel, 100 * (base_rates - y4_mean) / y4_mean


def _judge_cb(sc: Scenario, cfg: TrainConfig, plan: Plan, paths: dict[str, Path]) -> tuple[CBEvaluation, CBEvaluation]:
    """Q_CB on the MARL (all groups) policy's trajectories and on DRMARL (with Q_CB)'s own (Fig. 9)."""
    cb_net = load_model(paths["DRMARL (with Q_CB)"] / "prereq_cb", sc.config.floor).net
    marl_net = load_model(paths["MARL (all groups)"], sc.config.floor).net
    cbe = evaluate_cb(sc, cfg, cb_net, marl_net, plan.cb_eval_days, seed=0)
    own_net = load_model(paths["DRMARL (with Q_CB)"], sc.config.floor).net
    return cbe, evaluate_cb(sc, cfg, cb_net, own_net, plan.cb_eval_days, seed=0, value_net=marl_net)


def _large_config(plan: Plan) -> TrainConfig:
    return (default_train_config("large_scale").with_overrides(episodes=plan.large_episodes)
            .with_cb(episodes=plan.large_cb_episodes))


def large_paths(plan: Plan, runs: RunSet) -> tuple[dict[str, Path], Path]:
    """The first seed's runs by method and its group-specific run (while ``runs`` collects, only listed)."""
    sc, seed = Scenario.load("large_scale"), plan.large_seeds[0]
    gs_groups = [g - 1 for g in plan.large_group_specific_groups]
    return _train_large(sc, _large_config(plan), seed, gs_groups, runs.root / "large_scale" / f"seed_{seed}", runs)


def compute_large(plan: Plan, runs: RunSet) -> LargeResults:
    """Test every method of the plan's first seed (its runs finished) and the baselines."""
    sc, cfg = Scenario.load("large_scale"), _large_config(plan)
    seed, years = plan.large_seeds[0], sc.years()
    gs_groups = [g - 1 for g in plan.large_group_specific_groups]
    paths, gs_path = large_paths(plan, runs)
    res, gs_res = _evaluate_large(sc, plan, paths, gs_path, gs_groups)
    rel, gs_rel, degr = _relative_numbers(res, gs_res, gs_groups, years)
    outside, ores = _outside_set(sc, plan, paths)
    cbe, cbe_own = _judge_cb(sc, cfg, plan, paths)
    paths_t = {**paths, "MARL (group-specific), all its groups": gs_path}
    training = [(m, wall_s(paths_t[m]), simulated_steps(paths_t[m])) for m in LARGE_TRAINING_ROWS]
    curves = {m: validation_curve(paths[m])
              for m in ("MARL (Year 4)", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)")}
    return LargeResults(plan, seed, list(years), gs_groups, res, gs_res, rel, gs_rel, degr, outside, ores, cbe,
                        cbe_own, training, own_and_prerequisite_s(paths["DRMARL (with Q_CB)"]),
                        wall_s(paths["DRMARL (exhaustive)"]), curves)
