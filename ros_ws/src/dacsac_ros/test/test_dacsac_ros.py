"""dacsac_ros: QoS profiles, stamps, the parameter table and the resilient spin loop."""

from __future__ import annotations

import math
import threading
import time
from types import SimpleNamespace

import pytest
import rclpy
from dacsac_ros import params, qos, spin, stamps
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSReliabilityPolicy


def test_sensor_qos_defaults_to_best_effort_keep_last_volatile() -> None:
    profile = qos.sensor_qos()
    assert profile.depth == 5
    assert profile.history == QoSHistoryPolicy.KEEP_LAST
    assert profile.reliability == QoSReliabilityPolicy.BEST_EFFORT
    assert profile.durability == QoSDurabilityPolicy.VOLATILE
    assert qos.sensor_qos(2, "reliable").reliability == QoSReliabilityPolicy.RELIABLE
    with pytest.raises(ValueError, match="reliability"):
        qos.sensor_qos(5, "sometimes")
    with pytest.raises(ValueError, match="depth"):
        qos.sensor_qos(0)


def test_reliable_and_latched_qos() -> None:
    profile = qos.reliable_qos(50)
    assert (profile.depth, profile.reliability, profile.durability) == (
        50, QoSReliabilityPolicy.RELIABLE, QoSDurabilityPolicy.VOLATILE)
    latched = qos.latched_qos()
    assert (latched.depth, latched.reliability, latched.durability) == (
        1, QoSReliabilityPolicy.RELIABLE, QoSDurabilityPolicy.TRANSIENT_LOCAL)


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789])
def test_stamp_round_trip(ns: int) -> None:
    from builtin_interfaces.msg import Time

    sec, nanosec = stamps.stamp_fields(ns)
    stamp = Time(sec=sec, nanosec=nanosec)
    assert 0 <= stamp.nanosec < stamps.NS_PER_S
    assert stamps.stamp_to_ns(stamp) == ns


def test_stamp_limits() -> None:
    with pytest.raises(ValueError, match="negative"):
        stamps.stamp_fields(-1)
    with pytest.raises(ValueError, match="int32"):
        stamps.stamp_fields(2**31 * stamps.NS_PER_S)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, math.pi / 2, 3.0, -3.0])
def test_yaw_from_quaternion(yaw: float) -> None:
    q = SimpleNamespace(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    assert stamps.yaw_from_quaternion(q) == pytest.approx(yaw, abs=1e-12)
    scaled = SimpleNamespace(x=0.0, y=0.0, z=3 * q.z, w=3 * q.w)  # not normalised: same yaw
    assert stamps.yaw_from_quaternion(scaled) == pytest.approx(yaw, abs=1e-12)


def test_yaw_ignores_roll_and_pitch() -> None:
    # roll 0.2 then pitch -0.1 then yaw 0.7 (ZYX): yaw reads 0.7
    r, p, y = 0.2, -0.1, 0.7
    cr, sr, cp, sp, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2),
                              math.cos(y / 2), math.sin(y / 2))
    q = SimpleNamespace(x=sr * cp * cy - cr * sp * sy, y=cr * sp * cy + sr * cp * sy,
                        z=cr * cp * sy - sr * sp * cy, w=cr * cp * cy + sr * sp * sy)
    assert stamps.yaw_from_quaternion(q) == pytest.approx(y, abs=1e-12)


TABLE: params.ParameterTable = {
    "speed": (2.0, "a double in [0, 20]", params.float_range(0.0, 20.0), False),
    "count": (3, "an int in [1, 10]", params.int_range(1, 10), False),
    "name": ("a", "a read-only string", {}, True),
    "dirs": (Parameter.Type.STRING_ARRAY, "a string list, empty by default", {}, True),
}


@pytest.fixture()
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(context, overrides: list[Parameter] | None = None) -> Node:
    return Node("params_test", context=context, parameter_overrides=overrides or [])


def test_declare_parameters_with_descriptors(context) -> None:
    node = _node(context)
    try:
        values = params.declare_parameters(node, TABLE)
        assert values == {"speed": 2.0, "count": 3, "name": "a", "dirs": []}
        desc = node.describe_parameter("speed")
        assert desc.description == "a double in [0, 20]"
        assert desc.floating_point_range[0].to_value == 20.0
        assert node.describe_parameter("name").read_only
        assert node.describe_parameter("count").integer_range[0].from_value == 1
    finally:
        node.destroy_node()


