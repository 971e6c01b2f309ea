"""Run the simulator, the mapper and the recorder as separate processes for N days, then stop them.

    .venv/bin/python launch_scripts/sim_and_mapper.py --scenario large_scale --group 21 --days 1 --model default

It waits until every node is ready (the mapper has accepted the floor, the recorder is subscribed), starts
each day through ``/sim/start_day``, prints the day's metrics as they arrive and a table at the end, then
stops everything with SIGINT (the bag is closed and valid). Ctrl-C does the same. The exit status is
non-zero when any process failed. Logs and the bag are in the run directory (``--run-dir``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import signal
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from launch_scripts.processes import ROOT, NodeProcess, adopt_ros_env, random_domain, ros_env  # noqa: E402


class Interrupted(Exception):
    pass


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="large_scale")
    p.add_argument("--group", type=int, default=1, help="induction group, numbered from 1")
    p.add_argument("--days", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", default="default", help="model directory, or 'default' for the shipped one")
    p.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    p.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    p.add_argument("--step-period", type=float, default=1.0, help="realtime: seconds of wall time per step")
    p.add_argument("--assignment-timeout", type=float, default=2.0, help="lockstep: seconds the sim waits for an answer")
    p.add_argument("--source", default="group", choices=("group", "history"))
    p.add_argument("--history-dates", default="", help="source history: comma list of ISO dates of history days")
    p.add_argument("--run-dir", default=None, help="folder for logs and the bag (default runs/sim_and_mapper_<time>)")
    p.add_argument("--bag", default=None, help="bag directory (default <run-dir>/bag)")
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--no-mapper", action="store_true", help="run the sim alone: every step uses its fallback")
    p.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: random in 1-101)")
    p.add_argument("--json", action="store_true", help="print the days' metrics as JSON")
    p.add_argument("--ready-timeout", type=float, default=90.0)
    return p.parse_args(argv)


def run(args: argparse.Namespace) -> int:
    run_dir = Path(args.run_dir or ROOT / "runs" / f"sim_and_mapper_{dt.datetime.now().strftime('%Y%m%d_%H%M%S')}")
    run_dir.mkdir(parents=True, exist_ok=True)
    domain = args.domain if args.domain is not None else random_domain()
    env = ros_env(domain, run_dir / "ros_log")
    adopt_ros_env(env)
    bag = Path(args.bag) if args.bag else run_dir / "bag"
    history_dates = [d for d in args.history_dates.split(",") if d] or [""]
    n_days = len([d for d in history_dates if d]) if args.source == "history" and args.days <= 0 else args.days

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from sim_node import topics as T
    from chute_mapper.mapping.evaluation import format_table

    stop = {"flag": False}
    say_to = sys.stderr if args.json else sys.stdout  # with --json, stdout holds only the JSON

    def on_signal(*_):
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    procs: list[NodeProcess] = []
    failed: list[str] = []
    days: list[dict] = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("sim_and_mapper_launcher")
    try:
        if not args.no_record:
            procs.append(NodeProcess.node("recorder", "recorder", {"output": str(bag)}, env, run_dir))
        sim_params = {
            "scenario": args.scenario, "group": args.group, "seed": args.seed, "mode": args.mode,
            "assignment_timeout_s": args.assignment_timeout, "step_period_s": args.step_period, "source": args.source,
            "history_dates": history_dates, "days": 0,
        }
        procs.append(NodeProcess.node("sim_node", "sim_node", sim_params, env, run_dir))
        if not args.no_mapper:
            procs.append(NodeProcess.node("mapper_node", "mapper_node", {"model": args.model, "solver": args.solver}, env, run_dir))
        for p in procs:
            p.wait_ready(args.ready_timeout)
        metrics_msgs: list = []
        mapper_info: list = []
        node.create_subscription(T.message_class(T.TYPES[T.DAY_METRICS]), T.DAY_METRICS, metrics_msgs.append, T.qos(T.DAY_METRICS))
        node.create_subscription(T.message_class(T.TYPES[T.MAPPER_INFO]), T.MAPPER_INFO, mapper_info.append, T.qos(T.MAPPER_INFO))
        from std_srvs.srv import Trigger

        client = node.create_client(Trigger, T.START_DAY_SERVICE)

        def spin_until(cond, timeout, what):
            deadline = time.monotonic() + timeout
            while not cond():
                if stop["flag"]:
                    raise Interrupted()
                for p in procs:
                    if p.returncode is not None:
                        raise RuntimeError(f"{p.name} exited with status {p.returncode} while waiting for {what}:\n{p.tail()}")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
                rclpy.spin_once(node, timeout_sec=0.05)

        spin_until(lambda: client.service_is_ready(), args.ready_timeout, "the simulator's start_day service")
        if not args.no_mapper:
            spin_until(lambda: bool(mapper_info), args.ready_timeout, "the mapper to accept the floor")
        want_subs = (0 if args.no_mapper else 1) + (0 if args.no_record else 1)
        spin_until(lambda: node.count_subscribers(T.FLOOR_STATE) >= want_subs, args.ready_timeout, "the mapper and recorder to subscribe")
        if not args.no_record:
            spin_until(lambda: node.count_subscribers(T.ASSIGNMENT) >= 2, args.ready_timeout, "the recorder to subscribe to the assignments")
        print(f"ready: domain {domain}, run directory {run_dir}", file=say_to, flush=True)
        from sim_node.scenario import Scenario

        n_steps = Scenario.load(args.scenario).config.floor.n_steps
        per_day = n_steps * (args.assignment_timeout if args.mode == "lockstep" else args.step_period) + 60
        for d in range(n_days):
            fut = client.call_async(Trigger.Request())
            spin_until(fut.done, 30, "start_day to answer")
            if not fut.result().success:
                raise RuntimeError(f"the simulator refused day {d}: {fut.result().message}")
            spin_until(lambda: len(metrics_msgs) > d, per_day, f"day {d} to finish")
            m = T.parse_day_metrics(metrics_msgs[d])
            days.append(m)
            print(
                f"day {m['day']} ({m['date']}, group {m['group']}): recirculation {100 * m['recirculation_rate']:.2f}%, "
                f"throughput {m['throughput']}, fallback steps {m['fallback_steps']}", file=say_to, flush=True,
            )
    except Interrupted:
        print("interrupted: stopping every process", file=sys.stderr, flush=True)
        failed.append("interrupted")
    except (RuntimeError, TimeoutError) as exc:
        print(f"sim_and_mapper: error: {exc}", file=sys.stderr, flush=True)
        failed.append(str(exc).splitlines()[0])
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        # the recorder stops last, so it hears everything the others sent
        for p in sorted(procs, key=lambda p: p.name == "recorder"):
            code = p.stop()
            if code not in (0, None):
                failed.append(f"{p.name} exited with status {code} (log: {p.log_path})")
    if days:
        if args.json:
            print(json.dumps({"days": days, "bag": None if args.no_record else str(bag), "run_dir": str(run_dir)}, indent=2))
        else:
            keys = ("recirculation_rate", "throughput", "recirculation_amount", "missed_departure", "chutes_assigned", "fallback_steps")
            rows = [(f"{m['day']} ({m['date']})", m) for m in days]
            rows.append(("mean", {k: sum(m[k] for m in days) / len(days) for k in keys}))
            print(f"\nscenario {args.scenario}, model {args.model}, {args.mode}, seed {args.seed}")
            print(format_table(rows, first="day"))
    if not args.no_record and bag.exists() and not args.json:
        print(f"bag: {bag}")
    for f in failed:
        print(f"failed: {f}", file=sys.stderr)
    return 130 if "interrupted" in failed else (1 if failed else 0)


def main(argv=None) -> int:
    return run(parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
