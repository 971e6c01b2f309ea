"""Replay a recorded bag.

Open loop (a mapper process answers the recorded floor states; how many answers equal the recorded ones):
    .venv/bin/python launch_scripts/replay.py BAG --open-loop [--model default] [--solver dp]

Closed loop (the simulator reruns each recorded day on its recorded induction with another policy, and
both days' metrics are printed side by side: a counterfactual):
    .venv/bin/python launch_scripts/replay.py BAG --closed-loop --policy MODEL_DIR|default|reactive|static|random
"""

from __future__ import annotations

import json
import signal
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from launch_scripts.processes import NodeProcess, adopt_ros_env, choose_domain, ros_env  # noqa: E402


def parse_args(argv=None):
    from sim_node.arguments import OneLineParser, argument
    from sim_node.params import directory_path, positive

    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("bag")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--open-loop", action="store_true")
    mode.add_argument("--closed-loop", action="store_true")
    p.add_argument("--model", default="default", help="open loop: the mapper's model")
    p.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    p.add_argument("--policy", default="default",
                   help="closed loop: a model directory, default, reactive, static or random")
    p.add_argument("--timeout", type=argument(float, positive), default=5.0,
                   help="open loop: seconds to wait for each answer")
    p.add_argument("--run-dir", default=None, type=argument(str, directory_path))
    p.add_argument("--domain", type=int, default=None,
                   help="ROS domain id (default: ROS_DOMAIN_ID when it is set, else random in 1-101)")
    p.add_argument("--json", action="store_true")
    return p.parse_args(argv)


def read_open_loop(bag: str):
    """The bag's floor info text, its floor states in order, its recorded assignments and its induction tables by
    (day, step)."""
    from chute_mapper.bag.bagfile import messages
    from sim_node import topics as T

    info_text, states, recorded, inductions = None, [], {}, {}
    for topic, _, _, msg in messages(bag, [T.FLOOR_INFO, T.FLOOR_STATE, T.ASSIGNMENT, T.FLOOR_INDUCTION]):
        if topic == T.FLOOR_INFO:
            info_text = info_text or msg.data
        elif topic == T.FLOOR_STATE:
            table = T.parse_table(msg, T.STATE_FIELDS)
            states.append(table)
        elif topic == T.FLOOR_INDUCTION:
            table = T.parse_table(msg, T.INDUCTION_FIELDS)
            s, d = T.step_day(table)
            inductions[(d, s)] = table
        else:
            table = T.parse_table(msg, T.ASSIGNMENT_FIELDS)
            s, d = T.step_day(table)
            recorded[(d, s)] = table["new_chutes"].astype(int)
    return info_text, states, recorded, inductions


