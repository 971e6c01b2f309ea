"""The results report's training and evaluation, returned as plain data: nothing here writes Markdown or plots,
so a section's numbers can be checked (or rendered another way) without training again."""

from __future__ import annotations

from dataclasses import dataclass, field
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
    member_validation_means,
    own_and_prerequisite_s,
    simulated_steps,
    validation_curve,
    wall_s,
)
from sim_node.induction import GroupSet
from sim_node.scenario import Scenario

Curve = tuple[list[float], list[float]]
ONLINE = "DRMARL (Q_CB refitted online)"  # beyond the paper: Q_CB keeps learning on the policy's own states
SIMPLIFIED_METHODS = ("MARL", "DRMARL (random)", "DRMARL (with Q_CB)", ONLINE, "DRMARL (exhaustive)",
                      "MARL (group-specific)")
LARGE_TRAINING_ROWS = ("MARL (Year 4)", "MARL (all groups)", "DRMARL (random)", "DRMARL (with Q_CB)",
                       "DRMARL (exhaustive)", "MARL (group-specific), all its groups")
TUNED_INDUCTION = "induction (tuned)"
# group-specific MARL is trained without the chute price (its validation mean is better so, measured by the report
# against this variant with the simplified default's price)
GS_PRICED = "MARL (group-specific), with the chute price"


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
    cb_evals_online: list[CBEvaluation]  # per seed: the online-refitted Q_CB on the states of the policy it guided
    split: list[tuple[float, float]]  # per seed: DRMARL (with Q_CB)'s own wall time and its prerequisites'
    baselines: dict[str, list[GroupResult]]  # baseline -> its evaluation
    curves: dict[str, Curve]  # the first seed's validation curves, by method
    cb_curve: Curve  # the first seed's Q_CB training error by episode
    # method -> per seed, the worst group (%) at each validation checkpoint (the learners' checkpoint selection)
    validation_worsts: dict[str, list[list[float]]] = field(default_factory=dict)
    # group-specific MARL with and without the chute price: per seed, the mean over groups of the chosen checkpoints'
    # validation mean (%)
    group_specific_validation: dict[str, list[float]] = field(default_factory=dict)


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
        # trains its own prerequisites, the same seeded MARL and Q_CB as drmarl_cb's (no order between sweep jobs)
        ONLINE: runs("drmarl", sc, base, seed, d / "drmarl_cb_online", group_selection="cb_online"),
        "DRMARL (exhaustive)": runs("drmarl", sc, base, seed, d / "drmarl_exhaustive",
                                              group_selection="exhaustive"),
        "MARL (group-specific)": runs("group-marl", sc, base.with_overrides(chute_price=0.0), seed,
                                      d / "group_specific"),
        GS_PRICED: runs("group-marl", sc, base, seed, d / "group_specific_priced"),
    }


def _evaluate_simplified_seed(sc: Scenario, base: TrainConfig, plan: Plan, paths: dict[str, Path],
                              r: SimplifiedResults) -> None:
    """Test one seed's policies on every group and judge its Q_CB, appending to ``r``."""
    floor, G = sc.floor(), len(sc.groups)
    for m in ("MARL (group-specific)", GS_PRICED):
        r.group_specific_validation.setdefault(m, []).append(float(np.mean(member_validation_means(paths[m]))))
    policies = {}
    for m in SIMPLIFIED_METHODS:
        p = paths[m]
        pol = policies[m] = load_policy(p, sc.config.floor)
        res = evaluate(floor, pol, list(range(G)), plan.test_days_simplified, [0], sc.groups.labels)
        r.per_seed[m].append(group_rates(res))
        r.metrics[m].append({k: np.mean([x.mean(k) for x in res]) for k in ("throughput", "recirculation_amount")})
        r.walls[m].append(wall_s(p))  # DRMARL with Q_CB: includes its MARL exploration policy and Q_CB
        if m != "MARL (group-specific)":
            r.sim_steps[m].append(int(read_manifest(p).training.simulated_steps))
            r.validation_worsts.setdefault(m, []).append(validation_curve(p)[1])
    drcb = paths["DRMARL (with Q_CB)"]
    cb_net = load_model(drcb / "prereq_cb", sc.config.floor).net
    marl_net, own_net = policies["MARL"].net, policies["DRMARL (with Q_CB)"].net
    r.cb_evals.append(evaluate_cb(sc, base, cb_net, marl_net, plan.cb_eval_days, seed=0))
    r.cb_evals_own.append(evaluate_cb(sc, base, cb_net, own_net, plan.cb_eval_days, seed=0, value_net=marl_net))
    online_cb = load_model(paths[ONLINE] / "q_cb_online", sc.config.floor).net
    r.cb_evals_online.append(evaluate_cb(sc, base, online_cb, policies[ONLINE].net, plan.cb_eval_days, seed=0,
                                         value_net=marl_net))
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
                          sim_steps=by_method(), cb_evals=[], cb_evals_own=[], cb_evals_online=[], split=[],
                          baselines={}, curves={}, cb_curve=([], []))
    root = runs.root / "simplified"
    for paths in simplified_paths(plan, runs).values():
        _evaluate_simplified_seed(sc, base, plan, paths, r)
    r.baselines = _simplified_baselines(sc, plan)
    first = root / f"seed_{plan.simplified_seeds[0]}"
    r.curves = {m: validation_curve(p) for m, p in (
        ("MARL", first / "drmarl_cb" / "prereq_cb" / "marl"), ("DRMARL (random)", first / "drmarl_random"),
        ("DRMARL (with Q_CB)", first / "drmarl_cb"), (ONLINE, first / "drmarl_cb_online"),
        ("DRMARL (exhaustive)", first / "drmarl_exhaustive"))}
    r.cb_curve = cb_training_curve(first / "drmarl_cb" / "prereq_cb")
    return r


