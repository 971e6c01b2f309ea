"""What every node process does around its node: rclpy without its signal handlers, a stop flag set by
SIGINT/SIGTERM, construction errors as one line with exit status 2, and a clean shutdown.

Measured on these machines (../shared/notes/ros2-on-pypi.md): rclpy's own handlers raced a spinning
timer in 1 of 15 interrupts; a flag polled by a spin_once loop was clean in 20 of 20.
"""

from __future__ import annotations

import signal
import sys
from contextlib import contextmanager
from typing import Any, Callable, Iterator, TypeVar

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sim_node import topics as T
from sim_node.params import Param, ParameterError, rejection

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
        except (ParameterError, *errors) as exc:
            raise StartupError(f"{name}: error: {exc}") from None
        yield node, stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def parameters(node: Node, specs: dict[str, Param], on_change: Callable[[str, Any], None] | None = None) -> dict:
    """Declare a node's parameters (``sim_node.params.Param``: default, description, read-only) and return their
    values as given (params file, ``-p``).

    Every value is checked by ``sim_node.params.rejection``: a bad start-up value raises ParameterError (one line
    naming the parameter and the value); a bad or read-only one set later gets successful=False and the reason.
    The returned dict follows the values set later, and ``on_change(name, value)`` hears each."""
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    values: dict[str, Any] = {}
    declaring: dict[str, Any] = {"now": True}  # "why": the last refusal

    def check(params) -> SetParametersResult:
        for p in params:
            why = rejection(specs, p.name, p.value, at_startup=declaring["now"])
            if why:
                declaring["why"] = why
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def changed(params) -> None:
        for p in params:
            if p.name in specs and not declaring["now"]:
                values[p.name] = p.value
                if on_change is not None:
                    on_change(p.name, p.value)

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(changed)
    for k, spec in specs.items():
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                                         additional_constraints=spec.constraints)
        try:
            node.declare_parameter(k, spec.default, descriptor)
        except InvalidParameterValueException as exc:  # our check refused the start-up value: say why, one line
            raise ParameterError(declaring.get("why") or f"parameter {k}: {exc}") from None
        except InvalidParameterTypeException as exc:
            text = str(exc).removesuffix(f": {k}")  # rclpy appends the name
            raise ParameterError(f"parameter {k}: {text} (its default is {spec.default!r})") from None
    declaring["now"] = False
    values.update({k: node.get_parameter(k).value for k in specs})
    return values


def publisher(node: Node, topic: str, depth: int | None = None, namespace: str | None = None):
    """A publisher on a contract topic, with the topic's message type and QoS (sim_node/topics.py), under its
    relative name (in the node's namespace), or resolved in ``namespace`` when one is given."""
    name = T.relative(topic) if namespace is None else T.resolve(topic, namespace)
    return node.create_publisher(T.message_class(T.TYPES[topic]), name, T.qos(topic, depth))


def subscription(node: Node, topic: str, callback, depth: int | None = None, raw: bool = False,
                 namespace: str | None = None):
    """A subscription to a contract topic, with its message type and QoS; ``raw``: serialised bytes;
    ``namespace``: as for ``publisher``."""
    name = T.relative(topic) if namespace is None else T.resolve(topic, namespace)
    return node.create_subscription(T.message_class(T.TYPES[topic]), name, callback, T.qos(topic, depth), raw=raw)


def run_main(name: str, body: Callable[[], int]) -> int:
    try:
        return body()
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        return 2
