"""``recorder``: writes the floor topics to a rosbag2-compatible MCAP bag directory.

Messages arrive serialised (raw subscriptions) and are written as they are; log times are simulated time, the
time of the step each message belongs to (``chute_mapper.bag.logtime``: a per-step table at its step's start, from
its (day, step) and ``floor/info``; the clock at its own time; the day metrics at their stamp; the rest at the
latest ``/clock``), so an answer is never logged after the outcome that applied it. The bag is flushed about
once a second, so a killed recorder loses at most about a second; SIGINT/SIGTERM close it properly
(``metadata.yaml`` and the MCAP summary). Each topic is written under its name on the graph, resolved in the
recorder's namespace: ``/floor/state`` in the default namespace, as every bag so far has it.
"""

from __future__ import annotations

import datetime as dt
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from chute_mapper.bag.bagfile import BagError, BagWriter
from chute_mapper.bag.logtime import LogClock
from chute_mapper.bag.recorded import bag_qos
from chute_mapper.ros.params import RECORDER_PARAMS
from sim_node import topics as T
from sim_node.node_runtime import node_process, parameters, run_main, subscription

NODE_NAME = "recorder"  # the executable's name, so a params file keyed recorder: applies


class RecorderNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        p = parameters(self, RECORDER_PARAMS)
        out = p["output"] or f"bags/recording_{dt.datetime.now().strftime('%Y%m%d_%H%M%S')}"
        self.topics = list(dict.fromkeys(T.contract_topic(t) for t in p["topics"]))  # as the constants spell them
        self.writer = BagWriter(out)
        self.log_clock = LogClock(wait_for_info=T.FLOOR_INFO in self.topics)
        self.received = {t: 0 for t in self.topics}
        self.bag_names: dict[str, str] = {}  # contract topic -> its name on the graph and in the bag
        for t in self.topics:
            depth = None if t in T.LATCHED else T.RECORDER_DEPTH
            sub = subscription(self, t, self._callback(t), depth, raw=True, catch_up=True)
            self.bag_names[t] = sub.topic_name  # resolved by rcl in this node's namespace, remappings applied
            self.writer.add_topic(sub.topic_name, T.TYPES[t], bag_qos(t))
        self.create_timer(float(p["flush_period_s"]), self.writer.flush)
        self.get_logger().info(f"recording {len(self.topics)} topics to {self.writer.path}")

    def _callback(self, topic: str):
        cls = T.message_class(T.TYPES[topic])

        def cb(data: bytes) -> None:
            self.received[topic] += 1
            try:
                msg = deserialize_message(data, cls)
            except Exception as exc:  # noqa: BLE001 - a payload rclpy cannot read: recorded as it came, at the clock
                self.get_logger().warning(f"{self.bag_names[topic]}: a message that does not deserialise ({exc})")
                msg = None
            if msg is None:
                ready = [(topic, data, self.log_clock.clock_ns or 0)]
            else:
                problem = self.log_clock.info_problem
                ready = self.log_clock.offer(topic, msg, data)
                if topic == T.FLOOR_INFO and self.log_clock.info_problem not in (None, problem):
                    self.get_logger().warning(f"floor/info gives no step times, so tables are logged at the latest "
                                              f"clock: {self.log_clock.info_problem}")
            for tp, d, t in ready:
                self.writer.write(self.bag_names[tp], d, t)

        return cb

    def close(self) -> Path:
        for tp, d, t in self.log_clock.flush():
            self.writer.write(self.bag_names[tp], d, t)
        closed = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
        return self.writer.close({"recorded_by": "chute_mapper recorder", "closed_at": closed})


def main(args=None) -> int:
    def body() -> int:
        with node_process(NODE_NAME, RecorderNode, args, (BagError,)) as (node, stop):
            print(f"READY recorder {node.writer.path}", flush=True)
            while not stop:
                rclpy.spin_once(node, timeout_sec=0.1)
            end = time.perf_counter() + 0.3  # take what is already queued before closing
            while time.perf_counter() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            path = node.close()
            print(f"recorder: closed {path} ({sum(node.received.values())} messages)", flush=True)
            return 0

    return run_main(NODE_NAME, body, RECORDER_PARAMS, __doc__, args)


if __name__ == "__main__":
    sys.exit(main())
