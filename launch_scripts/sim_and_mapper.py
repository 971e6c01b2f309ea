"""Run the simulator, the mapper and the recorder as separate processes for N days, then stop them.

    .venv/bin/python launch_scripts/sim_and_mapper.py --scenario large_scale --group 21 --days 1 --model default

It waits until every node is ready (the mapper has accepted the floor, the recorder is subscribed), starts
each day through ``/sim/start_day``, prints the day's metrics as they arrive and a table at the end, then
stops everything with SIGINT (the bag is closed and valid). Ctrl-C does the same. The exit status is
non-zero when any process failed. Logs and the bag are in the run directory (``--run-dir``); every node's
warnings and errors are also shown on stderr, after the node's name (``[sim_node] [WARN] ...``). The sim waits
for the recorder (its ``wait_for_subscribers``) before a day starts. The ROS domain is ``--domain``, else
``ROS_DOMAIN_ID`` when it is set, else a random one in 1-101.

A mapper or recorder that dies is started again (``--respawn-retries`` times at most, ``--respawn-delay`` seconds
after its death: ``launch_scripts/supervision.py``), while the day goes on on the sim's fallback; a restarted
recorder writes a new bag segment (``<bag>_1``, ...) and the torn one is repaired by ``chute-mapper bag recover``.
The restarts are counted in the summary (and the JSON). Only the sim's death ends the run, with status 1.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from launch_scripts.processes import ROOT, LogRelay, NodeProcess, adopt_ros_env, choose_domain, ros_env  # noqa: E402
from launch_scripts.progress import DayProgress  # noqa: E402
from launch_scripts.supervision import Supervisor, segment_path  # noqa: E402


class Interrupted(Exception):
    pass


def parse_args(argv=None) -> argparse.Namespace:
    from sim_node.arguments import OneLineParser, argument
    from sim_node.config import DEFAULT_SCENARIO, SCENARIO_HELP
    from sim_node.params import at_least, directory_path, positive

    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, help=SCENARIO_HELP)
    p.add_argument("--group", type=argument(int, at_least(1)), default=1, help="induction group, numbered from 1")
    p.add_argument("--days", type=argument(int, at_least(0)), default=1,
                   help="days to run (default 1); 0 with --source history: one per --history-dates date")
    p.add_argument("--seed", type=argument(int, at_least(0)), default=0)
    p.add_argument("--model", default="default", help="model directory, or 'default' for the shipped one")
    p.add_argument("--solver", default="dp", choices=("dp", "ortools"))
    p.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    p.add_argument("--step-period", type=argument(float, positive), default=1.0,
                   help="realtime: seconds of wall time per step")
    p.add_argument("--assignment-timeout", type=argument(float, positive), default=2.0,
                   help="lockstep: seconds the sim waits for an answer")
    p.add_argument("--source", default="group", choices=("group", "history"))
    p.add_argument("--history-dates", default="", help="source history: comma list of ISO dates of history days")
    p.add_argument("--run-dir", default=None, type=argument(str, directory_path),
                   help="folder for logs and the bag (default runs/sim_and_mapper_<time>)")
    p.add_argument("--bag", default=None, type=argument(str, directory_path),
                   help="bag directory, new or empty (default <run-dir>/bag)")
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--no-mapper", action="store_true", help="run the sim alone: every step uses its fallback")
    p.add_argument("--domain", type=int, default=None,
                   help="ROS domain id (default: ROS_DOMAIN_ID when it is set, else random in 1-101)")
    p.add_argument("--json", action="store_true", help="print the days' metrics as JSON")
    p.add_argument("--ready-timeout", type=argument(float, positive), default=90.0)
    p.add_argument("--respawn-retries", type=argument(int, at_least(0)), default=3,
                   help="restarts of a dead mapper or recorder, each, in a run (default 3; 0: none)")
    p.add_argument("--respawn-delay", type=argument(float, at_least(0)), default=1.0,
                   help="seconds between a mapper's or recorder's death and its restart (default 1)")
    args = p.parse_args(argv)
    if args.days == 0 and args.source != "history":
        p.error("argument --days: must be >= 1 (0 runs one day per --history-dates date, with --source history)")
    return args


@dataclass(frozen=True)
class Plan:
    """Where the run goes and what it runs: derived from the arguments before anything starts."""

    run_dir: Path
    domain: int
    env: dict[str, str]
    bag: Path
    history_dates: list[str]
    n_days: int


def make_plan(args: argparse.Namespace) -> Plan:
    run_dir = Path(args.run_dir or ROOT / "runs" / f"sim_and_mapper_{dt.datetime.now().strftime('%Y%m%d_%H%M%S')}")
    run_dir.mkdir(parents=True, exist_ok=True)
    domain = choose_domain(args.domain)
    env = ros_env(domain, run_dir / "ros_log")
    bag = Path(args.bag) if args.bag else run_dir / "bag"
    history_dates = [d for d in args.history_dates.split(",") if d] or [""]
    n_days = len([d for d in history_dates if d]) if args.source == "history" and args.days <= 0 else args.days
    return Plan(run_dir, domain, env, bag, history_dates, n_days)


class Launcher:
    """The node processes of one run and the launcher's own rclpy node, which starts the days and hears them."""

    def __init__(self, args: argparse.Namespace, plan: Plan):
        self.args = args
        self.plan = plan
        self.node = None  # the launcher's rclpy node, once rclpy is initialised
        self.progress: DayProgress | None = None  # a line every few seconds while a day runs
        self.procs: list[NodeProcess] = []
        self.stop_requested = False
        self.metrics_msgs: list = []
        self.latest_day = -1  # the latest day a floor/outcome was heard of
        self.mapper_info: list = []
        self.say_to = sys.stderr if args.json else sys.stdout  # with --json, stdout holds only the JSON
        respawnable = (() if args.no_mapper else ("mapper_node",)) + (() if args.no_record else ("recorder",))
        self.supervisor = Supervisor(args.respawn_retries, args.respawn_delay, respawnable)
        self.segments: list[Path] = [] if args.no_record else [plan.bag]  # the recorder's bags, one per start
        self.restarted_at: dict[str, float] = {}  # restarted, not yet ready again: name -> when

    def request_stop(self, *_) -> None:
        self.stop_requested = True

    def start_processes(self) -> None:
        a, p = self.args, self.plan
        if not a.no_record:
            self.procs.append(NodeProcess.node("recorder", "recorder", {"output": str(p.bag)}, p.env, p.run_dir))
        sim_params = {
            "scenario": a.scenario, "group": a.group, "seed": a.seed, "mode": a.mode,
            "assignment_timeout_s": a.assignment_timeout, "step_period_s": a.step_period, "source": a.source,
            "history_dates": p.history_dates, "days": 0,
            # the sim starts no day before the recorder hears it from its first message
            "wait_for_subscribers": [""] if a.no_record else ["recorder"],
        }
        self.procs.append(NodeProcess.node("sim_node", "sim_node", sim_params, p.env, p.run_dir))
        if not a.no_mapper:
            mapper_params = {"model": a.model, "solver": a.solver}
            self.procs.append(NodeProcess.node("mapper_node", "mapper_node", mapper_params, p.env, p.run_dir))
        for proc in self.procs:
            proc.wait_ready(a.ready_timeout)

    def spin_until(self, cond, timeout: float, what: str) -> None:
        import rclpy

        deadline = time.monotonic() + timeout
        while not cond():
            if self.stop_requested:
                raise Interrupted()
            self.supervise(what)
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def warn(self, message: str) -> None:
        print(f"sim_and_mapper: {message}", file=sys.stderr, flush=True)

    def supervise(self, what: str) -> None:
        """Restart a dead mapper or recorder once its restart is due; a dead sim ends the run (RuntimeError)."""
        now = time.monotonic()
        for p in self.procs:
            code = p.returncode
            if code is not None and not self.supervisor.handled(p.name):
                verdict = self.supervisor.died(p.name, code, now, during=f"waiting for {what}")
                if verdict.action == "end_run":
                    raise RuntimeError(f"{verdict.message}:\n{p.tail()}")
                self.warn(f"{verdict.message}; the sim applies its fallback meanwhile"
                          if verdict.action == "respawn" else verdict.message)
            elif p.name in self.restarted_at and "READY" in p.output():
                self.warn(f"{p.name} is ready again, {now - self.restarted_at.pop(p.name):.1f} s after its restart")
        for name in self.supervisor.due_now(now):
            self.respawn(next(p for p in self.procs if p.name == name))

    def respawn(self, p: NodeProcess) -> None:
        n = self.supervisor.respawned(p.name)
        if p.name == "recorder":
            torn, segment = self.segments[-1], segment_path(self.plan.bag, n)
            self.segments.append(segment)
            p.respawn(output=str(segment))
            self.warn(f"recorder restarted (pid {p.pid}), recording to {segment}; {torn} was left open: "
                      f"chute-mapper bag recover {torn} repairs it")
        else:
            p.respawn()
            self.warn(f"{p.name} restarted (pid {p.pid})")
        self.restarted_at[p.name] = time.monotonic()

    def connect(self):
        """Subscribe to the days' metrics and the mapper's info; wait for every node; return the start_day client."""
        from std_srvs.srv import Trigger

        from sim_node import topics as T
        from sim_node.node_runtime import subscription

        a, node = self.args, self.node
        for topic, sink in ((T.DAY_METRICS, self.metrics_msgs), (T.MAPPER_INFO, self.mapper_info)):
            subscription(node, topic, sink.append)
        subscription(node, T.FLOOR_OUTCOME, self.on_outcome)
        client = node.create_client(Trigger, T.START_DAY_SERVICE)
        self.spin_until(lambda: client.service_is_ready(), a.ready_timeout, "the simulator's start_day service")
        if not a.no_mapper:
            self.spin_until(lambda: bool(self.mapper_info), a.ready_timeout, "the mapper to accept the floor")
        want_subs = (0 if a.no_mapper else 1) + (0 if a.no_record else 1)
        self.spin_until(lambda: node.count_subscribers(T.FLOOR_STATE) >= want_subs, a.ready_timeout,
                        "the mapper and recorder to subscribe")
        if not a.no_record:
            self.spin_until(lambda: node.count_subscribers(T.ASSIGNMENT) >= 2, a.ready_timeout,
                            "the recorder to subscribe to the assignments")
        pids = ", ".join(f"{p.name} {p.pid}" for p in self.procs)
        print(f"ready: domain {self.plan.domain}, run directory {self.plan.run_dir} (pids: {pids})", file=self.say_to,
              flush=True)
        return client

    def run_days(self, client, days: list[dict]) -> None:
        """Every day of the plan, one after the other; each day's metrics go into ``days`` as they arrive."""
        from sim_node.scenario import Scenario

        a = self.args
        n_steps = Scenario.load(a.scenario).config.floor.n_steps
        self.progress = DayProgress(n_steps)
        per_day = n_steps * (a.assignment_timeout if a.mode == "lockstep" else a.step_period) + 60
        for d in range(self.plan.n_days):
            m = self.run_day(client, d, per_day)
            days.append(m)
            print(
                f"day {m['day']} ({m['date']}, group {m['group']}): "
                f"recirculation {100 * m['recirculation_rate']:.2f}%, "
                f"throughput {m['throughput']}, fallback steps {m['fallback_steps']}"
                + (f" (aborted after {m.get('steps_run')} steps)" if m.get("aborted") else ""),
                file=self.say_to, flush=True,
            )

    def on_outcome(self, msg) -> None:
        from sim_node import topics as T

        try:
            table = T.parse_table(msg, T.OUTCOME_FIELDS)
            step, day = T.step_day(table)
        except T.TopicError:
            return  # the sim's own message: the recorder and the bag keep it; progress can skip it
        self.latest_day = max(self.latest_day, day)
        if self.progress is not None:
            self.progress.outcome(day, step, bool(table["fallback"][0]))

    def say_progress(self) -> None:
        line = self.progress.line(time.monotonic()) if self.progress is not None else None
        if line:
            print(line, file=self.say_to, flush=True)

    def run_day(self, client, d: int, timeout: float) -> dict:
        from std_srvs.srv import Trigger

        from sim_node import topics as T

        fut = client.call_async(Trigger.Request())

        def started() -> bool:  # the answer, or the day itself (a service answer can be lost while a fresh client
            return fut.done() or len(self.metrics_msgs) > d or self.latest_day >= d  # is still being discovered)

        self.spin_until(started, 30, "start_day to answer")
        if fut.done() and not fut.result().success:
            raise RuntimeError(f"the simulator refused day {d}: {fut.result().message}")
        def finished() -> bool:
            self.say_progress()
            return len(self.metrics_msgs) > d

        self.spin_until(finished, timeout, f"day {d} to finish")
        return T.parse_day_metrics(self.metrics_msgs[d])

    def shutdown(self) -> list[str]:
        """Destroy the launcher's node, stop every process; return a line for each that failed."""
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown()
        failed = self.supervisor.failures()
        # the recorder stops last, so it hears everything the others sent
        for p in sorted(self.procs, key=lambda p: p.name == "recorder"):
            handled = p.returncode is not None and self.supervisor.handled(p.name)  # given up, or restart due
            code = p.stop()
            if code not in (0, None) and not handled:
                failed.append(f"{p.name} exited with status {code} (log: {p.log_path})")
        return failed

    def summary(self) -> dict:
        """The supervision part of the run's results: restarts per node, the recorder's bag segments, give-ups."""
        return {"restarts": dict(self.supervisor.restarts), "bag_segments": [str(b) for b in self.segments],
                "gave_up": dict(self.supervisor.given_up)}


