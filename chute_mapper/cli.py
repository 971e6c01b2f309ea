"""``chute-mapper``: one command-line entry point with subcommands.

Errors in what the user gave (a scenario file, a group number, a model directory) are printed as one
line naming the input, with exit status 2; a traceback means a bug.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import sys
from pathlib import Path
from statistics import median
from typing import Sequence

from tqdm import tqdm

from chute_mapper.learning.model_io import ModelError, resolve_model
from chute_mapper.learning.training.config import SELECTIONS
from chute_mapper.mapping.baselines import BASELINES, ForecastStaticPolicy, forecast_distribution, make_baseline
from chute_mapper.mapping.evaluation import format_table
from chute_mapper.mapping.guard import GUARDS
from chute_mapper.mapping.runner import RunResult, simulate
from sim_node.arguments import OneLineParser, argument, int_list
from sim_node.config import DEFAULT_SCENARIO, SCENARIO_HELP, ConfigError
from sim_node.errors import InputError
from sim_node.params import at_least, directory_path
from sim_node.scenario import Scenario

SUMMARY = (
    "Chute mapping for a robotic sortation floor: simulate days of the floor, train and evaluate the policies "
    "that assign chutes to destinations, tune the reactive baseline, and look into recorded bags. Each command "
    "has its own --help. A mistake in what you give (a scenario, a group, a model directory) is reported on one "
    "line with exit status 2."
)


class UsageError(InputError):
    """Bad input from the user; printed without a traceback."""


class DayBar:
    """``evaluate``'s ``on_day`` as a progress bar on stderr: one bar per evaluation, opened at its first test day
    and closed after its last."""

    def __init__(self, desc: str, enabled: bool = True):
        self.desc, self.enabled, self.bar = desc, enabled, None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            self.bar = tqdm(total=total, desc=self.desc, unit="day", file=sys.stderr, leave=False, dynamic_ncols=True)
        self.bar.update(1)
        if done >= total:
            self.bar.close()
            self.bar = None


def _load_scenario(name: str) -> Scenario:
    try:
        return Scenario.load(name)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None


def cmd_simulate(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args.scenario)
    try:
        g = scenario.group_index(args.group)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cfg = scenario.config.floor
    try:
        forecast = None
        if args.policy == "static":
            forecast = forecast_distribution(scenario.groups, scenario.years(), args.forecast, g)
        policy = make_baseline(args.policy, cfg, forecast, seed=args.seed, scenario=scenario.name)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    result = simulate(scenario.floor(), policy, g, args.days, args.seed)
    print_run(result, scenario, args.json, extra={"forecast": args.forecast if args.policy == "static" else None})
    return 0


def print_run(result: RunResult, scenario: Scenario, as_json: bool, extra: dict | None = None) -> None:
    if as_json:
        out = {
            "scenario": scenario.name,
            "policy": result.policy,
            "group": result.group,
            "group_label": scenario.groups.labels[result.group - 1],
            "seed": result.seed,
            "days": [d.to_dict() for d in result.days],
            "mean": result.mean(),
        }
        out.update({k: v for k, v in (extra or {}).items() if v is not None})
        print(json.dumps(out, indent=2))
        return
    label = scenario.groups.labels[result.group - 1]
    print(f"scenario {scenario.name}, policy {result.policy}, group {result.group} ({label}), seed {result.seed}")
    rows = [(str(i), d.to_dict()) for i, d in enumerate(result.days)]
    rows.append(("mean", result.mean()))
    print(format_table(rows))


def _check_out(out: Path, force: bool) -> None:
    """A finished model is not trained over without --force; a stopped run is continued from its checkpoint (and
    its finished parts) unless --force starts it over."""
    from chute_mapper.learning.model_io import read_manifest
    from chute_mapper.learning.training.resume import CHECKPOINT

    try:
        read_manifest(out)
        finished = True
    except ModelError:
        finished = False
    if finished and not force:
        raise UsageError(f"{out} already holds a finished model; give another --out, or --force to train it again")
    if not force and any(p.name == CHECKPOINT for p in out.glob("**/")):
        print(f"continuing the stopped run in {out} from its last checkpoint", flush=True)


def _trains_qcb(args: argparse.Namespace) -> bool:
    """Whether the run trains Q_CB: ``cb`` itself, or ``drmarl --group-selection cb|cb_online`` given no
    --cb-model."""
    return args.algo == "cb" or (args.algo == "drmarl" and args.group_selection in ("cb", "cb_online")
                                 and not args.cb_model)


def _train_config(args: argparse.Namespace, scenario_name: str):
    """The scenario's training config, then --config's file, then --episodes and --cb-episodes."""
    from chute_mapper.learning.training.config import default_train_config, load_train_config

    if args.cb_episodes is not None and not _trains_qcb(args):
        raise UsageError("--cb-episodes: only --algo cb, and --algo drmarl --group-selection cb|cb_online without "
                         "--cb-model, train Q_CB")
    cfg = default_train_config(scenario_name)
    if args.config:
        cfg = load_train_config(args.config, cfg)
    if args.episodes is not None:
        cfg = cfg.with_overrides(episodes=args.episodes)
    if args.cb_episodes is not None:
        cfg = cfg.with_cb(episodes=args.cb_episodes)
    return cfg


def _episodes(n: int, flag: str) -> str:
    return f"{n} episode{'' if n == 1 else 's'}, {flag}"


def _say_what_trains(args: argparse.Namespace, cfg) -> None:
    """On stderr, before a run that trains Q_CB: its stages and the episodes of each (and which flag sets them)."""
    if not _trains_qcb(args):
        return
    qcb = f"Q_CB ({_episodes(cfg.cb.episodes, '--cb-episodes')})"
    if args.algo == "cb" and args.marl_model:
        stages = f"{qcb}, exploring with {args.marl_model} (--episodes does not apply)"
    else:
        flag = "the config's cb.marl_episodes" if cfg.cb.marl_episodes else "--episodes"
        stages = f"the exploring MARL policy ({_episodes(cfg.cb.marl_episodes or cfg.episodes, flag)}), then {qcb}"
    if args.algo == "drmarl":
        stages += f", then DRMARL ({_episodes(cfg.episodes, '--episodes')})"
    print(f"training {stages}", file=sys.stderr, flush=True)


def cmd_train(args: argparse.Namespace) -> int:
    from chute_mapper.learning.training.loop import reward_scale
    from chute_mapper.learning.training.train import TrainJob, parse_groups, run_job
    from chute_mapper.mapping.evaluation import days_reported_to

    seed_transitions, extra = None, None
    if args.from_bags:
        from chute_mapper.bag.bagfile import BagError
        from chute_mapper.learning.training.offline import load_recorded, transitions

        held: list[str] = []  # a bag skipped: said once the others load (a failure names every reason itself)
        try:
            data = load_recorded(args.from_bags, args.grouping, strict=args.strict, log=held.append)
        except (BagError, ConfigError) as exc:
            raise UsageError(str(exc)) from None
        for line in held:
            print(line, file=sys.stderr)
        scenario = data.scenario
        seed_transitions = transitions(data, reward_scale(scenario))
        extra = {"from_bags": {
            "path": str(args.from_bags), "bags": [str(b) for b in data.bags], "days": len(data.days),
            "dates": [d.date.isoformat() for d in data.days], "groups": scenario.groups.labels,
            "grouping": str(args.grouping) if args.grouping else "week number", "skipped": data.skipped,
            "seed_transitions": len(seed_transitions),
        }}
        print(f"{len(data.days)} recorded days from {len(data.bags)} bag(s) in {len(scenario.groups)} groups "
              f"({', '.join(scenario.groups.labels)}); {len(seed_transitions)} recorded transitions seed the "
              "replay buffer" + (f"; skipped {len(data.skipped)} bag(s)" if data.skipped else ""))
        print(_recorded_days_against_default(data))
    else:
        scenario = _load_scenario(args.scenario)
    try:
        cfg = _train_config(args, scenario.name)
        if seed_transitions is not None and cfg.observation != "paper":  # recorded states in the model's features
            from chute_mapper.learning.observation import training_observation

            seed_transitions = transitions(data, reward_scale(scenario),
                                           training_observation(cfg.observation, scenario.name))
        groups = parse_groups(args.groups, scenario)
        if args.algo == "drmarl" and args.group_selection is None:
            raise UsageError(f"--algo drmarl needs --group-selection {'|'.join(SELECTIONS)}")
        _check_out(Path(args.out), args.force)
        if not args.no_progress:
            _say_what_trains(args, cfg)
        job = TrainJob(
            args.algo, scenario, cfg, args.seed, Path(args.out), groups=groups, group_selection=args.group_selection,
            marl_model=Path(args.marl_model) if args.marl_model else None,
            cb_model=Path(args.cb_model) if args.cb_model else None,
            command=args.command_line, summary_days=args.summary_days, progress=not args.no_progress,
            seed_transitions=seed_transitions, extra_manifest=extra, resume=not args.force,
        )
        # validation runs during training and the manifest's test days show a bar too
        with days_reported_to(DayBar("evaluating", enabled=not args.no_progress)):
            run = run_job(job)
    except (ConfigError, ModelError) as exc:
        raise UsageError(str(exc)) from None
    if args.from_bags:  # the groups it learned from the recorded days, for its shift monitor
        from chute_mapper.learning.monitor_io import attach_groups

        attach_groups(run.path, scenario.groups)
    print(f"wrote {run.path} ({run.manifest.kind}, {run.manifest.training.wall_s:.1f} s of training)")
    ev = run.manifest.evaluation
    if ev and "mean_recirculation_rate" in ev:
        print(
            f"test days: mean recirculation {100 * ev['mean_recirculation_rate']:.2f}% "
            f"+- {100 * ev['std_recirculation_rate']:.2f}%, "
            f"worst group {ev['worst_group']}: {100 * ev['worst_recirculation_rate']:.2f}%"
        )
    elif ev and "abs_error_pct" in ev:
        print(f"Q_CB on test days: mean abs error {ev['abs_error_pct']:.3f}% of a step's packages, "
              f"worst group found {100 * ev['argmin_hit_rate']:.1f}% of steps")
    return 0


def _recorded_days_against_default(data) -> str:
    """Which recorded days fall outside the ambiguity set of the recorded floor's shipped default model (its shift
    monitor flags them): a line for ``train --from-bags``."""
    from chute_mapper.learning.monitor_io import load_monitor

    cfg = data.scenario.config
    try:
        path = resolve_model("default", cfg.name)
        monitor = load_monitor(path, cfg.floor)
    except InputError as exc:
        return f"shift check against the default model skipped: {exc}"
    flagged = [d for d in data.days if monitor.run_day(d.arrivals)[-1].flagged_since is not None]
    head = (f"retraining recommended: {len(flagged)} of {len(data.days)} recorded days fall outside the default "
            f"model's set" if flagged else f"all {len(data.days)} recorded days are inside the default model's set")
    dates = ", ".join(d.date.isoformat() for d in flagged[:8]) + (" ..." if len(flagged) > 8 else "")
    return (f"{head} ({path}; its shift monitor, false-alarm rate {monitor.calibration.alpha:g} per in-set day)"
            + (f": {dates}" if flagged else ""))


def _warn_if_not_worth_deploying(policy, path: Path, scenario: Scenario) -> None:
    """The model's warnings, as the mapper gives them: not better than the tuned rule; trained on another floor."""
    from chute_mapper.learning.deployment import scenario_warning, warning

    manifest = getattr(policy, "manifest", None)
    text = warning(manifest) if manifest is not None else None
    if text:
        print(f"chute-mapper: warning: {path}: {text}", file=sys.stderr, flush=True)
    other_floor = scenario_warning(manifest, scenario.config) if manifest is not None else None
    if other_floor:
        print(f"chute-mapper: warning: model {path} {other_floor}", file=sys.stderr, flush=True)


