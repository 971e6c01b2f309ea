"""``sim_node``: runs simulated days of a scenario and publishes the floor on the topic contract.

A thin adapter over ``sim_node.floor``: each step it publishes the simulated time and the floor state,
obtains a joint action, applies it, and publishes what the step did; at the end of a day, the day's
metrics. Modes:

* ``lockstep``: after publishing the state of step t it waits for the assignment that answers (day, t),
  up to ``assignment_timeout_s``;
* ``realtime``: one step every ``step_period_s`` seconds of wall time; the assignment must arrive within it.

An assignment that is missing, late, stale (another day or step), duplicated, or infeasible (over the
budget, outside the action range) is not applied: the fallback is applied instead (``fallback: reactive``,
the reactive baseline on the same observation, or ``none``: no new chutes), logged, and counted in the
day's metrics. ``/sim/start_day`` (std_srvs/Trigger) starts the next day; ``days`` > 0 runs that many at
start-up. Parameters come from ``--ros-args --params-file`` and ``-p`` (see docs/topics.md).
"""

from __future__ import annotations

import datetime as dt
import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node
from std_srvs.srv import Trigger

from sim_node import topics as T
from chute_mapper.mapping.baselines import ReactivePolicy
from sim_node.node_runtime import StopFlag, node_process, run_main
from sim_node.config import ConfigError
from sim_node.floor import FEATURE_NAMES, InfeasibleActionError, validate_actions
from sim_node.scenario import Scenario

PARAMS = {
    "scenario": "large_scale",
    "group": 1,
    "source": "group",  # group: sample days from the group's distribution; history: replay history days
    "history_dates": [""],  # source history: ISO dates of synthetic-history days, one per simulated day
    "seed": 0,
    "days": 0,
    "mode": "lockstep",
    "assignment_timeout_s": 2.0,
    "step_period_s": 1.0,
    "fallback": "reactive",
    "start_date": "2025-01-06",
    "wait_for_mapper_s": 10.0,
    "exit_when_done": False,
}