def print_results(args: argparse.Namespace, plan: Plan, days: list[dict], failed: list[str],
                  supervision: dict) -> None:
    from chute_mapper.mapping.evaluation import format_table

    if args.json:
        bag = None if args.no_record else str(plan.bag)
        print(json.dumps({"days": days, "bag": bag, "run_dir": str(plan.run_dir), **supervision, "failed": failed},
                         indent=2))
        print_failures(failed)
        return
    if days:
        keys = ("recirculation_rate", "throughput", "recirculation_amount", "missed_departure", "chutes_assigned",
                "fallback_steps")
        rows = [(f"{m['day']} ({m['date']})", m) for m in days]
        rows.append(("mean", {k: sum(m[k] for m in days) / len(days) for k in keys}))
        print(f"\nscenario {args.scenario}, model {args.model}, {args.mode}, seed {args.seed}")
        print(format_table(rows, first="day"))
    if supervision["restarts"]:
        print("restarts: " + ", ".join(f"{name} {n}" for name, n in supervision["restarts"].items()))
    segments = [b for b in supervision["bag_segments"] if Path(b).exists()]
    if segments:
        print(f"bag: {segments[0]}" + (f" (segments: {', '.join(segments)})" if len(segments) > 1 else ""))
    print_failures(failed)


def print_failures(failed: list[str]) -> None:
    for f in failed:
        print(f"failed: {f}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    try:
        plan = make_plan(args)
    except ValueError as exc:  # a domain id out of range
        print(f"sim_and_mapper: error: {exc}", file=sys.stderr, flush=True)
        return 2
    adopt_ros_env(plan.env)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    launcher = Launcher(args, plan)
    signal.signal(signal.SIGINT, launcher.request_stop)
    signal.signal(signal.SIGTERM, launcher.request_stop)
    failed: list[str] = []
    days: list[dict] = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    launcher.node = rclpy.create_node("sim_and_mapper_launcher")
    relay = LogRelay(launcher.procs, sys.stderr).start()  # the nodes' warnings and errors, on this console
    try:
        launcher.start_processes()
        launcher.run_days(launcher.connect(), days)
    except Interrupted:
        print("interrupted: stopping every process", file=sys.stderr, flush=True)
        failed.append("interrupted")
    except (RuntimeError, TimeoutError) as exc:
        print(f"sim_and_mapper: error: {exc}", file=sys.stderr, flush=True)
        failed.append(str(exc).splitlines()[0])
    finally:
        failed += launcher.shutdown()
        relay.stop()
    print_results(args, plan, days, failed, launcher.summary())
    return 130 if "interrupted" in failed else (1 if failed else 0)


def main(argv=None) -> int:
    return run(parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
