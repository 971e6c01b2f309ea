"""``mapper_node``: the trained DRMARL policy on the topic contract, guarded by its shift monitor.

A thin adapter: it learns the floor from ``floor/info`` (latched), loads the model (``model``: a model
directory, or ``default``: the shipped model for the floor's scenario) and refuses to start, with a
message naming both sides, if the model does not fit that floor. Then, for every ``floor/state``, it
computes Q' for every destination, solves the integer program (``solver``: ``dp`` or ``ortools``) and
publishes the assignment for that (day, step) and its decision latency. A state that breaks the contract or
the floor (docs/topics.md, "What the mapper refuses") is refused with its reason in the log and counted
(``refused``); the simulator then applies its fallback for that step. A floor info it cannot use is fatal.

It feeds every ``floor/induction`` to the model's shift monitor and publishes the reading on ``mapper/shift``; once
the monitor flags the day as outside the model's training set, the ``guard`` rule maps the rest of the day (the
switch is announced on ``mapper/info`` and in the log), and each day's guard record goes on ``mapper/day_report``.
What it decides there is ``chute_mapper/ros/guarded_mapper.py`` (ROS-free).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import rclpy
import yaml
from rclpy.node import Node
from std_msgs.msg import String

from chute_mapper.learning.deployment import scenario_warning
from chute_mapper.learning.deployment import warning as deployment_warning
from chute_mapper.learning.learned_policy import Decision, VDNPolicy, set_torch_threads
from chute_mapper.learning.model_io import resolve_model
from chute_mapper.mapping.allocation import AllocationError
from chute_mapper.ros.guarded_mapper import INDUCTION_WAIT_S, Announcement, DayRecord, GuardedMapper, ShiftRow
from chute_mapper.ros.params import MAPPER_PARAMS
from sim_node import topics as T
from sim_node.config import ConfigError, ScenarioConfig
from sim_node.errors import InputError
from sim_node.floor import FloorObservation
from sim_node.node_runtime import node_process, parameters, publisher, run_main, subscription

NODE_NAME = "mapper_node"  # the executable's name, so a params file keyed mapper_node: applies


def info_summary(path, manifest, solver: str, scenario_name: str) -> dict:
    """What ``mapper/info`` says about the model it serves, with the not-worth-deploying warning if it has one."""
    summary = {"model": str(path), "name": manifest.name, "algo": manifest.algo,
               "group_selection": manifest.group_selection, "solver": solver, "scenario": scenario_name}
    not_worth = deployment_warning(manifest)
    if not_worth:
        summary["warning"] = not_worth
    return summary


def floor_policy(info_text: str, model: str, solver: str) -> tuple[ScenarioConfig, Path, VDNPolicy]:
    """The floor a ``floor/info`` text describes and the policy that serves it.

    Raises InputError (TopicError, ConfigError, ModelError) naming what is wrong: the mapper cannot start."""
    scenario = T.scenario_from_info(T.parse_floor_info(info_text))
    path = resolve_model(model, scenario.name)
    return scenario, path, VDNPolicy.load(path, scenario.floor, solver)


def read_state(msg, cfg) -> tuple[int, int, FloorObservation]:
    """(step, day, observation) of one ``floor/state`` message; TopicError, naming the field and the value, when
    the state breaks the contract or the floor."""
    table = T.parse_table(msg, T.STATE_FIELDS)
    obs = T.observation_from_table(table, cfg)
    step, day = T.step_day(table)
    return step, day, obs


def decide_state(policy: VDNPolicy, msg) -> tuple[int, int, Decision]:
    """(step, day, decision) for one ``floor/state`` message (TopicError as ``read_state``)."""
    step, day, obs = read_state(msg, policy.cfg)
    return step, day, policy.decide(obs)


class MapperNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.p = parameters(self, MAPPER_PARAMS, self.on_parameter)
        set_torch_threads(self.p["torch_threads"])
        self.served: GuardedMapper | None = None
        self.summary: dict = {}
        self.fatal: str | None = None
        self.decisions = 0
        self.refused = 0  # floor states refused (they break the contract or the floor)
        self.pending: tuple | None = None  # a state waiting for the previous step's induction: (step, day, obs, t0)
        self.pub_assign = publisher(self, T.ASSIGNMENT)
        self.pub_latency = publisher(self, T.MAPPER_LATENCY)
        self.pub_info = publisher(self, T.MAPPER_INFO)
        self.pub_shift = publisher(self, T.MAPPER_SHIFT)
        self.pub_report = publisher(self, T.MAPPER_DAY_REPORT)
        subscription(self, T.FLOOR_INFO, self.on_info)
        subscription(self, T.FLOOR_INDUCTION, self.on_induction)  # before the state: taken first when both wait
        subscription(self, T.FLOOR_STATE, self.on_state)
        self.wait_timer = self.create_timer(INDUCTION_WAIT_S / 5, self.on_wait_timer)
        self.wait_timer.cancel()

    def on_parameter(self, name: str, value) -> None:
        """A parameter set at run time (only the writable ones get here: ``chute_mapper/ros/params.py``)."""
        if name == "torch_threads":
            set_torch_threads(value)
        self.get_logger().info(f"parameter {name} set to {value!r}")

    @property
    def ready(self) -> bool:
        return self.served is not None

    def on_info(self, msg: String) -> None:
        try:
            scenario, path, policy = floor_policy(msg.data, self.p["model"], self.p["solver"])
            sim = T.parse_floor_info(msg.data).get("sim")
            served = GuardedMapper(policy, scenario, path, self.p["guard"], sim, self.get_logger().warning)
        except InputError as exc:  # TopicError, ConfigError, ModelError
            self.fatal = str(exc)
            return
        manifest = policy.manifest
        other_floor = scenario_warning(manifest, scenario)
        if other_floor:
            self.get_logger().warning(f"model {path} {other_floor}")
        self.summary = info_summary(path, manifest, self.p["solver"], scenario.name)
        self.summary["shift_monitor"] = served.monitor_info()
        if "warning" in self.summary:
            self.get_logger().warning(f"{path}: {self.summary['warning']}")
        if served.monitor_off:
            self.get_logger().warning(f"shift monitor off, serving {path} unguarded: {served.monitor_off}")
        if served.guard_note:
            self.get_logger().warning(served.guard_note)
        self.served = served
        self.pub_info.publish(String(data=yaml.safe_dump(self.summary, sort_keys=False)))
        self.get_logger().info(f"serving {path} ({self.summary['name']}) on '{scenario.name}' with the "
                               f"{self.p['solver']} solver, guard {served.guard_used}")

    def on_induction(self, msg) -> None:
        if not self.ready:
            return
        self.served.on_induction(msg)
        self.publish_outbox()
        if self.pending is not None and not self.served.waits_for_induction(self.pending[1], self.pending[0]):
            self.answer(*self.pending)

    def on_state(self, msg) -> None:
        t0 = time.perf_counter()
        if not self.ready:
            return
        try:
            step, day, obs = read_state(msg, self.served.cfg)
        except T.TopicError as exc:
            self.refuse(exc)
            return
        if self.pending is not None:
            self.answer(*self.pending)  # a newer state came: the waiting one is answered as it stands
        if self.served.waits_for_induction(day, step):
            self.pending = (step, day, obs, t0)
            self.wait_timer.reset()
            return
        self.answer(step, day, obs, t0)

    def on_wait_timer(self) -> None:
        if self.pending is None:
            self.wait_timer.cancel()
        elif time.perf_counter() - self.pending[3] >= INDUCTION_WAIT_S:
            self.answer(*self.pending)

    def refuse(self, exc: Exception) -> None:
        self.refused += 1
        self.get_logger().error(f"refusing a floor state ({self.refused} refused so far): {exc}")

    def answer(self, step: int, day: int, obs, t0: float) -> None:
        """Decide the state of (day, step) and publish the assignment and its latency (from the state's arrival,
        a wait for the induction included)."""
        self.pending = None
        self.wait_timer.cancel()
        try:
            decision = self.served.decide(day, step, obs)
        except AllocationError as exc:  # the solver cannot take it (a non-finite Q')
            self.refuse(exc)
            return
        answer = {"step": step, "day": day, "new_chutes": decision.action}
        self.pub_assign.publish(T.table_msg(T.ASSIGNMENT_FIELDS, answer, self.served.cfg.n_destinations))
        self.decisions += 1
        lat = {"step": step, "day": day, "latency_ms": 1e3 * (time.perf_counter() - t0),
               "qnet_ms": decision.qnet_ms, "solve_ms": decision.solve_ms}
        self.pub_latency.publish(T.table_msg(T.LATENCY_FIELDS, lat, 1, float64=True))
        self.publish_outbox()

    def publish_outbox(self) -> None:
        for item in self.served.drain():
            if isinstance(item, ShiftRow):
                self.pub_shift.publish(T.table_msg(T.SHIFT_FIELDS, item.columns, item.n, float64=True,
                                                   column=T.SHIFT_COLUMN))
            elif isinstance(item, Announcement):
                self.summary["switch"] = item.switch
                self.pub_info.publish(String(data=yaml.safe_dump(self.summary, sort_keys=False)))
            elif isinstance(item, DayRecord):
                self.pub_report.publish(T.mapper_day_report_msg(item.values, item.stamp_ns, self.served.scenario.name))


def main(args=None) -> int:
    def body() -> int:
        with node_process(NODE_NAME, MapperNode, args, (ConfigError,)) as (node, stop):
            announced = False
            while not stop:
                rclpy.spin_once(node, timeout_sec=0.1)
                if node.fatal:
                    node.get_logger().error(f"refusing to start: {node.fatal}")
                    print(f"mapper_node: error: {node.fatal}", file=sys.stderr, flush=True)
                    return 3
                if node.ready and not announced:
                    print("READY mapper_node", flush=True)
                    announced = True
            return 0

    return run_main(NODE_NAME, body, MAPPER_PARAMS, __doc__, args)


if __name__ == "__main__":
    sys.exit(main())
