"""Mapper decision latency and the simulator's round trip over ROS, against a bare rclpy echo.

Run: .venv/bin/python bench/ros_latency.py [--days 1] [--solver dp]
Goals (issue 4): mapper p99 under 5 ms with the dp solver on the large-scale floor; a full lockstep day
under 5 s. Figures:
  * decision latency: the mapper's own measure, floor state received -> assignment published (/mapper/latency)
  * round trip seen by the sim: state published -> assignment received (the day's metrics, p50/p99)
  * bare echo: a message of the same size (the large-scale floor state) published by one process and
    echoed back by another rclpy process, timed by the first (the floor's transport cost alone)
Everything runs on loopback, on ROS_DOMAIN_ID when it is set, else on a random ROS domain; both
measurements come from the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from launch_scripts.processes import NodeProcess, adopt_ros_env, choose_domain, ros_env  # noqa: E402

ECHO = r'''
import signal, sys, rclpy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Int32MultiArray
from sim_node import topics as T
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1)); signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
n = rclpy.create_node("bare_echo")
pub = n.create_publisher(Int32MultiArray, "/bench/echo_back", T.qos(T.FLOOR_STATE, durable=True))  # as node_runtime
n.create_subscription(Int32MultiArray, "/bench/echo", pub.publish, T.qos(T.FLOOR_STATE))
print("READY echo", flush=True)
while not stop:
    rclpy.spin_once(n, timeout_sec=0.1)
n.destroy_node(); rclpy.try_shutdown()
'''


def percentiles(xs):
    import numpy as np

    a = np.asarray(xs, dtype=float)
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--days", type=int, default=1)
    p.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    p.add_argument("--echoes", type=int, default=1000)
    return p.parse_args()


def lockstep_days(args: argparse.Namespace, run: Path, domain: int):
    """A full lockstep run through the launcher (sim + mapper + recorder): its JSON output and its wall time,
    or None (after printing the launcher's output) if it failed."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, str(ROOT / "launch_scripts" / "sim_and_mapper.py"), "--scenario", "large_scale",
                        "--group", "21", "--days", str(args.days), "--solver", args.solver,
                        "--run-dir", str(run / "day"), "--domain", str(domain), "--json"],
                       capture_output=True, text=True, env=dict(os.environ))
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        print(r.stdout + r.stderr)
        return None
    return json.loads(r.stdout[r.stdout.index("{"):]), wall


def bag_figures(bag: str):
    """The mapper's decision latencies (ms) and the sorted simulated clock times (ns) recorded in ``bag``."""
    from chute_mapper.bag.bagfile import messages
    from sim_node import topics as T

    lat = [float(T.parse_table(m)["latency_ms"][0]) for _, _, _, m in messages(bag, [T.MAPPER_LATENCY])]
    clocks = sorted(t for _, _, t, _ in messages(bag, [T.CLOCK]))
    return lat, clocks


def echo_round_trips(env: dict[str, str], run: Path, echoes: int):
    """Round trips (ms) of a large-scale floor state through a bare rclpy echo process, and the message."""
    echo = NodeProcess("echo", [sys.executable, "-c", ECHO], env, run)
    from sim_node import topics as T
    from sim_node.scenario import Scenario

    floor = Scenario.load("large_scale").floor()
    msg = T.state_msg(floor.reset(0, 0), 0)
    try:
        echo.wait_ready(60)
        rtts = ping(msg, echoes)
    finally:
        echo.stop()
    return rtts, msg


def ping(msg, echoes: int, warm_up: int = 50) -> list[float]:
    """Publish ``msg`` to the echo node ``warm_up + echoes`` times, each after the last came back; the round
    trips (ms) after the warm-up."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Int32MultiArray

    from sim_node import topics as T

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_pinger")
    got, rtts = [], []
    pub = node.create_publisher(Int32MultiArray, "/bench/echo", T.qos(T.FLOOR_STATE, durable=True))
    sub = node.create_subscription(Int32MultiArray, "/bench/echo_back", lambda m: got.append(time.perf_counter()),
                                   T.qos(T.FLOOR_STATE))
    end = time.monotonic() + 30
    while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:  # our endpoints matched, not the graph
        if time.monotonic() > end:
            raise SystemExit("ros_latency: the echo node did not connect within 30 s")
        rclpy.spin_once(node, timeout_sec=0.05)
    for i in range(echoes + warm_up):
        n0 = len(got)
        t = time.perf_counter()
        pub.publish(msg)
        while len(got) == n0:
            if time.perf_counter() - t > 10:
                raise SystemExit(f"ros_latency: echo {i} not answered within 10 s")
            rclpy.spin_once(node, timeout_sec=0.5)
        if i >= warm_up:
            rtts.append(1e3 * (got[-1] - t))
    node.destroy_node()
    rclpy.try_shutdown()
    return rtts


def print_report(args, domain: int, days: list[dict], lat, clocks, rtts, size: int, wall: float) -> None:
    import numpy as np

    l50, l99 = percentiles(lat)
    e50, e99 = percentiles(rtts)
    rt50 = float(np.mean([d["round_trip_p50_ms"] for d in days]))
    rt99 = float(np.mean([d["round_trip_p99_ms"] for d in days]))
    print(f"ROS latency, large-scale floor, {args.solver} solver, {len(days)} lockstep day(s), domain {domain}")
    print(f"  mapper decision latency (state in -> assignment out): p50 {l50:6.3f} ms   p99 {l99:6.3f} ms"
          "   (goal p99 < 5 ms)")
    print(f"  round trip seen by the sim (state out -> answer in)  : p50 {rt50:6.3f} ms   p99 {rt99:6.3f} ms")
    print(f"  bare rclpy echo of a {size}-byte state               : p50 {e50:6.3f} ms   p99 {e99:6.3f} ms")
    print(f"  round trip / bare echo                               : p50 {rt50 / e50:6.2f} x   p99 {rt99 / e99:6.2f} x")
    day_s = float(np.mean([d["day_wall_s"] for d in days]))
    print(f"  one lockstep day, 132 steps (start_day -> day metrics)   : {day_s:6.2f} s          (goal < 5 s)")
    print(f"  the whole launcher run (start-up, {len(days)} day(s), shutdown): {wall:.1f} s; "
          f"simulated hours in the bag: {(clocks[-1] - clocks[0]) / 3.6e12:.1f}")


def main() -> int:
    args = parse_args()
    run = Path(tempfile.mkdtemp(prefix="ros_latency_"))
    try:
        domain = choose_domain()  # ROS_DOMAIN_ID when it is set, else random in 1-101
    except ValueError as exc:
        raise SystemExit(f"ros_latency: error: {exc}") from None
    env = ros_env(domain, run / "ros_log")
    adopt_ros_env(env)
    launched = lockstep_days(args, run, domain)  # 1. a full lockstep day through the launcher
    if launched is None:
        return 1
    out, wall = launched
    lat, clocks = bag_figures(out["bag"])
    rtts, msg = echo_round_trips(env, run, args.echoes)  # 2. bare rclpy echo of a message of the same size
    print_report(args, domain, out["days"], lat, clocks, rtts, len(msg.data) * 4, wall)
    return 0


if __name__ == "__main__":
    sys.exit(main())
