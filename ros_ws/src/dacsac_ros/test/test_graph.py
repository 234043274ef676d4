"""dacsac_ros.graph: other participants on a stack's own topics and services are named, once each."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from dacsac_ros.domains import reserve_free_domain
from dacsac_ros.graph import CLIENTS, PUBLISHERS, ForeignTraffic, ForeignTrafficWatch, node_fqn
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger


@pytest.fixture
def context() -> Iterator[rclpy.Context]:
    with reserve_free_domain() as domain:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            yield ctx
        finally:
            rclpy.shutdown(context=ctx)


def _until(check: Callable[[], list[ForeignTraffic]], timeout_s: float = 10.0) -> list[ForeignTraffic]:
    """check() until it finds something (graph updates arrive through discovery), or the timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = check()
        if found:
            return found
        time.sleep(0.05)
    return []


def test_node_fqn() -> None:
    assert node_fqn("sim_node", "/sim0") == "/sim0/sim_node"
    assert node_fqn("trainer_node", "/") == "/trainer_node"


def test_own_topic_alone_is_quiet_and_a_second_writer_is_named_once(context: rclpy.Context) -> None:
    sim = Node("sim_node", namespace="/sim0", context=context)
    pub = sim.create_publisher(String, "step_info", 10)
    watch = ForeignTrafficWatch(sim, on_foreign=lambda f: None, period_s=0)
    watch.publisher(pub)
    time.sleep(0.3)
    assert watch.check() == []
    other = Node("sim_node", namespace="/sim0", context=context)  # the same node of a second stack
    other.create_publisher(String, "step_info", 10)
    found = _until(watch.check)
    assert [(f.kind, f.name, f.nodes, f.expected) for f in found] == [
        (PUBLISHERS, "/sim0/step_info", ("/sim0/sim_node",), 0)]
    assert "besides this node" in found[0].message()
    assert f"ROS_DOMAIN_ID={context.get_domain_id()}" in found[0].message()
    time.sleep(0.2)
    assert watch.check() == [], "a participant is reported once"
    assert len(watch.findings) == 1
    third = Node("intruder", namespace="/sim0", context=context)
    third.create_publisher(String, "/sim0/step_info", 10)
    found = _until(watch.check)
    assert found and "/sim0/intruder" in found[0].nodes


def test_expected_clients_are_quiet_and_one_more_is_named(context: rclpy.Context) -> None:
    sim = Node("sim_node", namespace="/sim0", context=context)
    sim.create_service(Trigger, "reset", lambda req, resp: resp)
    seen: list[ForeignTraffic] = []
    watch = ForeignTrafficWatch(sim, on_foreign=seen.append, period_s=0)
    watch.expect_clients("reset", 1)
    trainer = Node("trainer_node", context=context)
    own = trainer.create_client(Trigger, "/sim0/reset")
    trainer_watch = ForeignTrafficWatch(trainer, on_foreign=seen.append, period_s=0)
    trainer_watch.client(own)
    trainer_watch.expect_publishers("/sim0/step_info", 1)
    time.sleep(0.3)
    assert watch.check() == [] and trainer_watch.check() == []
    second = Node("trainer_node", context=context)
    second.create_client(Trigger, "/sim0/reset")
    found = _until(watch.check)
    assert found and found[0].kind == CLIENTS and found[0].name == "/sim0/reset"
    assert found[0].nodes == ("/trainer_node", "/trainer_node") and found[0].expected == 1
    assert "where this stack has 1" in found[0].message()
    mine = _until(trainer_watch.check)
    assert mine and mine[0].nodes == ("/trainer_node",) and mine[0].expected == 0
    assert seen == found + mine