def open_loop(args) -> int:
    from chute_mapper.bag.bagfile import BagError
    from sim_node import topics as T

    try:
        info_text, states, recorded, inductions = read_open_loop(args.bag)
    except (BagError, T.TopicError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    if info_text is None or not states:
        print(f"replay: error: {args.bag} holds no /floor/info or no /floor/state messages", file=sys.stderr)
        return 2
    try:
        domain = choose_domain(args.domain)
    except ValueError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    run_dir = Path(args.run_dir or tempfile.mkdtemp(prefix="replay_"))
    env = ros_env(domain, run_dir / "ros_log")
    adopt_ros_env(env)
    return serve_to_mapper(args, env, run_dir, info_text, states, recorded, inductions)


def serve_to_mapper(args, env, run_dir: Path, info_text: str, states: list, recorded: dict,
                    inductions: dict | None = None) -> int:
    """Start a mapper process, send it every recorded floor state (each step's recorded induction after its answer,
    as the sim sends it: the shift monitor and an induction observation need it), compare its answers with the
    recorded ones."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = {"flag": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("replay_open_loop")
    mapper = NodeProcess.node("mapper_node", "mapper_node", {"model": args.model, "solver": args.solver}, env, run_dir)
    code = 0
    try:
        pub, answers, pub_induction = connect_mapper(node, mapper, info_text, stop)
        equal, compared, missing = ask_every_state(node, pub, answers, states, recorded, args.timeout, stop,
                                                   inductions or {}, pub_induction)
        print_open_loop(args, len(states), equal, compared, missing)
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


def connect_mapper(node, mapper: NodeProcess, info_text: str, stop: dict):
    """Publish the floor info, wait until the mapper is ready and matched; return the state publisher and the
    dict its answers land in, by (day, step)."""
    import rclpy
    from std_msgs.msg import String

    from sim_node import topics as T
    from sim_node.node_runtime import publisher, subscription

    answers: dict = {}
    publisher(node, T.FLOOR_INFO).publish(String(data=info_text))
    pub = publisher(node, T.FLOOR_STATE)
    pub_induction = publisher(node, T.FLOOR_INDUCTION)

    def on_answer(msg):
        table = T.parse_table(msg, T.ASSIGNMENT_FIELDS)
        answers[T.step_day(table)[::-1]] = table["new_chutes"].astype(int)

    sub = subscription(node, T.ASSIGNMENT, on_answer)
    mapper.wait_ready(90)
    deadline = time.monotonic() + 30
    # our own endpoints matched, not just the graph: a state sent before the match would be lost
    while pub.get_subscription_count() < 1 or pub_induction.get_subscription_count() < 1 \
            or sub.get_publisher_count() < 1:
        if time.monotonic() > deadline or stop["flag"]:
            raise TimeoutError("the mapper did not connect")
        rclpy.spin_once(node, timeout_sec=0.05)
    return pub, answers, pub_induction


def ask_every_state(node, pub, answers: dict, states: list, recorded: dict, timeout: float, stop: dict,
                    inductions: dict | None = None, pub_induction=None):
    """Publish each state, wait up to ``timeout`` s for its answer, then publish the step's recorded induction (if
    the bag has it); return (equal, compared, missing)."""
    import rclpy

    from sim_node import topics as T

    equal = compared = missing = 0
    for table in states:
        s, d = T.step_day(table)
        pub.publish(T.table_msg(T.STATE_FIELDS, table, len(table["step"])))
        end = time.monotonic() + timeout
        while (d, s) not in answers and time.monotonic() < end and not stop["flag"]:
            rclpy.spin_once(node, timeout_sec=0.01)
        if stop["flag"]:
            raise KeyboardInterrupt
        if pub_induction is not None and (d, s) in (inductions or {}):
            table = inductions[(d, s)]
            pub_induction.publish(T.table_msg(T.INDUCTION_FIELDS, table, len(table["step"])))
        if (d, s) not in answers:
            missing += 1
            continue
        if (d, s) in recorded:
            compared += 1
            equal += bool((answers[(d, s)] == recorded[(d, s)]).all())
    return equal, compared, missing


def print_open_loop(args, n_states: int, equal: int, compared: int, missing: int) -> None:
    share = 100.0 * equal / compared if compared else 0.0
    if args.json:
        result = {"bag": args.bag, "states": n_states, "answered": n_states - missing, "compared": compared,
                  "equal": equal, "equal_pct": share}
        print(json.dumps(result, indent=2))
    else:
        print(f"open-loop replay of {args.bag}: {n_states} floor states, {n_states - missing} answered, "
              f"{equal} of {compared} recorded assignments reproduced ({share:.2f}%)")


def closed_loop(args) -> int:
    from chute_mapper.bag.bagfile import BagError
    from chute_mapper.bag.recorded import read_days
    from chute_mapper.learning.learned_policy import load_policy
    from chute_mapper.learning.model_io import ModelError, resolve_model
    from chute_mapper.mapping.baselines import BASELINES, ForecastStaticPolicy, make_baseline
    from chute_mapper.mapping.evaluation import format_table
    from sim_node.scenario import Scenario
    from sim_node.seeds import policy_seed

    try:
        days = read_days(args.bag)
    except BagError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    scenario = Scenario(days[0].scenario)
    cfg = scenario.config.floor
    try:
        if args.policy in BASELINES:
            if args.policy == "static":
                pol = ForecastStaticPolicy(cfg, scenario.groups, scenario.years(), "mixture")
            else:
                pol = make_baseline(args.policy, cfg, scenario=scenario.name)
        else:
            path = resolve_model(args.policy, scenario.name)
            pol = load_policy(path, cfg)
    # every failure to get a policy is a usage error here
    except (ModelError, ValueError, Exception) as exc:  # noqa: BLE001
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
        recorded = {k: rd.metrics.get(k) for k in new}
        out.append({"day": rd.day, "date": rd.date.isoformat(), "recorded": recorded, "replayed": new})
    if args.json:
        print(json.dumps({"bag": args.bag, "policy": pol.name, "days": out}, indent=2))
    else:
        print(f"closed-loop replay of {args.bag} with {pol.name}: "
              "the recorded day against the same induction under the new policy")
        print(format_table(rows, first="day"))
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    return open_loop(args) if args.open_loop else closed_loop(args)


if __name__ == "__main__":
    sys.exit(main())
