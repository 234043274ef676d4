"""Foreign traffic on a stack's own topics and services, named from the ROS graph.

A dacsac stack expects a fixed set of endpoints on its topics: one simulator writes ``sim0/step_info``,
one policy node writes ``sim0/cmd_vel``, one trainer writes ``sim0/policy/weights`` and calls
``sim0/reset``. A second stack on the same ROS domain with the same namespaces (two runs on one
domain, or a node started by hand in the wrong shell) adds writers there, and both stacks then take
each other's resets, commands and weights. ``ForeignTrafficWatch`` asks the graph for the writers and
clients of the watched names at start-up and every ``period_s`` after, and reports each participant
beyond the expected count once, by node name (a second node of the same name, as the same node of two
stacks has, is said to be one).

The graph is the local DDS discovery cache: queries cost no network traffic, and a participant shows
up once discovery has matched it (well under a second on one host).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the module itself needs no rclpy: the launcher reads FOREIGN_TRAFFIC_EXIT_CODE
    from rclpy.node import Node

# Exit code of a trainer that stopped because another stack shares its topics (dacsac ros-train
# reports it by name).
FOREIGN_TRAFFIC_EXIT_CODE = 3

# rmw's placeholder for an endpoint whose participant's node names have not been discovered yet
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"
# A client the graph counts on a service but no node's client list names yet (discovery in progress)
UNNAMED_CLIENT = "(unnamed)"
# How long a finding may wait for its names before it is reported with the placeholder (s)
NAME_WAIT_S = 5.0

PUBLISHERS = "publishes on"
CLIENTS = "calls"


def node_fqn(name: str, namespace: str) -> str:
    """The fully qualified node name, ``/ns/name`` (``/name`` in the root namespace)."""
    namespace = namespace.rstrip("/")
    return f"{namespace}/{name}" if namespace else f"/{name}"


@dataclass
class Watched:
    """One topic's writers or one service's clients that the stack expects ``expected`` of, this
    node's own ``own`` among them."""

    kind: str  # PUBLISHERS or CLIENTS
    name: str  # fully qualified topic or service name
    expected: int
    own: int
    reported: set[str] = field(default_factory=set)  # the participants reported so far
    unnamed_since: float | None = None  # when a finding first waited for a node name


@dataclass(frozen=True)
class ForeignTraffic:
    """Participants beyond the expected ones on one watched name."""

    kind: str
    name: str
    nodes: tuple[str, ...]  # fully qualified names of the other nodes there (a name twice: two nodes)
    expected: int  # endpoints of other nodes the stack expects there (0 on a name of this node's own)
    domain_id: int

    def message(self) -> str:
        seen: dict[str, int] = {}
        for n in self.nodes:
            seen[n] = seen.get(n, 0) + 1
        who = ", ".join(n if k == 1 else f"{n} (x{k})" for n, k in seen.items())
        where = "besides this node" if self.expected == 0 else f"where this stack has {self.expected}"
        return (f"{len(self.nodes)} other participant(s) {self.kind} {self.name} {where}, on "
                f"ROS_DOMAIN_ID={self.domain_id}: {who}. Another stack with these namespaces shares this "
                "domain; leave ROS_DOMAIN_ID and --domain-id unset to give each dacsac run a domain of "
                "its own")