def test_integer_override_and_set_of_a_double_become_floats(context) -> None:
    node = _node(context, [Parameter("speed", Parameter.Type.INTEGER, 4),
                           Parameter("dirs", Parameter.Type.STRING_ARRAY, ["/a", "/b"])])
    try:
        values = params.declare_parameters(node, TABLE)
        assert values["speed"] == 4.0 and isinstance(values["speed"], float)
        assert values["dirs"] == ["/a", "/b"]
        result = node.set_parameters([Parameter("speed", Parameter.Type.INTEGER, 7)])[0]
        assert result.successful, result.reason
        value = node.get_parameter("speed")
        assert value.type_ == Parameter.Type.DOUBLE and value.value == 7.0
        assert not node.set_parameters([Parameter("speed", Parameter.Type.INTEGER, 99)])[0].successful
        assert not node.set_parameters([Parameter("count", Parameter.Type.DOUBLE, 2.0)])[0].successful
        assert not node.set_parameters([Parameter("name", Parameter.Type.STRING, "b")])[0].successful
    finally:
        node.destroy_node()


def test_out_of_range_override_is_refused(context) -> None:
    node = _node(context, [Parameter("count", Parameter.Type.INTEGER, 50)])
    try:
        with pytest.raises(InvalidParameterValueException):
            params.declare_parameters(node, TABLE)
    finally:
        node.destroy_node()


def test_set_parameters_merges_coerces_and_validates() -> None:
    current = {"speed": 2.0, "count": 3, "name": "a"}
    request = [SimpleNamespace(name="speed", type_=ParameterType.PARAMETER_INTEGER, value=5),
               SimpleNamespace(name="other", type_=ParameterType.PARAMETER_INTEGER, value=1)]
    result, values = params.set_parameters(TABLE, current, request)
    assert result.successful and values == {"speed": 5.0, "count": 3, "name": "a"}
    assert isinstance(values["speed"], float) and current["speed"] == 2.0

    def validate(v: dict) -> str | None:
        return "too fast" if v["speed"] > 4 else None

    result, values = params.set_parameters(TABLE, current, request, validate)
    assert not result.successful and result.reason == "too fast" and values is current


def test_events_requested_reads_the_environment(monkeypatch) -> None:
    monkeypatch.delenv(spin.EXECUTOR_ENV, raising=False)
    assert spin.events_requested() is (spin.DEFAULT_EXECUTOR == "events")
    monkeypatch.setenv(spin.EXECUTOR_ENV, "single")
    assert spin.events_requested() is False
    monkeypatch.setenv(spin.EXECUTOR_ENV, "events")
    assert spin.events_requested() is True
    assert spin.events_requested(False) is False
    monkeypatch.setenv(spin.EXECUTOR_ENV, "threads")
    with pytest.raises(ValueError, match="DACSAC_EXECUTOR"):
        spin.events_requested()


@pytest.mark.parametrize("events", [False, True], ids=["single", "events"])
def test_spin_survives_a_raising_callback_and_stops_on_shutdown(context, events: bool) -> None:
    node = _node(context)
    calls: list[int] = []

    def tick() -> None:
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("bad message")
        if len(calls) == 4:
            context.try_shutdown()

    node.create_timer(0.01, tick)
    logged: list[str] = []
    logger = SimpleNamespace(error=logged.append)
    done = threading.Event()
    executor = spin.make_executor(events, context=context)

    def target() -> None:
        spin.spin(node, executor, logger)
        done.set()

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    assert done.wait(10.0), "spin did not return after shutdown"
    assert len(calls) >= 4
    assert len(logged) == 1 and "bad message" in logged[0]
    executor.shutdown()
    node.destroy_node()


def test_run_node_exit_codes() -> None:
    def bad() -> Node:
        raise ValueError("mode must be one of ...")

    assert spin.run_node(bad, "bad_node", args=[]) == 2
    closed: list[Node] = []

    def good() -> Node:
        node = Node("good_node")
        node.create_timer(0.01, lambda: rclpy.try_shutdown())
        return node

    start = time.monotonic()
    assert spin.run_node(good, "good_node", args=[], events=False, close=closed.append) == 0
    assert len(closed) == 1 and time.monotonic() - start < 10
    assert not rclpy.ok()
    assert spin.run_node(good, "good_node", args=[], events=True, close=closed.append) == 0
    assert len(closed) == 2
