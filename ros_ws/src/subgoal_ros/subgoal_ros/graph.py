"""What a node started by hand (`ros2 run <pkg> <exe> --ros-args -p use_sim_time:=true`) learns
from the running graph instead of from parameters or files only the demo runner passes
(docs/restart.md).

- `learn`: once, before a node builds its core: other nodes' parameters through their standard
  `/<node>/get_parameters` service (rcl_interfaces/GetParameters: the simulator's `scenario`, the
  world), and the last message of latched topics other nodes keep. It runs on a short-lived node
  of its own with its own executor, so none of the caller's callbacks runs before the caller is
  ready. A topic nobody publishes (a first start: nothing to learn) costs only the discovery
  window; a topic with a publisher is waited for.
- `Keeper`: a latched topic of another node copied, message for message, to a latched topic of
  the keeping node (`/<keeper>/keep/<topic>`). Transient-local data lives in its publisher, so a
  node cannot read its own latched output back after a SIGKILL; a keeper in another process
  holds it for it. A keeper that is restarted itself gets the originals again (they are latched
  by their living publishers).
"""
from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .qos import LATCHED

DISCOVER_S = 4.0  # wall s to discover the graph (a loaded machine has taken 2 s and more)
MESSAGE_WAIT_S = 5.0  # wall s a discovered latched topic is waited for
SIM_NODE = "/sim"


@dataclass
class GraphFacts:
    """What `learn` found: parameters by node then name, the last message by topic."""

    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    messages: dict[str, Any] = field(default_factory=dict)

    def param(self, node: str, name: str) -> Any:
        return self.params.get(node, {}).get(name)


def keep_topic(keeper: str, topic: str) -> str:
    """The name under which node `keeper` keeps `topic`: `/<keeper>/keep/<topic without its slash>`."""
    return f"/{keeper}/keep/{topic.lstrip('/')}"


def _value(v: Any) -> Any:
    """An rcl_interfaces/ParameterValue as Python (None when not set)."""
    kinds = {ParameterType.PARAMETER_BOOL: "bool_value", ParameterType.PARAMETER_INTEGER: "integer_value",
             ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value",
             ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value"}
    attr = kinds.get(int(v.type))
    if attr is None:
        return None
    out = getattr(v, attr)
    return [float(x) for x in out] if attr == "double_array_value" else out


def learn(name: str, params: Mapping[str, Sequence[str]], topics: Mapping[str, type], keeper: str = "",
          context: Context | None = None, discover_s: float = DISCOVER_S,
          message_wait_s: float = MESSAGE_WAIT_S) -> GraphFacts:
    """Ask the graph: `params` {node: [parameter names]} through each node's get_parameters service,
    `topics` {topic: message type} as latched subscriptions (kept by the node `keeper`). Everything is
    waited for discover_s; then only what a node seen on the graph will give (an answer of a node
    asked, the topics of the keeper), for at most message_wait_s more. A node not seen by then is
    taken as absent (a first start, a node test). Whatever did not come is absent from the result."""
    facts = GraphFacts()
    if not params and not topics:
        return facts
    node = rclpy.create_node(f"{name}_learn", context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        got: dict[str, Any] = {}

        def keep(topic: str) -> Any:
            return lambda msg: got.__setitem__(topic, msg)

        for topic, mtype in topics.items():
            node.create_subscription(mtype, topic, keep(topic), LATCHED)
        clients = {n: node.create_client(GetParameters, f"{n.rstrip('/')}/get_parameters") for n in params}
        calls: dict[str, Any] = {}
        discovered = time.monotonic() + discover_s
        while True:
            executor.spin_once(timeout_sec=0.05)
            for n, client in clients.items():
                if n not in calls and client.service_is_ready():
                    calls[n] = client.call_async(GetParameters.Request(names=list(params[n])))
            pending_params = [n for n in clients if not (n in calls and calls[n].done())]
            pending_topics = [t for t in topics if t not in got]
            if not pending_params and not pending_topics:
                break
            now = time.monotonic()
            if now < discovered:
                continue
            # discovery is over: wait on only for what the nodes seen will give
            names = set(node.get_node_names())
            needed = [n for n in pending_params if n.strip("/") in names]
            needed += pending_topics if keeper in names else []
            if not needed or now >= discovered + message_wait_s:
                break
        for n, call in calls.items():
            if call.done() and call.result() is not None:
                facts.params[n] = {k: _value(v) for k, v in zip(params[n], call.result().values, strict=False)}
        facts.messages = dict(got)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    return facts


class Keeper:
    """Copies each latched `topic` of another node to the latched `/<node>/keep/<topic>` of `node`
    (the publisher is made at the first message, so a keeper with nothing to keep publishes nothing)."""

    def __init__(self, node: Node, topics: Mapping[str, type]) -> None:
        self._node = node
        self._pubs: dict[str, Any] = {}
        self.kept: dict[str, Any] = {}
        for topic, mtype in topics.items():
            node.create_subscription(mtype, topic, self._copier(topic, mtype), LATCHED)

    def _copier(self, topic: str, mtype: type) -> Any:
        def copy(msg: Any) -> None:
            pub = self._pubs.get(topic)
            if pub is None:
                pub = self._pubs[topic] = self._node.create_publisher(mtype, keep_topic(self._node.get_name(), topic),
                                                                      LATCHED)
            self.kept[topic] = msg
            pub.publish(msg)

        return copy


__all__ = ["DISCOVER_S", "MESSAGE_WAIT_S", "SIM_NODE", "GraphFacts", "Keeper", "keep_topic", "learn"]
