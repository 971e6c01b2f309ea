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
from typing import Sequence

from tqdm import tqdm

from chute_mapper.learning.model_io import ModelError, resolve_model
from chute_mapper.mapping.baselines import BASELINES, ForecastStaticPolicy, forecast_distribution, make_baseline
from chute_mapper.mapping.evaluation import format_table
from chute_mapper.mapping.runner import RunResult, simulate
from sim_node.config import DEFAULT_SCENARIO, SCENARIO_HELP, ConfigError
from sim_node.errors import InputError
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

        try:
            data = load_recorded(args.from_bags, args.grouping, strict=args.strict)
        except (BagError, ConfigError) as exc:
            raise UsageError(str(exc)) from None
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
            raise UsageError("--algo drmarl needs --group-selection cb|cb_online|random|exhaustive")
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


def _warn_if_not_worth_deploying(policy, path: Path) -> None:
    from chute_mapper.learning.deployment import warning

    manifest = getattr(policy, "manifest", None)
    text = warning(manifest) if manifest is not None else None
    if text:
        print(f"chute-mapper: warning: {path}: {text}", file=sys.stderr, flush=True)


def _policies_to_evaluate(args: argparse.Namespace, scenario: Scenario, seeds: list[int]) -> list:
    """The --model directories, then the --policy baselines, loaded for ``scenario``'s floor."""
    from chute_mapper.learning.learned_policy import load_policy

    cfg = scenario.config.floor
    policies = []
    for spec in args.model or []:
        path = resolve_model(spec, scenario.name)
        try:
            pol = load_policy(path, cfg, args.solver)
        except ModelError as exc:
            raise UsageError(str(exc)) from None
        if spec == "default":
            pol.name = f"default ({pol.name})"
        _warn_if_not_worth_deploying(pol, path)
        policies.append(pol)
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


def _evaluate_all(args: argparse.Namespace, scenario: Scenario, policies: list, groups: list[int],
                  seeds: list[int]) -> dict:
    """Each policy's per-group results, by a name unique among them; a progress bar on stderr over all test days."""
    from chute_mapper.mapping.evaluation import evaluate

    floor = scenario.floor()
    results = {}
    total = len(policies) * len(groups) * len(seeds) * args.days
    with tqdm(total=total, desc="evaluate", unit="day", file=sys.stderr, disable=args.no_progress, leave=False,
              dynamic_ncols=True) as bar:
        for pol in policies:
            name, k = pol.name, 2
            while name in results:  # two models of the same name: tell them apart
                name, k = f"{pol.name} #{k}", k + 1
            bar.set_postfix_str(name)
            results[name] = evaluate(floor, pol, groups, args.days, seeds, scenario.groups.labels,
                                     on_day=lambda done, n: bar.update(1))
    return results


