"""What every node process does around its node: ``--help`` (its parameters, then exit), rclpy without its signal
handlers, a stop flag set by SIGINT/SIGTERM, bad arguments, params files and construction errors as one line with
exit status 2, and a clean shutdown.

Measured on these machines (../shared/notes/ros2-on-pypi.md): rclpy's own handlers raced a spinning
timer in 1 of 15 interrupts; a flag polled by a spin_once loop was clean in 20 of 20.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import tempfile
import textwrap
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence, TypeVar

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sim_node import topics as T
from sim_node.config import ConfigError, load_yaml
from sim_node.params import Param, ParameterError, rejection

N = TypeVar("N", bound=Node)
RCLError = rclpy_implementation.RCLError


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
    try:
        with _stderr_held():  # rcl logs its own line before raising: the reason is in the exception
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:
        reason = re.sub(r", at \S+:\d+", "", str(exc)).removeprefix("failed to initialize rcl: ")
        raise StartupError(f"{name}: error: {' '.join(reason.split())}") from None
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
    relative name (in the node's namespace), or resolved in ``namespace`` when one is given. It keeps its last
    ``depth`` messages for a reader that asks for them late (``subscription(..., catch_up=True)``)."""
    name = T.relative(topic) if namespace is None else T.resolve(topic, namespace)
    return node.create_publisher(T.message_class(T.TYPES[topic]), name, T.qos(topic, depth, durable=True))


def subscription(node: Node, topic: str, callback, depth: int | None = None, raw: bool = False,
                 namespace: str | None = None, catch_up: bool = False):
    """A subscription to a contract topic, with its message type and QoS; ``raw``: serialised bytes;
    ``namespace``: as for ``publisher``; ``catch_up``: also what each publisher sent before this subscription
    matched it (up to its depth), as the recorder wants."""
    name = T.relative(topic) if namespace is None else T.resolve(topic, namespace)
    profile = T.qos(topic, depth, durable=catch_up)
    return node.create_subscription(T.message_class(T.TYPES[topic]), name, callback, profile, raw=raw)


@contextmanager
def _stderr_held() -> Iterator[None]:
    """File descriptor 2 into a temporary file meanwhile; written out after all unless the block raised RCLError
    (whose message says what rcl logged)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        keep = True
        try:
            yield
        except RCLError:
            keep = False
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            text = held.read()
            if keep and text:
                os.write(2, text)


def split_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the arguments outside ``--ros-args`` sections, the ROS arguments) of a command line, its argv[0] left out."""
    user: list[str] = []
    ros: list[str] = []
    inside = False
    for a in argv[1:]:
        if a == "--ros-args":
            inside = True
        elif inside and a == "--":
            inside = False
        else:
            (ros if inside else user).append(a)
    return user, ros


def check_params_files(name: str, ros_args: Sequence[str]) -> None:
    """Every ``--params-file`` readable, valid YAML (each key once) and a mapping, or StartupError naming the file,
    the line and the problem (rcl's own message names neither the line nor the key)."""
    files = [ros_args[i + 1] for i, a in enumerate(ros_args[:-1]) if a == "--params-file"]
    for f in files:
        try:
            data = load_yaml(f)
        except ConfigError as exc:
            raise StartupError(f"{name}: error: --params-file {exc}") from None
        if not isinstance(data, dict):
            raise StartupError(f"{name}: error: --params-file {f}: expected a mapping of node names (or /**) to "
                               f"{{ros__parameters: ...}}, got {type(data).__name__}")


def help_text(name: str, specs: dict[str, Param], doc: str) -> str:
    """``NODE --help``: what the node does (its module's first paragraph) and each parameter with its type,
    default, whether only its start-up value counts, and its description."""
    kinds = {bool: "bool", int: "integer", float: "double", str: "string", list: "string array"}
    summary = " ".join((doc or "").strip().split("\n\n")[0].replace("``", "").split())
    out = [f"usage: {name} [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]", ""]
    out += textwrap.wrap(summary, 110) + ["", f"parameters (-p NAME:=VALUE, or in a params file under {name}: "
                                              "ros__parameters:):"]
    for k, spec in specs.items():
        when = "read-only: only the start-up value counts" if spec.read_only else "can be set while running"
        out.append(f"  {k} ({kinds.get(type(spec.default), type(spec.default).__name__)}, default "
                   f"{spec.default!r}; {when})")
        out += textwrap.wrap(spec.description, 110, initial_indent="      ", subsequent_indent="      ")
    return "\n".join(out)


def run_main(name: str, body: Callable[[], int], specs: dict[str, Param] | None = None, doc: str = "",
             args: Sequence[str] | None = None) -> int:
    """Run a node process's ``body``: ``--help`` prints ``help_text`` and exits 0 without starting anything; an
    argument outside ``--ros-args``, a bad params file or a StartupError is one line on stderr, status 2."""
    argv = list(sys.argv if args is None else args)
    user, ros = split_args(argv)
    if specs is not None and {"-h", "--help"} & set(user):
        print(help_text(name, specs, doc), flush=True)
        return 0
    try:
        if user:
            raise StartupError(f"{name}: error: unrecognized argument(s) {' '.join(user)}: parameters are given as "
                               f"--ros-args -p NAME:=VALUE ({name} --help lists them)")
        check_params_files(name, ros)
        return body()
    except StartupError as exc:
        print(str(exc), file=sys.stderr, flush=True)
        return 2