class ForeignTrafficWatch:
    """Looks for writers and clients beyond a stack's own on the names it watches (module docstring).

    ``on_foreign`` gets each new finding; by default it is logged as a warning. A node calls
    ``publisher(pub)`` / ``client(cli)`` for its own endpoints (every other writer or caller is
    foreign), ``expect_publishers(topic, n)`` / ``expect_clients(service, n)`` for names where it
    expects ``n`` endpoints of other nodes, and ``check()`` runs from a timer every ``period_s``.
    """

    def __init__(self, node: Node, on_foreign: Callable[[ForeignTraffic], None] | None = None,
                 period_s: float = 2.0) -> None:
        self._node = node
        self._me = node_fqn(node.get_name(), node.get_namespace())
        self._watched: list[Watched] = []
        self._on_foreign = on_foreign or (lambda found: node.get_logger().warning(found.message()))
        self.findings: list[ForeignTraffic] = []
        self._timer = node.create_timer(float(period_s), self.check) if period_s > 0 else None

    # ------------------------------------------------------------------------------ what to watch
    def publisher(self, publisher: object) -> None:
        """This node's own writer: nobody else may publish on its topic."""
        self._add(PUBLISHERS, publisher.topic_name, expected=1, own=1)  # type: ignore[attr-defined]

    def client(self, client: object) -> None:
        """This node's own client: nobody else may call its service."""
        self._add(CLIENTS, client.service_name, expected=1, own=1)  # type: ignore[attr-defined]

    def expect_publishers(self, topic: str, expected: int = 1) -> None:
        """``expected`` writers of other nodes on ``topic`` (relative names are resolved here)."""
        self._add(PUBLISHERS, self._node.resolve_topic_name(topic), expected=expected, own=0)

    def expect_clients(self, service: str, expected: int = 1) -> None:
        """``expected`` clients of other nodes on ``service`` (relative names are resolved here)."""
        self._add(CLIENTS, self._node.resolve_service_name(service), expected=expected, own=0)

    def _add(self, kind: str, name: str, expected: int, own: int) -> None:
        for w in self._watched:
            if w.kind == kind and w.name == name:
                w.expected += expected
                w.own += own
                return
        self._watched.append(Watched(kind, name, expected, own))

    # ------------------------------------------------------------------------------ the check
    def check(self, final: bool = False) -> list[ForeignTraffic]:
        """Ask the graph now; returns (and reports) what was not reported before. ``final``: the node
        is about to stop, so a finding is reported now with the names known so far instead of waiting
        for the rest (a run shorter than NAME_WAIT_S would otherwise end without it)."""
        new: list[ForeignTraffic] = []
        for w in self._watched:
            nodes = self._endpoints(w)
            if len(nodes) <= w.expected:
                continue
            others = list(nodes)
            for _ in range(w.own):  # this node's own endpoints are not foreign
                if self._me in others:
                    others.remove(self._me)
            # Discovery can list an endpoint before its node's name: wait for the name a while, so the
            # report names the node (and is not made twice, once unnamed and once named).
            if any(UNKNOWN_NAME in n or n == UNNAMED_CLIENT for n in others):
                now = time.monotonic()
                w.unnamed_since = now if w.unnamed_since is None else w.unnamed_since
                if now - w.unnamed_since < NAME_WAIT_S and not final:
                    continue
            else:
                w.unnamed_since = None
            # Which of the non-own endpoints is the expected one cannot be told: all are named.
            key = "|".join(sorted(others))
            if key in w.reported:
                continue
            w.reported.add(key)
            found = ForeignTraffic(w.kind, w.name, tuple(others), w.expected - w.own,
                                   int(self._node.context.get_domain_id()))
            new.append(found)
        for found in new:
            self.findings.append(found)
            self._on_foreign(found)
        return new

    def _endpoints(self, w: Watched) -> list[str]:
        """The fully qualified node names behind every writer (or client) of ``w``, one per endpoint."""
        if w.kind == PUBLISHERS:
            return [node_fqn(i.node_name, i.node_namespace)
                    for i in self._node.get_publishers_info_by_topic(w.name)]
        count = self._node.count_clients(w.name)
        if count <= w.expected:
            return ["?"] * count
        names: list[str] = []
        for name, namespace in self._node.get_node_names_and_namespaces():
            try:
                services = self._node.get_client_names_and_types_by_node(name, namespace)
            except Exception:  # the node left the graph between the two calls
                continue
            if any(s == w.name for s, _types in services):
                names.append(node_fqn(name, namespace))
        # Two nodes of one name are listed twice by the graph but their clients once per name query.
        names += [UNNAMED_CLIENT] * max(0, count - len(names))
        return names[:count]

    def destroy(self) -> None:
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