def _policies_to_evaluate(args: argparse.Namespace, scenario: Scenario, seeds: list[int]) -> list:
    """The --model directories, then the --policy baselines, loaded for ``scenario``'s floor."""
    from chute_mapper.learning.learned_policy import load_policy

    cfg = scenario.config.floor
    policies = []
    if args.guard != "off" and not args.model:
        raise UsageError(f"--guard {args.guard} guards the --model policies; give --model DIR|default")
    for spec in args.model or []:
        path = resolve_model(spec, scenario.name)
        try:
            pol = load_policy(path, cfg, args.solver)
        except ModelError as exc:
            raise UsageError(str(exc)) from None
        if spec == "default":
            pol.name = f"default ({pol.name})"
        _warn_if_not_worth_deploying(pol, path, scenario)
        policies.append(_guarded(pol, path, args.guard, scenario) if args.guard != "off" else pol)
    for name in [p for p in (args.policy or "").split(",") if p]:
        try:
            if name == "static":
                policies.append(ForecastStaticPolicy(cfg, scenario.groups, scenario.years(), args.forecast))
            else:
                policies.append(make_baseline(name, cfg, seed=seeds[0], scenario=scenario.name))
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if not policies:
        raise UsageError("nothing to evaluate: give --model DIR|default and/or --policy static,reactive,random")
    return policies


