"""Whether the declared subscribers (the sim's ``wait_for_subscribers``) are there, ROS-free.

The node gathers what the graph says (the nodes with a subscription on each topic it publishes, and how many of
them its own publisher has matched); ``missing_subscribers`` says what still keeps the day from starting.
"""

from __future__ import annotations

from typing import Mapping, Sequence


def qualified_node(name: str, namespace: str) -> str:
    """``recorder`` in ``/site1`` -> ``/site1/recorder``; a name that starts with ``/`` is already qualified."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def missing_subscribers(wanted: Sequence[str], namespace: str, state_topic: str,
                        subscribers: Mapping[str, Sequence[str]], matched: Mapping[str, int]) -> list[str]:
    """What is missing, one phrase each; empty when the day can start.

    ``wanted``: node names (empty entries ignored), relative to ``namespace`` unless fully qualified;
    ``subscribers``: topic -> the fully qualified names of the nodes subscribed to it (the graph);
    ``matched``: topic -> subscriptions the sim's own publisher has matched. Every wanted node must subscribe
    to ``state_topic``, and on every topic each subscription the graph shows must be matched (DDS matches each
    endpoint on its own: a subscriber the graph shows may not receive the first message yet)."""
    missing = []
    on_state = set(subscribers.get(state_topic, ()))
    for name in (n for n in wanted if n):
        node = qualified_node(name, namespace)
        if node not in on_state:
            missing.append(f"{node} is not subscribed to {state_topic}")
    for topic, nodes in subscribers.items():
        if matched.get(topic, 0) < len(nodes):
            missing.append(f"{topic}: {matched.get(topic, 0)} of {len(nodes)} subscriptions matched")
    return missing
