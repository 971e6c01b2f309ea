"""``sim_node``: runs simulated days of a scenario and publishes the floor on the topic contract.

A thin adapter over ``sim_node.session`` (which day it is, which answers count, what the floor applies):
each step it publishes the simulated time and the floor state, waits for the joint action, has the session
apply it, and publishes what the step did; at the end of a day, the day's metrics. Modes:

* ``lockstep``: after publishing the state of step t it waits for the assignment that answers (day, t),
  up to ``assignment_timeout_s``;
* ``realtime``: one step every ``step_period_s`` seconds of wall time; the assignment must arrive within it.

An assignment that is missing, late, stale (another day or step), duplicated, or infeasible (over the
budget, outside the action range) is not applied: the fallback is applied instead (``fallback: reactive``,
the reactive baseline on the same observation, or ``none``: no new chutes), logged, and counted in the
day's metrics. ``sim/start_day`` (std_srvs/Trigger) starts the next day; ``days`` > 0 runs that many at
start-up. Parameters come from ``--ros-args --params-file`` and ``-p`` (``sim_node/params.py``, docs/topics.md).
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from sim_node import topics as T
from sim_node.config import ConfigError
from sim_node.floor import FEATURE_NAMES
from sim_node.node_runtime import StopFlag, node_process, parameters, publisher, run_main, subscription
from sim_node.params import SIM_PARAMS
from sim_node.readiness import missing_subscribers
from sim_node.scenario import Scenario
from sim_node.session import DaySession, DaySource, day_end_ns

INFO_PARAMS = ("mode", "seed", "group", "source", "induction", "fallback", "assignment_timeout_s", "step_period_s",
               "start_date", "history_dates")  # the dates: what a day's step is in simulated time (topics.day_date)
PUBLISHED = (T.CLOCK, T.FLOOR_INFO, T.FLOOR_STATE, T.FLOOR_INDUCTION, T.FLOOR_OUTCOME, T.DAY_METRICS)
NODE_NAME = "sim_node"  # the executable's name, so a params file keyed sim_node: applies
ACK_LINGER_S = 2.0  # before exiting, at most this long for every subscriber to acknowledge what the sim published


class SimNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.p = parameters(self, SIM_PARAMS)
        self.scenario = Scenario.load(self.p["scenario"])
        self.cfg = self.scenario.config.floor
        p = self.p
        self.days = DaySource(self.scenario, p["source"], p["group"], p["seed"], p["start_date"], p["history_dates"],
                              p["induction"])
        self.session = DaySession(self.days.floor(), p["fallback"])
        self.pub = {t: publisher(self, t) for t in PUBLISHED}
        self.assignment_sub = subscription(self, T.ASSIGNMENT, self.on_assignment)
        self.create_service(Trigger, T.relative(T.START_DAY_SERVICE), self.on_start_day)
        self.mapper_seen = False
        subscription(self, T.MAPPER_INFO, self.on_mapper_info)
        self.stop = StopFlag()  # main() replaces it with the one its signal handlers set
        self.day = -1  # index of the current (or last) day
        self.running = False
        self.queued = 0
        info = T.floor_info_text(self.scenario.config, FEATURE_NAMES, self.scenario.groups.labels,
                                 {k: self.p[k] for k in INFO_PARAMS})
        self.pub[T.FLOOR_INFO].publish(String(data=info))

    # ------------------------------------------------------------------ callbacks
    def on_assignment(self, msg) -> None:
        try:
            table = T.parse_table(msg, T.ASSIGNMENT_FIELDS)
            step, day = T.step_day(table)
        except T.TopicError as exc:
            self.session.offer_malformed()
            self.get_logger().warning(f"ignoring a malformed assignment: {exc}")
            return
        verdict = self.session.offer(day, step, table["new_chutes"], time.perf_counter())
        if verdict != "accepted":
            now = f" (now {self.session.awaiting})" if verdict == "stale" else ""
            self.get_logger().warning(f"ignoring a {verdict} assignment for day {day} step {step}{now}")

    def on_mapper_info(self, msg) -> None:
        self.mapper_seen = True

    def on_start_day(self, request, response):
        n = self.days.n_days
        if self.running:
            response.success = False
            response.message = f"day {self.day} is running; start the next one when it has finished"
        elif n is not None and self.day + 1 + self.queued >= n:
            response.success = False
            response.message = f"no more history days: {n} given in history_dates"
        else:
            self.queued += 1
            response.success = True
            response.message = f"day {self.day + self.queued} queued"
        return response

    # ------------------------------------------------------------------ days
    def _spin_until(self, deadline: float, done) -> None:
        while not done() and not self.stop:
            left = deadline - time.perf_counter()
            if left <= 0:
                return
            rclpy.spin_once(self, timeout_sec=min(left, 0.05))

    def mapper_connected(self) -> bool:
        """A mapper serves this floor and both its endpoints are matched to ours.

        DDS matches each endpoint on its own, so the mapper's announcement can arrive before its state
        subscription or assignment publisher is matched; a state sent then would be answered by nobody.
        """
        return (self.mapper_seen and self.pub[T.FLOOR_STATE].get_subscription_count() >= 1
                and self.assignment_sub.get_publisher_count() >= 1)

    def wait_for_mapper(self) -> None:
        """Wait (up to wait_for_mapper_s) for a connected mapper; without one every step uses the fallback."""
        deadline = time.perf_counter() + float(self.p["wait_for_mapper_s"])
        self._spin_until(deadline, self.mapper_connected)
        if not self.mapper_connected():
            self.get_logger().warning(f"no mapper connected within {self.p['wait_for_mapper_s']} s; "
                                      "every step will use the fallback until one does")

    def subscribers_missing(self) -> list[str]:
        """What keeps a day from starting: declared subscribers (``wait_for_subscribers``) not yet subscribed to
        floor/state, or subscriptions on the sim's topics not yet matched (``sim_node.readiness``)."""
        graph = {pub.topic_name: [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                  for i in self.get_subscriptions_info_by_topic(pub.topic_name)]
                 for pub in self.pub.values()}
        matched = {pub.topic_name: pub.get_subscription_count() for pub in self.pub.values()}
        missing = missing_subscribers(self.p["wait_for_subscribers"], self.get_namespace(),
                                      self.pub[T.FLOOR_STATE].topic_name, graph, matched)
        info = self.pub[T.FLOOR_INFO]  # latched: a late joiner gets it some time after the match
        if not missing and not info.wait_for_all_acked(Duration(seconds=0)):
            missing.append(f"{info.topic_name} not yet acknowledged by every subscriber")
        return missing

    def wait_for_acks(self, timeout_s: float) -> None:
        """Before exiting on its own: let every subscriber acknowledge what the sim published (the day's end),
        for at most ``timeout_s`` in all."""
        deadline = time.perf_counter() + timeout_s
        for pub in self.pub.values():
            pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.perf_counter())))

    def wait_for_subscribers(self) -> None:
        """Wait (up to wait_for_subscribers_s) for the declared subscribers, so they hear the day from its start."""
        if not any(self.p["wait_for_subscribers"]):
            return
        deadline = time.perf_counter() + float(self.p["wait_for_subscribers_s"])
        self._spin_until(deadline, lambda: not self.subscribers_missing())
        missing = self.subscribers_missing()
        if missing:
            self.get_logger().warning(f"starting day {self.day} without every declared subscriber after "
                                      f"{self.p['wait_for_subscribers_s']} s: {'; '.join(missing)}")

    def run_day(self) -> None:
        self.day += 1
        self.running = True
        floor, session = self.session.floor, self.session
        info, obs = self.days.start(floor, self.day)
        session.begin_day(self.day)
        drawn = f"group {info.group + 1}" if info.group >= 0 else f"induction {info.label}"
        self.get_logger().info(f"day {info.day} ({info.date}, {drawn}) starts: {self.p['mode']}")
        lockstep = self.p["mode"] == "lockstep"
        if lockstep and self.mapper_seen and not self.mapper_connected():
            self.wait_for_mapper()  # a mapper announced itself (now or on an earlier day): let its endpoints match
        self.wait_for_subscribers()
        day_t0 = time.perf_counter()
        wait_s = float(self.p["assignment_timeout_s"] if lockstep else self.p["step_period_s"])
        next_tick = time.perf_counter()
        while not floor.done and not self.stop:
            self.pub[T.CLOCK].publish(T.clock_msg(T.step_time_ns(info.date, obs.step, self.cfg.step_minutes)))
            session.open_step(obs.step, time.perf_counter())
            self.pub[T.FLOOR_STATE].publish(T.state_msg(obs, info.day))
            if lockstep:
                self._spin_until(time.perf_counter() + wait_s, lambda: session.answered)
            else:
                next_tick += wait_s
                self._spin_until(next_tick, lambda: False)
            self._publish_step(info, session.close_step(obs), wait_s)
            obs = floor.observe()
        end_clock_ns, stamp_ns = day_end_ns(info.date, session.steps_run, self.cfg)  # a stopped day: no end clock
        if end_clock_ns is not None:
            self.pub[T.CLOCK].publish(T.clock_msg(end_clock_ns))
        if stamp_ns is not None:
            self._publish_metrics(info, stamp_ns, time.perf_counter() - day_t0)
        self.running = False

    def _publish_step(self, info, applied, wait_s: float) -> None:
        if applied.cause == "missing_assignments":
            self.get_logger().warning(f"day {info.day} step {applied.step}: no assignment within {wait_s:.3f} s, "
                                      "applying the fallback")
        elif applied.cause == "infeasible_assignments":
            self.get_logger().warning(f"day {info.day}: infeasible assignment ({applied.reason}), "
                                      "applying the fallback")
        out, n, t = applied.outcome, self.cfg.n_destinations, applied.step
        self.pub[T.FLOOR_INDUCTION].publish(
            T.table_msg(T.INDUCTION_FIELDS, {"step": t, "day": info.day, "arrived": out.arrivals}, n))
        self.pub[T.FLOOR_OUTCOME].publish(T.table_msg(T.OUTCOME_FIELDS, {
            "step": t, "day": info.day, "new_chutes": applied.action, "fallback": int(applied.used_fallback),
            "inducted": out.inducted, "sorted": out.sorted, "recirculated": out.recirculated,
            "released": out.released.astype(np.int32),
        }, n))

    def _publish_metrics(self, info, end_ns: int, wall_s: float) -> None:
        m = self.session.floor.metrics(fallback_steps=self.session.fallback_steps)
        extra = {
            "day": info.day, "date": info.date.isoformat(), "group": info.group + 1, "group_label": info.label,
            "seed": int(self.p["seed"]), "source": self.p["source"], "mode": self.p["mode"],
            **self.session.summary(), "day_wall_s": round(wall_s, 4),
            **({"induction": self.p["induction"]} if self.p["induction"] else {}),
        }
        self.pub[T.DAY_METRICS].publish(T.day_metrics_msg(m, extra, end_ns, self.scenario.name))
        ended = (f"aborted after {self.session.steps_run} of {self.cfg.n_steps} steps" if self.session.aborted
                 else "done")
        self.get_logger().info(
            f"day {info.day} {ended}: recirculation {100 * m.recirculation_rate:.2f}%, throughput {m.throughput}, "
            f"fallback steps {m.fallback_steps}, round trip p50 {extra['round_trip_p50_ms']:.2f} ms"
        )


def main(args=None) -> int:
    def body() -> int:
        with node_process(NODE_NAME, SimNode, args, (ConfigError,)) as (node, stop):
            node.stop = stop  # the day loop checks it between steps and while waiting
            print("READY sim_node", flush=True)
            auto = int(node.p["days"])
            if auto > 0:
                node.wait_for_mapper()
                node.queued += auto
            while not stop:
                if node.queued > 0:
                    node.queued -= 1
                    node.run_day()
                    if node.queued == 0 and auto > 0 and node.p["exit_when_done"]:
                        break
                else:
                    rclpy.spin_once(node, timeout_sec=0.1)
            if node.day >= 0:  # nothing published before a clean exit is lost: a day's end, an aborted day's metrics
                node.wait_for_acks(ACK_LINGER_S)
            return 0

    return run_main(NODE_NAME, body, SIM_PARAMS, __doc__, args)


if __name__ == "__main__":
    sys.exit(main())
