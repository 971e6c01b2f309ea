"""What every node process does around its node: rclpy without its signal handlers, a stop flag set by
SIGINT/SIGTERM, construction errors as one line with exit status 2, and a clean shutdown.

Measured on these machines (../shared/notes/ros2-on-pypi.md): rclpy's own handlers raced a spinning
timer in 1 of 15 interrupts; a flag polled by a spin_once loop was clean in 20 of 20.
"""

from __future__ import annotations

import signal
import sys
from contextlib import contextmanager
from typing import Callable, Iterator, TypeVar

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sim_node import topics as T

N = TypeVar("N", bound=Node)


class StopFlag:
    def __init__(self):
        self.value = False

    def set(self, *_):
        self.value = True

    def __bool__(self) -> bool:
        return self.value


class StartupError(Exception):
    """The node cannot start with what it was given; printed as one line, exit status 2."""


@contextmanager
def node_process(name: str, factory: Callable[[], N], args=None, errors: tuple = ()) -> Iterator[tuple[N, StopFlag]]:
    """``with node_process("sim_node", SimNode) as (node, stop): while not stop: ...``"""
    stop = StopFlag()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, stop.set)
    signal.signal(signal.SIGTERM, stop.set)
    node = None
    try:
        try:
            node = factory()
        except errors as exc:
            raise StartupError(f"{name}: error: {exc}") from None
        yield node, stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def parameters(node: Node, defaults: dict) -> dict:
    """Declare a node's parameters with their defaults; their values as given (params file, ``-p``)."""
    for k, v in defaults.items():
        node.declare_parameter(k, v)
    return {k: node.get_parameter(k).value for k in defaults}


def publisher(node: Node, topic: str, depth: int | None = None):
    """A publisher on a contract topic, with the topic's message type and QoS (sim_node/topics.py)."""
    return node.create_publisher(T.message_class(T.TYPES[topic]), topic, T.qos(topic, depth))


def subscription(node: Node, topic: str, callback, depth: int | None = None, raw: bool = False):
    """A subscription to a contract topic, with its message type and QoS; ``raw``: serialised bytes."""
    return node.create_subscription(T.message_class(T.TYPES[topic]), topic, callback, T.qos(topic, depth), raw=raw)


def run_main(name: str, body: Callable[[], int]) -> int:
    try:
        return body()
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        return 2