# ---------------------------------------------------------------------------------------------- large scale
LARGE_LEARNERS = ("MARL (Year 4)", "DRMARL (with Q_CB)", "MARL (all groups)", "DRMARL (random)", "DRMARL (exhaustive)")


@dataclass
class LargeResults:
    """The large-scale floor's measurements over the plan's training seeds and the relative numbers the paper
    reports. A learner's ``res`` pools its seeds' test days (each group's mean is the seed average); its
    ``per_seed`` keeps them apart for the paired comparisons."""

    plan: Plan
    seeds: list[int]
    years: list[int]  # each group's year, in group order
    gs_groups: list[int]  # 0-based groups that have a group-specific MARL policy (first seed only)
    res: dict[str, list[GroupResult]]  # policy -> its evaluation on every group (learners: seeds pooled)
    per_seed: dict[str, list[list[GroupResult]]]  # learner -> its evaluation on every group, one list per seed
    gs_res: list[GroupResult]  # each group-specific policy on its own group
    rel: dict[str, np.ndarray]  # policy -> (group, 3) improvement over MARL (Year 4), as ``relative``
    gs_rel: np.ndarray  # the same for the group-specific policies, on their groups
    degr: np.ndarray  # MARL (Year 4)'s rate per group against its Year-4 mean, in %
    outside: list[str]  # names of the distributions outside the ambiguity set
    ores: dict[str, list[GroupResult]]  # policy -> its evaluation on those distributions (learners: seeds pooled)
    ores_per_seed: dict[str, list[list[GroupResult]]]  # learner -> the same, one list per seed
    cbe: list[CBEvaluation]  # per seed: Q_CB on the MARL (all groups) policy's trajectories
    cbe_own: list[CBEvaluation]  # per seed: Q_CB on DRMARL (with Q_CB)'s own
    training: list[tuple[str, float, object]]  # Fig. 10: method, training wall time (s), simulated steps (seed 1st)
    dr_split: tuple[float, float]  # DRMARL (with Q_CB)'s own wall time and its prerequisites' (first seed)
    exhaustive_s: float  # exhaustive DRMARL's training wall time (first seed)
    curves: dict[str, Curve]  # the first seed's validation curves, by method


def pooled(per_seed: list[list[GroupResult]]) -> list[GroupResult]:
    """One result per group with every seed's test days: its mean is the seed average (equal days per seed)."""
    return [GroupResult(rs[0].policy, rs[0].group, rs[0].label, [d for r in rs for d in r.days])
            for rs in zip(*per_seed)]


def _train_large(sc: Scenario, cfg: TrainConfig, seed: int, gs_groups: list[int] | None, d: Path,
                 runs: RunSet) -> tuple[dict[str, Path], Path | None]:
    """The runs by method (in the report's row order) and the group-specific run (None: ``gs_groups`` None)."""
    years = sc.years()
    y4 = [g for g in range(len(sc.groups)) if years[g] == 4]
    paths = {"MARL (Year 4)": runs("marl", sc, cfg, seed, d / "marl_year4", groups=y4)}
    paths["DRMARL (with Q_CB)"] = runs("drmarl", sc, cfg, seed, d / "drmarl_cb",
                                                 group_selection="cb")
    paths["MARL (all groups)"] = paths["DRMARL (with Q_CB)"] / "prereq_cb" / "marl"
    for name, sel in (("DRMARL (random)", "random"), ("DRMARL (exhaustive)", "exhaustive")):
        paths[name] = runs("drmarl", sc, cfg, seed, d / f"drmarl_{sel}", group_selection=sel)
    if gs_groups is None:
        return paths, None
    return paths, runs("group-marl", sc, cfg, seed, d / "group_specific", groups=gs_groups)