def _guarded(policy, path: Path, guard: str, scenario: Scenario):
    """``policy`` behind its model's shift monitor, handing the day to ``guard`` once the monitor flags it."""
    from chute_mapper.learning.monitor_io import load_monitor
    from chute_mapper.mapping.guard import guarded

    cfg = scenario.config.floor
    return guarded(policy, load_monitor(path, cfg), guard, cfg, scenario.name)


def _evaluate_all(args: argparse.Namespace, scenario: Scenario, policies: list, groups: list[int],
                  seeds: list[int]) -> dict:
    """Each policy's per-group results, by a name unique among them; a progress bar on stderr over all test days.
    With --out-of-set, the groups are the out-of-set cases (mapping/shift_cases.py) instead."""
    from chute_mapper.mapping.evaluation import evaluate, evaluate_distributions

    floor = scenario.floor()
    cases = _out_of_set(scenario) if args.out_of_set else None
    results = {}
    total = len(policies) * (len(cases) if cases else len(groups)) * len(seeds) * args.days
    with tqdm(total=total, desc="evaluate", unit="day", file=sys.stderr, disable=args.no_progress, leave=False,
              dynamic_ncols=True) as bar:
        for pol in policies:
            name, k = pol.name, 2
            while name in results:  # two models of the same name: tell them apart
                name, k = f"{pol.name} #{k}", k + 1
            bar.set_postfix_str(name)
            if cases:
                results[name] = evaluate_distributions(scenario.config.floor, pol, cases, args.days, seeds,
                                                       on_day=lambda done, n: bar.update(1))
            else:
                results[name] = evaluate(floor, pol, groups, args.days, seeds, scenario.groups.labels,
                                         on_day=lambda done, n: bar.update(1))
    return results


