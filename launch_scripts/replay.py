"""Replay a recorded bag.

Open loop (a mapper process answers the recorded floor states; how many answers equal the recorded ones):
    .venv/bin/python launch_scripts/replay.py BAG --open-loop [--model default] [--solver dp]

Closed loop (the simulator reruns each recorded day on its recorded induction with another policy, and
both days' metrics are printed side by side: a counterfactual):
    .venv/bin/python launch_scripts/replay.py BAG --closed-loop --policy MODEL_DIR|default|reactive|static|random
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from launch_scripts.processes import NodeProcess, adopt_ros_env, random_domain, ros_env  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bag")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--open-loop", action="store_true")
    mode.add_argument("--closed-loop", action="store_true")
    p.add_argument("--model", default="default", help="open loop: the mapper's model")
    p.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    p.add_argument("--policy", default="default", help="closed loop: a model directory, default, reactive, static or random")
    p.add_argument("--timeout", type=float, default=5.0, help="open loop: seconds to wait for each answer")
    p.add_argument("--run-dir", default=None)
    p.add_argument("--domain", type=int, default=None)
    p.add_argument("--json", action="store_true")
    return p.parse_args(argv)


def open_loop(args) -> int:
    from sim_node import topics as T
    from chute_mapper.bag.bagfile import BagError, messages

    try:
        info_text, states, recorded = None, [], {}
        for topic, _, _, msg in messages(args.bag, [T.FLOOR_INFO, T.FLOOR_STATE, T.ASSIGNMENT]):
            if topic == T.FLOOR_INFO:
                info_text = info_text or msg.data
            elif topic == T.FLOOR_STATE:
                table = T.parse_table(msg, T.STATE_FIELDS)
                states.append(table)
            else:
                table = T.parse_table(msg, T.ASSIGNMENT_FIELDS)
                s, d = T.step_day(table)
                recorded[(d, s)] = table["new_chutes"].astype(int)
    except (BagError, T.TopicError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    if info_text is None or not states:
        print(f"replay: error: {args.bag} holds no /floor/info or no /floor/state messages", file=sys.stderr)
        return 2
    run_dir = Path(args.run_dir or tempfile.mkdtemp(prefix="replay_"))
    env = ros_env(args.domain if args.domain is not None else random_domain(), run_dir / "ros_log")
    adopt_ros_env(env)
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    stop = {"flag": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("replay_open_loop")
    mapper = NodeProcess.node("mapper_node", "mapper_node", {"model": args.model, "solver": args.solver}, env, run_dir)
    answers: dict = {}
    code = 0
    try:
        node.create_publisher(String, T.FLOOR_INFO, T.qos(T.FLOOR_INFO)).publish(String(data=info_text))
        pub = node.create_publisher(T.message_class(T.TYPES[T.FLOOR_STATE]), T.FLOOR_STATE, T.qos(T.FLOOR_STATE))

        def on_answer(msg):
            table = T.parse_table(msg, T.ASSIGNMENT_FIELDS)
            answers[T.step_day(table)[::-1]] = table["new_chutes"].astype(int)

        sub = node.create_subscription(T.message_class(T.TYPES[T.ASSIGNMENT]), T.ASSIGNMENT, on_answer, T.qos(T.ASSIGNMENT))
        mapper.wait_ready(90)
        deadline = time.monotonic() + 30
        # our own endpoints matched, not just the graph: a state sent before the match would be lost
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            if time.monotonic() > deadline or stop["flag"]:
                raise TimeoutError("the mapper did not connect")
            rclpy.spin_once(node, timeout_sec=0.05)
        equal = compared = missing = 0
        for table in states:
            s, d = T.step_day(table)
            pub.publish(T.table_msg(T.STATE_FIELDS, table, len(table["step"])))
            end = time.monotonic() + args.timeout
            while (d, s) not in answers and time.monotonic() < end and not stop["flag"]:
                rclpy.spin_once(node, timeout_sec=0.01)
            if stop["flag"]:
                raise KeyboardInterrupt
            if (d, s) not in answers:
                missing += 1
                continue
            if (d, s) in recorded:
                compared += 1
                equal += bool((answers[(d, s)] == recorded[(d, s)]).all())
        share = 100.0 * equal / compared if compared else 0.0
        result = {"bag": args.bag, "states": len(states), "answered": len(states) - missing, "compared": compared, "equal": equal, "equal_pct": share}
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            print(f"open-loop replay of {args.bag}: {len(states)} floor states, {len(states) - missing} answered, "
                  f"{equal} of {compared} recorded assignments reproduced ({share:.2f}%)")
        code = 0 if missing == 0 else 1
    except (TimeoutError, RuntimeError) as exc:
        print(f"replay: error: {exc}\n{mapper.tail()}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        code = 130
    finally:
        mapper_code = mapper.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    return code or (1 if mapper_code not in (0, None) else 0)


def closed_loop(args) -> int:
    from chute_mapper.bag.bagfile import BagError
    from chute_mapper.mapping.baselines import BASELINES, ForecastStaticPolicy, make_baseline
    from chute_mapper.learning.model_io import resolve_model
    from chute_mapper.mapping.evaluation import format_table
    from chute_mapper.learning.learned_policy import load_policy
    from chute_mapper.learning.model_io import ModelError
    from chute_mapper.bag.recorded import read_days
    from chute_mapper.mapping.runner import policy_seed
    from sim_node.scenario import Scenario

    try:
        days = read_days(args.bag)
    except BagError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    scenario = Scenario(days[0].scenario)
    cfg = scenario.config.floor
    try:
        if args.policy in BASELINES:
            pol = ForecastStaticPolicy(cfg, scenario.groups, scenario.years(), "mixture") if args.policy == "static" else make_baseline(args.policy, cfg)
        else:
            path = resolve_model(args.policy, scenario.name)
            pol = load_policy(path, cfg)
    except (ModelError, ValueError, Exception) as exc:  # noqa: BLE001 - every failure to get a policy is a usage error here
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    floor = scenario.floor()
    rows, out = [], []
    for rd in days:
        obs = floor.reset_recorded(rd.arrivals, label=f"{args.bag} day {rd.day}")
        pol.reset(policy_seed(0, rd.day))
        while not floor.done:
            floor.step(pol.act(obs))
            obs = floor.observe()
        new = floor.metrics().to_dict()
        rows.append((f"{rd.day} recorded", rd.metrics))
        rows.append((f"{rd.day} {pol.name[:9]}", new))
        out.append({"day": rd.day, "date": rd.date.isoformat(), "recorded": {k: rd.metrics.get(k) for k in new}, "replayed": new})
    if args.json:
        print(json.dumps({"bag": args.bag, "policy": pol.name, "days": out}, indent=2))
    else:
        print(f"closed-loop replay of {args.bag} with {pol.name}: the recorded day against the same induction under the new policy")
        print(format_table(rows, first="day"))
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    return open_loop(args) if args.open_loop else closed_loop(args)


if __name__ == "__main__":
    sys.exit(main())