def cmd_evaluate(args: argparse.Namespace) -> int:
    from chute_mapper.learning.training.train import parse_groups
    from chute_mapper.mapping.evaluation import summarise
    from chute_mapper.reports.plots import bars_by_group

    scenario = _load_scenario(args.scenario)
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
    if args.out:
        od = Path(args.out)
        od.mkdir(parents=True, exist_ok=True)
        with open(od / "evaluation.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(next(iter(out.values()))["groups"][0].keys()))
            w.writeheader()
            for v in out.values():
                w.writerows(v["groups"])
        nums = [g + 1 for g in groups]
        bars_by_group({n: [100 * r.mean("recirculation_rate") for r in rows] for n, rows in results.items()}, nums,
                      "recirculation rate (%)", f"{scenario.name}: recirculation rate by group",
                      od / "recirculation_rate.png")
        bars_by_group({n: [r.mean("throughput") for r in rows] for n, rows in results.items()}, nums,
                      "packages sorted a day", f"{scenario.name}: throughput by group", od / "throughput.png")
    if args.json:
        print(json.dumps({"scenario": scenario.name, "days": args.days, "seeds": seeds, "policies": out}, indent=2))
        return 0
    print(f"scenario {scenario.name}: {args.days} day(s) x seeds {seeds} per group")
    _print_evaluation(scenario, groups, results)
    if args.out:
        print(f"wrote {Path(args.out) / 'evaluation.csv'}, recirculation_rate.png, throughput.png")
    return 0


def _print_evaluation(scenario: Scenario, groups: list[int], results: dict) -> None:
    """``evaluate``'s table: one row per group, one column per policy, then mean, std and worst group."""
    from chute_mapper.mapping.evaluation import summarise

    names = list(results)
    w = 30
    head = f"{'group':>6s} {'label':>11s} " + " ".join(f"{n[:w]:>{w}s}" for n in names)
    print("recirculation rate (%), then (throughput, recirculation amount) in packages per day")
    print(head)
    print("-" * len(head))
    for k, g in enumerate(groups):
        cells = " ".join(
            f"{100 * r.mean('recirculation_rate'):>10.2f} "
            f"({r.mean('throughput'):>8.0f}, {r.mean('recirculation_amount'):>7.0f})"
            for r in (results[n][k] for n in names)
        )
        print(f"{g + 1:>6d} {scenario.groups.labels[g]:>11s} {cells}")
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
    from chute_mapper.mapping.tuning import GRID, PLAIN, score, shipped_path, tune, write_tuned

    scenario = _load_scenario(args.scenario)
    try:
        groups = parse_groups(args.groups, scenario)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    best, scores = tune(scenario, groups, args.days, GRID, progress=lambda m: print(m, file=sys.stderr, flush=True))
    plain = next((s for s in scores if s.params == PLAIN), None) or score(scenario, PLAIN, groups, args.days)
    out = Path(args.out) if args.out else shipped_path(scenario.name)
    write_tuned(out, scenario, best, plain, groups, args.days, GRID, args.command_line)
    print(f"tried {len(scores)} settings of the reactive rule on {args.days} validation day(s) of "
          f"{len(groups)} group(s)")
    print(f"plain reactive: mean {100 * plain.mean:.2f}%, worst group {plain.worst_group} {100 * plain.worst:.2f}%")
    print(f"tuned reactive: mean {100 * best.mean:.2f}%, worst group {best.worst_group} {100 * best.worst:.2f}% "
          f"with {best.params.to_dict()}")
    print(f"wrote {out}")
    return 0


def _add_tune_parser(sub) -> None:
    u = sub.add_parser("tune-reactive", help="tune the reactive baseline's knobs on validation days",
                       description="Tune the reactive rule's knobs for the worst group on validation days.")
    u.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    u.add_argument("--groups", default="all", help="training groups to tune on: all, yearN or a comma list")
    u.add_argument("--days", type=int, default=2, help="validation days per group")
    u.add_argument("--out", help="where to write the YAML (default: the shipped file the 'tuned_reactive' policy "
                                 "reads, chute_mapper/mapping/tuned/<scenario>.yaml)")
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
    t.add_argument("--group-selection", choices=("cb", "cb_online", "random", "exhaustive"),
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
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--out", required=True, help="model directory to write")
    t.add_argument("--groups", default=None, help="training groups for marl/group-marl: all, yearN, or 1,2,3")
    t.add_argument("--marl-model", help="cb: the MARL policy that explores (default: train one first)")
    t.add_argument("--cb-model", help="drmarl with cb: the Q_CB model (default: train MARL and Q_CB first)")
    t.add_argument("--config", help="YAML file of training settings (overrides the scenario's defaults)")
    t.add_argument("--summary-days", type=int, default=2, help="test days per group for the manifest's evaluation")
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
    e.add_argument("--seeds", default="0", help="comma list of test seeds")
    e.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    e.add_argument("--out", help="directory for evaluation.csv and the PNG plots")
    e.add_argument("--json", action="store_true")
    e.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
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
    p = argparse.ArgumentParser(prog="chute-mapper", description=SUMMARY, formatter_class=_HelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, title="commands", metavar="COMMAND")

    s = sub.add_parser("simulate", help="run simulated days with a baseline, print the metrics",
                       description="Run simulated days with a baseline policy and print the metrics.")
    s.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    s.add_argument("--policy", default="reactive", choices=BASELINES)
    s.add_argument("--group", type=int, default=1, help="induction group, numbered from 1 as in the paper")
    s.add_argument("--days", type=int, default=1)
    s.add_argument("--seed", type=int, default=0)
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
    h.add_argument("--pick", type=int, default=0, help="pick this many dates per group (spread over the week)")
    h.add_argument("--dates-only", action="store_true", help="print only the picked dates, comma-separated")
    h.set_defaults(func=cmd_history)

    _add_tune_parser(sub)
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