def _out_of_set(scenario: Scenario) -> list:
    from chute_mapper.mapping.shift_cases import out_of_set_cases

    return out_of_set_cases(scenario)


def _guard_summary(results: dict) -> dict:
    """For each guarded policy: on how many test days the guard took over, and from which steps."""
    out = {}
    for name, rows in results.items():
        reports = [rep for r in rows for rep in r.reports if "switches" in rep]
        if reports:
            steps = [rep["guard_from"] for rep in reports if rep["guard_from"] is not None]
            out[name] = {"days": len(reports), "switched_days": len(steps), "guard_from_steps": steps,
                         "monitor_errors": sum(rep["monitor_error"] is not None for rep in reports)}
    return out


def cmd_evaluate(args: argparse.Namespace) -> int:
    from chute_mapper.learning.training.train import parse_groups
    from chute_mapper.mapping.evaluation import summarise
    from chute_mapper.reports.plots import bars_by_group

    scenario = _load_scenario(args.scenario)
    if args.out_of_set and args.groups != "all":
        raise UsageError(f"--groups {args.groups}: --out-of-set tests on the out-of-set cases, not on groups")
    try:
        groups = parse_groups(args.groups, scenario)
        seeds = [int(x) for x in args.seeds.split(",")]
    except (ConfigError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    results = _evaluate_all(args, scenario, _policies_to_evaluate(args, scenario, seeds), groups, seeds)
    keys = ("recirculation_rate", "throughput", "recirculation_amount")
    out = {
        name: {"groups": [r.to_dict() for r in rows], "summary": {k: summarise(rows, k) for k in keys}}
        for name, rows in results.items()
    }
    guards = _guard_summary(results)
    for name, g in guards.items():
        out[name]["guard"] = g
    rows0 = next(iter(results.values()))
    nums, labels = [r.group for r in rows0], [r.label for r in rows0]
    if args.out:
        od = Path(args.out)
        od.mkdir(parents=True, exist_ok=True)
        with open(od / "evaluation.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(next(iter(out.values()))["groups"][0].keys()))
            w.writeheader()
            for v in out.values():
                w.writerows(v["groups"])
        bars_by_group({n: [100 * r.mean("recirculation_rate") for r in rows] for n, rows in results.items()}, nums,
                      "recirculation rate (%)", f"{scenario.name}: recirculation rate by group",
                      od / "recirculation_rate.png")
        bars_by_group({n: [r.mean("throughput") for r in rows] for n, rows in results.items()}, nums,
                      "packages sorted a day", f"{scenario.name}: throughput by group", od / "throughput.png")
    if args.json:
        print(json.dumps({"scenario": scenario.name, "days": args.days, "seeds": seeds,
                          "out_of_set": bool(args.out_of_set), "policies": out}, indent=2))
        return 0
    what = "out-of-set case" if args.out_of_set else "group"
    print(f"scenario {scenario.name}: {args.days} day(s) x seeds {seeds} per {what}")
    _print_evaluation(nums, labels, results)
    for name, g in guards.items():
        when = f", from step {int(median(g['guard_from_steps']))} in the median" if g["guard_from_steps"] else ""
        errors = f"; the monitor failed on {g['monitor_errors']} day(s)" if g["monitor_errors"] else ""
        print(f"guard of {name}: took over on {g['switched_days']} of {g['days']} test days{when}{errors}")
    if args.out:
        print(f"wrote {Path(args.out) / 'evaluation.csv'}, recirculation_rate.png, throughput.png")
    return 0


def _print_evaluation(nums: list[int], labels: list[str], results: dict) -> None:
    """``evaluate``'s table: one row per group, one column per policy, then mean, std and worst group."""
    from chute_mapper.mapping.evaluation import summarise

    names = list(results)
    w = max([30] + [len(n) for n in names])  # a guarded model's name is long: show it whole
    head = f"{'group':>6s} {'label':>11s} " + " ".join(f"{n[:w]:>{w}s}" for n in names)
    print("recirculation rate (%), then (throughput, recirculation amount) in packages per day")
    print(head)
    print("-" * len(head))
    for k, (num, label) in enumerate(zip(nums, labels)):
        cells = " ".join(
            f"{100 * r.mean('recirculation_rate'):>10.2f} "
            f"({r.mean('throughput'):>8.0f}, {r.mean('recirculation_amount'):>7.0f})"
            for r in (results[n][k] for n in names)
        )
        print(f"{num:>6d} {label:>11s} {cells}")
    print("-" * len(head))
    for label, key in (("mean", "mean"), ("std", "std"), ("worst", "worst")):
        cells = " ".join(f"{100 * summarise(results[n])[key]:>{w}.2f}" for n in names)
        print(f"{label:>18s} {cells}")


def cmd_bag_info(args: argparse.Namespace) -> int:
    from chute_mapper.bag.bagfile import BagError, info

    try:
        i = info(args.bag)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps({
            "bag": str(i.path), "message_count": i.message_count, "start_ns": i.start_ns, "end_ns": i.end_ns,
            "topics": [{"name": t.name, "type": t.type_name, "count": t.count} for t in i.topics],
            "custom_data": i.custom_data,
        }, indent=2))
        return 0
    import datetime as dt

    def when(ns):
        return dt.datetime.fromtimestamp(ns / 1e9, dt.timezone.utc).isoformat(timespec="seconds")

    print(f"bag        {i.path}")
    print(f"messages   {i.message_count}")
    print(f"time range {when(i.start_ns)} .. {when(i.end_ns)} (simulated; {i.duration_s / 3600:.2f} h)")
    width = max(len(t.name) for t in i.topics) if i.topics else 10
    for t in i.topics:
        print(f"  {t.name:<{width}s}  {t.type_name:<38s} {t.count:>8d}")
    return 0


def cmd_bag_recover(args: argparse.Namespace) -> int:
    from chute_mapper.bag.bagfile import BagError, recover

    try:
        rep = recover(args.bag, args.out)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    print("\n".join(rep.lines()))
    for t, n in sorted(rep.per_topic.items()):
        print(f"  {t:<22s} {n:>8d}")
    return 0


def describe_message(topic: str, msg, width: int) -> str:
    """A readable rendering of a contract message (what `ros2 topic echo` would show, condensed)."""
    from sim_node import topics as T

    kind = T.TYPES.get(topic, "")
    if kind.endswith("MultiArray"):
        table = T.parse_table(msg)
        dims = [f"{d.label} (size {d.size}, stride {d.stride})" for d in msg.layout.dim]
        lines = [f"layout: {'; '.join(dims)}; data_offset {msg.layout.data_offset}"]
        n = len(next(iter(table.values())))
        for name, row in table.items():
            vals = " ".join(f"{v:g}" for v in row[:width])
            lines.append(f"  {name:>20s}: {vals}{' ...' if n > width else ''}")
        return "\n".join(lines)
    if kind.endswith("String"):
        text = msg.data
        return text if len(text) < 4000 else text[:4000] + "\n..."
    if kind.endswith("DiagnosticArray"):
        st = msg.status[0]
        stamp = f"{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}"
        head = f"stamp {stamp}; status '{st.name}' ({st.message}), hardware_id {st.hardware_id}"
        return head + "\n" + "\n".join(f"  {kv.key}: {kv.value}" for kv in st.values)
    if kind.endswith("Clock"):
        return f"clock: {msg.clock.sec}.{msg.clock.nanosec:09d}"
    return repr(msg)


def cmd_bag_echo(args: argparse.Namespace) -> int:
    import datetime as dt

    from chute_mapper.bag.bagfile import BagError, messages, normalise_topic
    from sim_node import topics as T

    for name in ("count", "width"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be >= 1, got {getattr(args, name)}")
    try:
        n = 0
        for topic, typ, t, msg in messages(args.bag, [args.topic], strict=True):
            if n >= args.count:
                break
            when = dt.datetime.fromtimestamp(t / 1e9, dt.timezone.utc).isoformat()
            print(f"--- {topic} ({typ}) at {when} (log time {t})")
            print(describe_message(topic, msg, args.width))
            n += 1
    except (BagError, T.TopicError) as exc:
        raise UsageError(str(exc)) from None
    if n == 0:
        raise UsageError(f"{args.bag}: no message on {normalise_topic(args.topic)}")
    return 0


def cmd_history(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args.scenario)
    hist = scenario.history
    if hist is None:
        raise UsageError(f"scenario '{scenario.name}' has analytic groups, no history")
    picks = []
    for g, label in enumerate(scenario.groups.labels):
        days = hist.days_in_group(g)
        mid = len(days) // 2
        chosen = [days[(mid + k * 4) % len(days)] for k in range(args.pick)]  # spread over weekdays
        picks += [d.date.isoformat() for d in chosen]
        if not args.dates_only:
            print(f"group {g + 1:2d} {label}: {len(days)} days, {days[0].date} .. {days[-1].date}"
                  + (f"; picked {', '.join(d.date.isoformat() for d in chosen)}" if args.pick else ""))
    if args.dates_only:
        print(",".join(picks))
    return 0


def cmd_tune_reactive(args: argparse.Namespace) -> int:
    from chute_mapper.learning.training.train import parse_groups
    from chute_mapper.mapping.tuning import get_rule, score, shipped_path, tune, write_tuned

    scenario = _load_scenario(args.scenario)
    rule = get_rule(args.rule)
    try:
        groups = parse_groups(args.groups, scenario)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    best, scores = tune(scenario, groups, args.days, rule.grid, rule=rule.name,
                        progress=lambda m: print(m, file=sys.stderr, flush=True))
    plain = next((s for s in scores if s.params == rule.plain), None) or score(scenario, rule.plain, groups,
                                                                               args.days)
    out = Path(args.out) if args.out else shipped_path(scenario.name, rule.name)
    write_tuned(out, scenario, best, plain, groups, args.days, rule.grid, args.command_line)
    print(f"tried {len(scores)} settings of the {rule.name} rule on {args.days} validation day(s) of "
          f"{len(groups)} group(s)")
    print(f"plain {rule.name}: mean {100 * plain.mean:.2f}%, worst group {plain.worst_group} "
          f"{100 * plain.worst:.2f}%")
    print(f"tuned {rule.name}: mean {100 * best.mean:.2f}%, worst group {best.worst_group} {100 * best.worst:.2f}% "
          f"with {best.params.to_dict()}")
    print(f"wrote {out}")
    return 0


def cmd_shift_calibrate(args: argparse.Namespace) -> int:
    from chute_mapper.learning.monitor_io import CALIBRATION_FILE, calibrate_model, model_groups
    from chute_mapper.mapping.shift import InSetDays

    path = resolve_model(args.model, args.scenario)
    if args.groups_from_bags:
        _attach_groups_from_bags(path, args.groups_from_bags, args.grouping)
    groups = model_groups(path)
    G, T, D = groups.shape
    print(f"calibrating the shift monitor of {path} on {args.days} simulated in-set days of its {G} groups "
          f"({T} steps x {D} destinations) ...", file=sys.stderr, flush=True)
    cal = calibrate_model(path, args.alpha, args.days, InSetDays(day_noise=args.day_noise))
    print(f"wrote {path / CALIBRATION_FILE}: threshold {cal.threshold:.3f} (standardised deviance) for a false-alarm "
          f"rate of {cal.alpha:g} per in-set day, from {cal.days} simulated days in {cal.seconds:.0f} s")
    return 0


def _attach_groups_from_bags(path: Path, bags: str, grouping: str | None) -> None:
    """The groups of a model trained from bags, learned again from those bags (as training grouped them)."""
    from chute_mapper.learning.model_io import read_manifest
    from chute_mapper.learning.monitor_io import GROUPS_FILE, attach_groups
    from chute_mapper.learning.training.offline import load_recorded

    data = load_recorded(bags, grouping)
    trained = read_manifest(path).training.extra.get("from_bags") or {}
    dates = [d.date.isoformat() for d in data.days]
    if trained.get("dates") and sorted(trained["dates"]) != sorted(dates):
        raise UsageError(f"--groups-from-bags {bags}: its {len(dates)} recorded days are not the "
                         f"{len(trained['dates'])} days {path} was trained on ({trained.get('path')})")
    attach_groups(path, data.scenario.groups)
    print(f"wrote {path / GROUPS_FILE}: {len(data.scenario.groups)} groups from {len(dates)} recorded days")


def cmd_shift(args: argparse.Namespace) -> int:
    from chute_mapper.reports.shift_day import day_lines, plot_day, png_paths, trace_bag

    if args.every <= 0:
        raise UsageError(f"--every must be > 0 hours, got {args.every}")
    trace = trace_bag(args.bag, args.model)
    cal = trace.monitor.calibration
    print(f"{args.bag}: {len(trace.days)} recorded day(s); shift monitor of {trace.model_name} ({trace.model}): "
          f"{trace.monitor.groups.shape[0]} groups, threshold {cal.threshold:.2f}, false-alarm rate {cal.alpha:g} "
          "per in-set day")
    for day in trace.days:
        print("\n".join(day_lines(trace, day, args.every)))
    if args.png:
        paths = png_paths(Path(args.png), len(trace.days))
        Path(args.png).parent.mkdir(parents=True, exist_ok=True)
        for day, png in zip(trace.days, paths):
            plot_day(trace, day, png)
        print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def _add_shift_parsers(sub) -> None:
    c = sub.add_parser("shift-calibrate", help="calibrate a model's shift monitor for its own groups",
                       description="Calibrate the shift monitor of a model on simulated in-set days of its training "
                                   "groups, so that the chosen share of in-set days is flagged; writes "
                                   "shift_calibration.json into the model directory.")
    c.add_argument("--model", required=True, help="model directory, or 'default' for the scenario's shipped model")
    c.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    c.add_argument("--alpha", type=float, default=0.01, help="false-alarm rate per in-set day (default 0.01)")
    c.add_argument("--days", type=int, default=2000, help="simulated in-set days (default 2000; >= 10 / alpha)")
    c.add_argument("--day-noise", type=float, default=0.0,
                   help="log-normal noise per destination and day on the simulated days (0: exact mixtures of the "
                        "groups); recorded days vary around their group, and a calibration with noise flags fewer "
                        "of them, at the price of a later flag on real shifts")
    c.add_argument("--groups-from-bags",
                   help="a model trained from bags without its groups: learn them again from these bags first")
    c.add_argument("--grouping", help="with --groups-from-bags: the grouping file training used")
    c.set_defaults(func=cmd_shift_calibrate)
    h = sub.add_parser("shift", help="a model's shift monitor over a bag's recorded days",
                       description="Run a model's shift monitor over each complete recorded day of a bag: print the "
                                   "top groups' weights and the statistic against its threshold through the day, and "
                                   "when the day was flagged as outside the model's training set.")
    h.add_argument("bag")
    h.add_argument("--model", default="default", help="model directory, or 'default' (the recorded floor's shipped "
                                                      "model)")
    h.add_argument("--every", type=float, default=1.0, help="hours between printed rows (default 1)")
    h.add_argument("--png", help="PNG to write (one day) or name pattern (OUT_dayK.png per day)")
    h.set_defaults(func=cmd_shift)


def _add_tune_parser(sub) -> None:
    u = sub.add_parser("tune-reactive", help="tune a heuristic baseline's knobs on validation days",
                       description="Tune a heuristic's knobs (the reactive rule's, or with --rule induction the "
                                   "induction rule's) for the worst group on validation days.")
    u.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    u.add_argument("--rule", default="reactive", choices=("reactive", "induction"),
                   help="reactive (sim_node/fallback.py) or induction (chute_mapper/mapping/induction_rule.py)")
    u.add_argument("--groups", default="all", help="training groups to tune on: all, yearN or a comma list")
    u.add_argument("--days", type=int, default=2, help="validation days per group")
    u.add_argument("--out", help="where to write the YAML (default: the shipped file the 'tuned_reactive' or "
                                 "'tuned_induction' policy reads, chute_mapper/mapping/tuned/<scenario>[_induction]"
                                 ".yaml)")
    u.set_defaults(func=cmd_tune_reactive)


def _add_bag_parser(sub) -> None:
    b = sub.add_parser("bag", help="inspect or repair recorded bags")
    bs = b.add_subparsers(dest="bag_command", required=True)
    bi = bs.add_parser("info", help="topics, types, message counts and time range of a bag (MCAP or sqlite3)")
    bi.add_argument("bag")
    bi.add_argument("--json", action="store_true")
    bi.set_defaults(func=cmd_bag_info)
    br = bs.add_parser("recover", help="rewrite the readable part of a torn or damaged MCAP recording as a valid bag; "
                                       "chunks that fail their CRC are dropped and reported")
    br.add_argument("bag")
    br.add_argument("--out", help="bag directory to write, new or empty (default BAG_recovered)")
    br.set_defaults(func=cmd_bag_recover)
    be = bs.add_parser("echo", help="print recorded messages of one topic (ros2 topic echo is not on PyPI)")
    be.add_argument("bag")
    be.add_argument("--topic", required=True,
                    help="topic to print; a name without a leading / is read from the root namespace "
                         "(floor/state is /floor/state)")
    be.add_argument("--count", type=int, default=1, help="messages to print, from the first")
    be.add_argument("--width", type=int, default=8, help="destinations shown per table row")
    be.set_defaults(func=cmd_bag_echo)


def _add_train_parser(sub) -> None:
    t = sub.add_parser("train", help="train a MARL, group-specific MARL, Q_CB or DRMARL model",
                       description="Train a MARL, group-specific MARL, Q_CB or DRMARL model into --out.")
    t.add_argument("--algo", required=True, choices=("marl", "group-marl", "cb", "drmarl"))
    t.add_argument("--group-selection", choices=SELECTIONS,
                   help="drmarl: how each step's group is chosen")
    t.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    t.add_argument("--episodes", type=int,
                   help="episodes of Q' training: the model itself for marl, group-marl (per group) and drmarl, and "
                        "the exploring MARL policy that cb (also drmarl's Q_CB prerequisite) trains first when no "
                        "--marl-model is given, unless the config sets cb.marl_episodes; not Q_CB's own episodes "
                        "(--cb-episodes). Default: the scenario's training config "
                        "(chute_mapper/learning/training/defaults/SCENARIO.yaml)")
    t.add_argument("--cb-episodes", type=int,
                   help="episodes of Q_CB (Algorithm 1), for --algo cb and for the Q_CB that drmarl "
                        "--group-selection cb|cb_online trains first without --cb-model (default: the config's "
                        "cb.episodes)")
    t.add_argument("--seed", type=argument(int, at_least(0)), default=0)
    t.add_argument("--out", required=True, type=argument(str, directory_path), help="model directory to write")
    t.add_argument("--groups", default=None, help="training groups for marl/group-marl: all, yearN, or 1,2,3")
    t.add_argument("--marl-model", help="cb: the MARL policy that explores (default: train one first)")
    t.add_argument("--cb-model", help="drmarl with cb: the Q_CB model (default: train MARL and Q_CB first)")
    t.add_argument("--config", help="YAML file of training settings (overrides the scenario's defaults)")
    t.add_argument("--summary-days", type=argument(int, at_least(0)), default=2,
                   help="test days per group for the manifest's evaluation (0: none)")
    t.add_argument("--from-bags", help="train from recorded days: a bag, or a folder of bags (groups by SAA over them)")
    t.add_argument("--force", action="store_true", help="train again into an --out that holds a finished model")
    t.add_argument("--grouping",
                   help="with --from-bags: YAML file mapping ISO dates to group labels (default: week number)")
    t.add_argument("--strict", action="store_true", help="with --from-bags: stop at the first bag that cannot be read")
    t.add_argument("--no-progress", action="store_true", help="no progress bars or stage lines on stderr")
    t.set_defaults(func=cmd_train)


def _add_evaluate_parser(sub) -> None:
    e = sub.add_parser("evaluate", help="compare models and baselines by group (table, CSV, PNG)",
                       description="Evaluate models and baselines on induction groups (table, CSV, PNG).")
    e.add_argument("--model", action="append", help="model directory, or 'default' for the shipped model (repeatable)")
    e.add_argument("--policy", default="", help="baselines to include: static,reactive,random")
    e.add_argument("--forecast", default="group", help="static plans' forecast: group, mixture, yearN")
    e.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    e.add_argument("--groups", default="all", help="all, yearN, or 1,2,3")
    e.add_argument("--days", type=int, default=2)
    e.add_argument("--seeds", default="0", type=int_list(at_least(0)), help="comma list of test seeds")
    e.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    e.add_argument("--out", type=argument(str, directory_path), help="directory for evaluation.csv and the PNG plots")
    e.add_argument("--json", action="store_true")
    e.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    e.add_argument("--guard", default="off", choices=GUARDS,
                   help="guard each --model with its shift monitor: once the monitor flags a day as outside the "
                        "model's training set, this rule maps the rest of the day (the model directory needs its "
                        "calibration: chute-mapper shift-calibrate). Default off, so that the numbers of earlier "
                        "evaluations reproduce")
    e.add_argument("--out-of-set", action="store_true",
                   help="test on days outside the ambiguity set instead of the groups: the history's Year 5 and "
                        "three designed shifts (volume surge, a destination grown 4-fold, waves 1 h earlier)")
    e.set_defaults(func=cmd_evaluate)


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's, with room for the longest command name: argparse measures the names of subcommands without
    their indent, so ``tune-reactive``'s help would start on the next line."""

    def add_argument(self, action):
        super().add_argument(action)
        if action.nargs == argparse.PARSER and action.help is not argparse.SUPPRESS:
            indented = max(map(len, action.choices)) + self._current_indent + 2
            self._action_max_length = max(self._action_max_length, indented)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="chute-mapper", description=SUMMARY, formatter_class=_HelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, title="commands", metavar="COMMAND")

    s = sub.add_parser("simulate", help="run simulated days with a baseline, print the metrics",
                       description="Run simulated days with a baseline policy and print the metrics.")
    s.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    s.add_argument("--policy", default="reactive", choices=BASELINES)
    s.add_argument("--group", type=int, default=1, help="induction group, numbered from 1 as in the paper")
    s.add_argument("--days", type=int, default=1)
    s.add_argument("--seed", type=argument(int, at_least(0)), default=0)
    s.add_argument(
        "--forecast",
        default="group",
        help="static policy's forecast: group (its own group), mixture (all groups), yearN (e.g. year4)",
    )
    s.add_argument("--json", action="store_true", help="print JSON instead of a table")
    s.set_defaults(func=cmd_simulate)

    _add_train_parser(sub)
    _add_evaluate_parser(sub)

    h = sub.add_parser("history", help="list the synthetic history's groups and their days",
                       description="The synthetic history's induction groups and their days.")
    h.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    h.add_argument("--pick", type=argument(int, at_least(0)), default=0,
                   help="pick this many dates per group (spread over the week)")
    h.add_argument("--dates-only", action="store_true", help="print only the picked dates, comma-separated")
    h.set_defaults(func=cmd_history)

    _add_tune_parser(sub)
    _add_shift_parsers(sub)
    _add_bag_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.command_line = "chute-mapper " + " ".join(shlex.quote(a) for a in argv)
    if getattr(args, "days", 1) is not None and getattr(args, "days", 1) < 1:
        parser.error(f"--days must be >= 1, got {args.days}")
    try:
        return args.func(args)
    except InputError as exc:  # UsageError, ConfigError, ModelError, BagError, TopicError
        print(f"chute-mapper: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