def _large_baselines(sc: Scenario, groups: GroupSet, days: int) -> dict[str, list[GroupResult]]:
    """The rules and the static plans on every group of ``groups`` (they do not depend on a training seed)."""
    fcfg, years = sc.config.floor, sc.years()
    gsc = Scenario(sc.config, groups=groups)
    floor, idx, labels = gsc.floor(), list(range(len(groups))), groups.labels
    rules = {"reactive": ReactivePolicy(fcfg),
             "reactive (tuned)": ReactivePolicy(fcfg, load_tuned(sc.name), name="reactive (tuned)"),
             TUNED_INDUCTION: tuned_induction(sc)}
    if groups is sc.groups:  # the forecasts are per group of the ambiguity set
        rules = {"static (own group's forecast)": ForecastStaticPolicy(fcfg, sc.groups, years, "group"),
                 "static (Year-4 forecast)": ForecastStaticPolicy(fcfg, sc.groups, years, "year4"), **rules}
    return {n: evaluate(floor, p, idx, days, [0], labels) for n, p in rules.items()}


def _learners_on(sc: Scenario, groups: GroupSet, days: int, seeds: dict[int, dict[str, Path]],
                 methods) -> dict[str, list[list[GroupResult]]]:
    """Each learner of each seed on every group of ``groups``, one list per seed."""
    gsc = Scenario(sc.config, groups=groups)
    floor, idx, labels = gsc.floor(), list(range(len(groups))), groups.labels
    return {m: [evaluate(floor, load_policy(paths[m], sc.config.floor), idx, days, [0], labels)
                for paths in seeds.values()] for m in methods}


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


def large_paths(plan: Plan, runs: RunSet) -> dict[int, tuple[dict[str, Path], Path | None]]:
    """Every seed's runs by method and its group-specific run (while ``runs`` collects, only listed).

    Group-specific MARL (one policy per group, the paper's Fig. 10 reference) trains for the first seed only: it
    costs as much as the other methods of a seed together and decides none of the report's comparisons."""
    sc, cfg = Scenario.load("large_scale"), _large_config(plan)
    gs_groups = [g - 1 for g in plan.large_group_specific_groups]
    return {seed: _train_large(sc, cfg, seed, gs_groups if i == 0 else None,
                               runs.root / "large_scale" / f"seed_{seed}", runs)
            for i, seed in enumerate(plan.large_seeds)}


def compute_large(plan: Plan, runs: RunSet) -> LargeResults:
    """Test every method of every seed of the plan (its runs finished) and the baselines."""
    sc, cfg = Scenario.load("large_scale"), _large_config(plan)
    years, days = sc.years(), plan.test_days_large
    gs_groups = [g - 1 for g in plan.large_group_specific_groups]
    by_seed = large_paths(plan, runs)
    seeds = {seed: paths for seed, (paths, _) in by_seed.items()}
    first, gs_path = by_seed[plan.large_seeds[0]]
    per_seed = _learners_on(sc, sc.groups, days, seeds, LARGE_LEARNERS)
    res = {m: pooled(v) for m, v in per_seed.items()} | _large_baselines(sc, sc.groups, days)
    gs_res = evaluate(sc.floor(), load_policy(gs_path, sc.config.floor), gs_groups, days, [0], sc.groups.labels)
    rel, gs_rel, degr = _relative_numbers(res, gs_res, gs_groups, years)
    outside = GroupSet(sc.history.out_of_set_distributions())
    ores_per_seed = _learners_on(sc, outside, days, seeds, ("MARL (Year 4)", "MARL (all groups)", "DRMARL (with Q_CB)"))
    ores = {m: pooled(v) for m, v in ores_per_seed.items()} | _large_baselines(sc, outside, days)
    judged = [_judge_cb(sc, cfg, plan, paths) for paths in seeds.values()]
    paths_t = {**first, "MARL (group-specific), all its groups": gs_path}
    # training time of the first seed only: the other seeds' runs may have shared the cores with more jobs
    training = [(m, wall_s(paths_t[m]), simulated_steps(paths_t[m])) for m in LARGE_TRAINING_ROWS]
    curves = {m: validation_curve(first[m])
              for m in ("MARL (Year 4)", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)")}
    return LargeResults(plan, list(seeds), list(years), gs_groups, res, per_seed, gs_res, rel, gs_rel, degr,
                        [d.name for d in outside.distributions], ores, ores_per_seed, [j[0] for j in judged],
                        [j[1] for j in judged], training, own_and_prerequisite_s(first["DRMARL (with Q_CB)"]),
                        wall_s(first["DRMARL (exhaustive)"]), curves)