class SimNode(Node):
    def __init__(self):
        super().__init__("sim_node")
        for k, v in PARAMS.items():
            self.declare_parameter(k, v)
        g = self.get_parameter
        self.p = {k: g(k).value for k in PARAMS}
        if self.p["mode"] not in ("lockstep", "realtime"):
            raise ConfigError(f"parameter mode must be lockstep or realtime, got {self.p['mode']!r}")
        if self.p["fallback"] not in ("reactive", "none"):
            raise ConfigError(f"parameter fallback must be reactive or none, got {self.p['fallback']!r}")
        if self.p["source"] not in ("group", "history"):
            raise ConfigError(f"parameter source must be group or history, got {self.p['source']!r}")
        self.scenario = Scenario.load(self.p["scenario"])
        self.cfg = self.scenario.config.floor
        self.floor = self.scenario.floor()
        self.group = self.scenario.group_index(int(self.p["group"]))
        self.history_days = []
        if self.p["source"] == "history":
            hist = self.scenario.history
            if hist is None:
                raise ConfigError(f"scenario '{self.scenario.name}' has no history: source history needs one")
            by_date = {d.date.isoformat(): d for d in hist.days}
            for s in [x for x in self.p["history_dates"] if x]:
                if s not in by_date:
                    raise ConfigError(f"history_dates: {s} is not a day of the history ({hist.days[0].date}..{hist.days[-1].date})")
                self.history_days.append(by_date[s])
            if not self.history_days:
                raise ConfigError("source history needs history_dates (ISO dates of history days)")
        try:
            self.start_date = dt.date.fromisoformat(self.p["start_date"])
        except ValueError:
            raise ConfigError(f"start_date must be an ISO date, got {self.p['start_date']!r}") from None
        self.fallback = ReactivePolicy(self.cfg) if self.p["fallback"] == "reactive" else None
        self.pub = {t: self.create_publisher(T.message_class(T.TYPES[t]), t, T.qos(t)) for t in (T.CLOCK, T.FLOOR_INFO, T.FLOOR_STATE, T.FLOOR_INDUCTION, T.FLOOR_OUTCOME, T.DAY_METRICS)}
        self.assignment_sub = self.create_subscription(T.message_class(T.TYPES[T.ASSIGNMENT]), T.ASSIGNMENT, self.on_assignment, T.qos(T.ASSIGNMENT))
        self.create_service(Trigger, T.START_DAY_SERVICE, self.on_start_day)
        self.mapper_seen = False
        self.create_subscription(T.message_class(T.TYPES[T.MAPPER_INFO]), T.MAPPER_INFO, self.on_mapper_info, T.qos(T.MAPPER_INFO))
        self.stop = StopFlag()  # main() replaces it with the one its signal handlers set
        self.day = -1  # index of the current (or last) day
        self.running = False
        self.queued = 0
        self.awaiting: tuple[int, int] | None = None  # (day, step) whose assignment we wait for
        self.answer: np.ndarray | None = None
        self.answer_time = 0.0
        self.counts = self._zero_counts()
        self.answered: set[tuple[int, int]] = set()
        info = T.floor_info_text(
            self.scenario.config, FEATURE_NAMES, self.scenario.groups.labels,
            {k: self.p[k] for k in ("mode", "seed", "group", "source", "fallback", "assignment_timeout_s", "step_period_s")},
        )
        from std_msgs.msg import String

        self.pub[T.FLOOR_INFO].publish(String(data=info))

    @staticmethod
    def _zero_counts():
        return {"stale_assignments": 0, "duplicate_assignments": 0, "infeasible_assignments": 0, "missing_assignments": 0}

    # ------------------------------------------------------------------ callbacks
    def on_assignment(self, msg) -> None:
        try:
            table = T.parse_table(msg, T.ASSIGNMENT_FIELDS)
            step, day = T.step_day(table)
        except T.TopicError as exc:
            self.get_logger().warning(f"ignoring a malformed assignment: {exc}")
            self.counts["infeasible_assignments"] += 1
            return
        if (day, step) in self.answered:
            self.counts["duplicate_assignments"] += 1
            self.get_logger().warning(f"ignoring a duplicate assignment for day {day} step {step}")
            return
        if self.awaiting is None or (day, step) != self.awaiting:
            self.counts["stale_assignments"] += 1
            self.get_logger().warning(f"ignoring a stale assignment for day {day} step {step} (now {self.awaiting})")
            return
        if self.answer is not None:
            self.counts["duplicate_assignments"] += 1
            self.get_logger().warning(f"ignoring a duplicate assignment for day {day} step {step}")
            return
        self.answer = table["new_chutes"].astype(np.int64)
        self.answer_time = time.perf_counter()
        self.answered.add((day, step))

    def on_mapper_info(self, msg) -> None:
        self.mapper_seen = True

    def on_start_day(self, request, response):
        if self.running:
            response.success = False
            response.message = f"day {self.day} is running; start the next one when it has finished"
        elif self.p["source"] == "history" and self.day + 1 + self.queued >= len(self.history_days):
            response.success = False
            response.message = f"no more history days: {len(self.history_days)} given in history_dates"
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
        return self.mapper_seen and self.pub[T.FLOOR_STATE].get_subscription_count() >= 1 and self.assignment_sub.get_publisher_count() >= 1

    def wait_for_mapper(self) -> None:
        """Wait (up to wait_for_mapper_s) for a connected mapper; without one every step uses the fallback."""
        deadline = time.perf_counter() + float(self.p["wait_for_mapper_s"])
        self._spin_until(deadline, self.mapper_connected)
        if not self.mapper_connected():
            self.get_logger().warning(f"no mapper connected within {self.p['wait_for_mapper_s']} s; every step will use the fallback until one does")

    def run_day(self) -> None:
        self.day += 1
        self.running = True
        self.counts = self._zero_counts()
        self.answered = set()
        day, cfg = self.day, self.cfg
        if self.p["source"] == "history":
            hd = self.history_days[day]
            date, group = hd.date, hd.group
            obs = self.floor.reset_recorded(self.scenario.history.day_counts(hd), label=f"history day {date}")
        else:
            date, group = self.start_date + dt.timedelta(days=day), self.group
            obs = self.floor.reset([int(self.p["seed"]), day], group)
        if self.fallback is not None:
            self.fallback.reset([int(self.p["seed"]), day, 2])
        self.get_logger().info(f"day {day} ({date}, group {group + 1}) starts: {self.p['mode']}")
        round_trips = []
        fallbacks = 0
        lockstep = self.p["mode"] == "lockstep"
        if lockstep and self.mapper_seen and not self.mapper_connected():
            self.wait_for_mapper()  # a mapper announced itself (now or on an earlier day): let its endpoints match first
        day_t0 = time.perf_counter()
        wait_s = float(self.p["assignment_timeout_s"] if lockstep else self.p["step_period_s"])
        next_tick = time.perf_counter()
        while not self.floor.done and not self.stop:
            t = obs.step
            self.pub[T.CLOCK].publish(T.clock_msg(T.step_time_ns(date, t, cfg.step_minutes)))
            self.awaiting, self.answer = (day, t), None
            sent = time.perf_counter()
            self.pub[T.FLOOR_STATE].publish(T.state_msg(obs, day))
            if lockstep:
                self._spin_until(sent + wait_s, lambda: self.answer is not None)
            else:
                next_tick += wait_s
                self._spin_until(next_tick, lambda: False)
            self.awaiting = None
            action, used_fallback = self.answer, False
            if action is None:
                self.counts["missing_assignments"] += 1
                self.get_logger().warning(f"day {day} step {t}: no assignment within {wait_s:.3f} s, applying the fallback")
                used_fallback = True
            else:
                round_trips.append(1e3 * (self.answer_time - sent))
                try:
                    action = validate_actions(action, obs.budget, t, cfg)
                except InfeasibleActionError as exc:
                    self.counts["infeasible_assignments"] += 1
                    self.get_logger().warning(f"day {day}: infeasible assignment ({exc}), applying the fallback")
                    used_fallback = True
            if used_fallback:
                fallbacks += 1
                action = self.fallback.act(obs) if self.fallback is not None else np.zeros(cfg.n_destinations, dtype=np.int64)
            out = self.floor.step(action)
            n = cfg.n_destinations
            self.pub[T.FLOOR_INDUCTION].publish(T.table_msg(T.INDUCTION_FIELDS, {"step": t, "day": day, "arrived": out.arrivals}, n))
            self.pub[T.FLOOR_OUTCOME].publish(T.table_msg(T.OUTCOME_FIELDS, {
                "step": t, "day": day, "new_chutes": action, "fallback": int(used_fallback), "inducted": out.inducted,
                "sorted": out.sorted, "recirculated": out.recirculated, "released": out.released.astype(np.int32),
            }, n))
            obs = self.floor.observe()
        end_ns = T.step_time_ns(date, cfg.n_steps, cfg.step_minutes)
        self.pub[T.CLOCK].publish(T.clock_msg(end_ns))
        if self.floor.done:
            m = self.floor.metrics(fallback_steps=fallbacks)
            rt = np.asarray(round_trips) if round_trips else np.asarray([np.nan])
            extra = {
                "day": day, "date": date.isoformat(), "group": group + 1, "group_label": self.scenario.groups.labels[group],
                "seed": int(self.p["seed"]), "source": self.p["source"], "mode": self.p["mode"], **self.counts,
                "round_trip_p50_ms": round(float(np.nanpercentile(rt, 50)), 4), "round_trip_p99_ms": round(float(np.nanpercentile(rt, 99)), 4),
                "day_wall_s": round(time.perf_counter() - day_t0, 4),
            }
            self.pub[T.DAY_METRICS].publish(T.day_metrics_msg(m, extra, end_ns, self.scenario.name))
            self.get_logger().info(
                f"day {day} done: recirculation {100 * m.recirculation_rate:.2f}%, throughput {m.throughput}, "
                f"fallback steps {fallbacks}, round trip p50 {extra['round_trip_p50_ms']:.2f} ms"
            )
        self.running = False


def main(args=None) -> int:
    def body() -> int:
        with node_process("sim_node", SimNode, args, (ConfigError,)) as (node, stop):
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
            return 0

    return run_main("sim_node", body)


if __name__ == "__main__":
    sys.exit(main())