def test_the_default_reporter_logs_a_warning_from_the_timer(context: rclpy.Context) -> None:
    node = Node("policy_node", namespace="/sim0", context=context)
    pub = node.create_publisher(String, "cmd_vel", 10)
    watch = ForeignTrafficWatch(node, period_s=0.1)
    watch.publisher(pub)
    teleop = Node("teleop", context=context)  # kept: a dropped node leaves the graph
    teleop.create_publisher(String, "/sim0/cmd_vel", 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + 10
    while not watch.findings and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    assert [f.nodes for f in watch.findings] == [("/teleop",)]
    watch.destroy()


def test_an_endpoint_named_late_is_reported_once_with_its_name(monkeypatch: pytest.MonkeyPatch) -> None:
    """Discovery can list an endpoint before its node's name (rmw's _NODE_NAME_UNKNOWN_): the report
    waits for the name, and gives the placeholder only after NAME_WAIT_S."""
    from types import SimpleNamespace

    from dacsac_ros import graph

    def info(name: str, namespace: str) -> SimpleNamespace:
        return SimpleNamespace(node_name=name, node_namespace=namespace)

    endpoints = [info("sim_node", "/sim0"), info(graph.UNKNOWN_NAME, "_NODE_NAMESPACE_UNKNOWN_")]
    clock = [100.0]
    monkeypatch.setattr(graph.time, "monotonic", lambda: clock[0])
    node = SimpleNamespace(
        get_name=lambda: "sim_node", get_namespace=lambda: "/sim0",
        context=SimpleNamespace(get_domain_id=lambda: 9),
        get_publishers_info_by_topic=lambda topic: list(endpoints),
        get_logger=lambda: None)
    watch = ForeignTrafficWatch(node, on_foreign=lambda f: None, period_s=0)  # type: ignore[arg-type]
    watch._add(PUBLISHERS, "/sim0/step_info", expected=1, own=1)
    assert watch.check() == []
    clock[0] += 1.0
    endpoints[1] = info("sim_node", "/sim0")  # the name arrives
    found = watch.check()
    assert [f.nodes for f in found] == [("/sim0/sim_node",)]
    endpoints.append(info(graph.UNKNOWN_NAME, "_NODE_NAMESPACE_UNKNOWN_"))
    assert watch.check() == []
    clock[0] += graph.NAME_WAIT_S
    late = watch.check()
    assert len(late) == 1 and any(graph.UNKNOWN_NAME in n for n in late[0].nodes)


def test_a_final_check_reports_at_once_with_the_names_known() -> None:
    """check(final=True), as a node runs it on its way out: a finding still waiting for a name is
    reported now, its known names given and the unknown one as rmw's placeholder, once."""
    from types import SimpleNamespace

    from dacsac_ros import graph

    def info(name: str, namespace: str) -> SimpleNamespace:
        return SimpleNamespace(node_name=name, node_namespace=namespace)

    endpoints = [info("sim_node", "/sim0"), info("probe", "/"),
                 info(graph.UNKNOWN_NAME, "_NODE_NAMESPACE_UNKNOWN_")]
    node = SimpleNamespace(
        get_name=lambda: "trainer_node", get_namespace=lambda: "/",
        context=SimpleNamespace(get_domain_id=lambda: 9),
        get_publishers_info_by_topic=lambda topic: list(endpoints),
        get_logger=lambda: None)
    reported: list = []
    watch = ForeignTrafficWatch(node, on_foreign=reported.append, period_s=0)  # type: ignore[arg-type]
    watch._add(PUBLISHERS, "/sim0/step_info", expected=1, own=0)
    assert watch.check() == [] and reported == []  # waiting for the third name
    found = watch.check(final=True)
    assert reported == found and len(found) == 1
    assert "/sim0/sim_node" in found[0].nodes and "/probe" in found[0].nodes
    assert any(graph.UNKNOWN_NAME in n for n in found[0].nodes)
    assert watch.check(final=True) == []  # once


def test_a_client_the_graph_cannot_name_yet_waits_for_its_name(monkeypatch: pytest.MonkeyPatch) -> None:
    """A service's client count can grow before any node's client list names the new client: the
    report waits for the name as it does for a publisher's, and names it once it is known."""
    from types import SimpleNamespace

    from dacsac_ros import graph

    clients = {("trainer_node", "/"): ["/sim0/reset"]}
    count = [2]
    clock = [100.0]
    monkeypatch.setattr(graph.time, "monotonic", lambda: clock[0])
    node = SimpleNamespace(
        get_name=lambda: "trainer_node", get_namespace=lambda: "/",
        context=SimpleNamespace(get_domain_id=lambda: 9),
        count_clients=lambda service: count[0],
        get_node_names_and_namespaces=lambda: list(clients),
        get_client_names_and_types_by_node=lambda name, ns: [(s, ["std_srvs/srv/Trigger"])
                                                             for s in clients[(name, ns)]],
        get_logger=lambda: None)
    watch = ForeignTrafficWatch(node, on_foreign=lambda f: None, period_s=0)  # type: ignore[arg-type]
    watch._add(graph.CLIENTS, "/sim0/reset", expected=1, own=1)
    assert watch.check() == []  # counted, not named yet
    clock[0] += 1.0
    clients[("trainer_node", "/other")] = ["/sim0/reset"]  # the name arrives
    found = watch.check()
    assert [f.nodes for f in found] == [("/other/trainer_node",)]
