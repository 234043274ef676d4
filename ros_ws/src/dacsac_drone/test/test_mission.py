"""mission: the corridor frame from the pose at enable, arrival / abort / pause rules, unreachable goals."""

from __future__ import annotations

import math

import pytest
from dacsac_drone.mission import Action, Box, Mission, MissionConfig, MissionState


def flying(config: MissionConfig, pose: tuple[float, float, float, float]) -> Mission:
    m = Mission(config)
    m.start(0.0)
    m.on_pose(*pose)
    m.on_bridge(0.0, True)
    assert m.update(0.0) == []
    assert m.state is MissionState.FLYING
    return m


def test_the_corridor_frame_follows_the_vehicle_until_enable_then_stays() -> None:
    m = Mission(MissionConfig(goal_x=10.0, goal_y=2.0))
    assert m.state is MissionState.IDLE and m.goal_odom() is None
    m.start(0.0)
    m.on_pose(1.0, 1.0, 1.5, 0.0)
    assert m.state is MissionState.WAITING
    assert m.goal_odom() == pytest.approx((11.0, 3.0))
    m.on_pose(5.0, -2.0, 1.5, math.pi / 2)  # moved before enable: the frame moves with it
    gx, gy = m.goal_odom()
    assert (gx, gy) == pytest.approx((5.0 - 2.0, -2.0 + 10.0))
    m.on_bridge(1.0, True)
    m.update(1.0)
    assert m.state is MissionState.FLYING
    m.on_pose(5.5, 3.0, 1.5, 0.3)  # flying: the frame is fixed where it was enabled
    assert m.goal_odom() == pytest.approx((3.0, 8.0))
    assert m.corridor_position() == pytest.approx((5.0, -0.5))


def test_arrival_holds_and_keeps_holding_when_enabled_again() -> None:
    m = flying(MissionConfig(goal_x=10.0, zone=Box(9.0, 11.0, -1.0, 1.0)), (0.0, 0.0, 1.5, math.pi))
    m.on_pose(-8.9, 0.2, 1.5, math.pi)  # 8.9 m along a heading of 180 deg: not yet
    m.on_bridge(1.0, True)
    assert m.update(1.0) == [] and m.state is MissionState.FLYING
    m.on_pose(-9.1, 0.2, 1.5, math.pi)
    assert m.update(2.0) == [Action.HOLD]
    assert m.text == "arrived"
    assert m.update(2.1) == [Action.HOLD]  # the bridge still says enabled
    m.on_bridge(2.2, False)
    assert m.update(2.2) == []
    m.on_bridge(3.0, True)  # a new enable after arrival is held again
    assert m.update(3.0) == [Action.HOLD] and m.state is MissionState.ARRIVED


def test_land_on_arrival_asks_for_hold_then_land_once() -> None:
    m = flying(MissionConfig(goal_x=5.0, zone=Box(4.0, 6.0, -1.0, 1.0), land_on_arrival=True), (0, 0, 1.5, 0))
    m.on_pose(4.5, 0.0, 1.5, 0.0)
    assert m.update(1.0) == [Action.HOLD, Action.LAND]
    assert m.update(1.1) == [Action.HOLD]


@pytest.mark.parametrize(("config", "words"), [
    (MissionConfig(goal_x=-5.0, zone=Box(-6.0, -4.0, -1.0, 1.0)), "behind the start"),
    (MissionConfig(goal_x=0.0, zone=Box(-1.0, 0.0, -1.0, 1.0)), "behind the start"),
    (MissionConfig(goal_x=60.0, zone=Box(59.0, 61.0, -5.0, 5.0)), "unreachable"),
    (MissionConfig(goal_x=20.0, goal_y=9.0, zone=Box(19.0, 21.0, 8.0, 10.0)), "unreachable"),
    (MissionConfig(zone=Box(53.0, 52.0, -5.0, 5.0)), "empty"),
    (MissionConfig(goal_x=math.nan), "finite"),
])
def test_a_goal_that_cannot_be_flown_is_aborted_with_a_reason(config: MissionConfig, words: str) -> None:
    m = Mission(config)
    m.start(0.0)
    assert m.state is MissionState.ABORTED
    assert m.text.startswith("aborted: ") and words in m.reason
    m.on_pose(0.0, 0.0, 1.5, 0.0)
    m.on_bridge(1.0, True)
    assert m.update(1.0) == [Action.HOLD]  # never flies: an enable is answered with hold


def test_leaving_the_mission_geofence_aborts() -> None:
    m = flying(MissionConfig(), (10.0, 10.0, 1.5, math.pi / 2))
    m.on_pose(10.0 + 5.6, 12.0, 1.5, math.pi / 2)  # 5.6 m to the right of the corridor's axis
    assert m.update(1.0) == [Action.HOLD]
    assert m.state is MissionState.ABORTED and "geofence" in m.reason


def test_a_pause_keeps_the_frame_and_a_new_enable_flies_on() -> None:
    m = flying(MissionConfig(goal_x=10.0), (0.0, 0.0, 1.5, 0.0))
    m.on_pose(3.0, 0.0, 1.5, 0.0)
    m.on_bridge(1.0, False)  # the pilot took over
    assert m.update(1.0) == []
    assert m.state is MissionState.WAITING and "paused" in m.text
    m.on_pose(3.5, 1.0, 1.5, 1.0)
    assert m.goal_odom() == pytest.approx((10.0, 0.0))  # not re-anchored at the new pose
    m.on_bridge(2.0, True)
    m.update(2.0)
    assert m.state is MissionState.FLYING and m.reason == ""


def test_the_time_limit_aborts_a_flight() -> None:
    m = flying(MissionConfig(time_limit_s=30.0), (0.0, 0.0, 1.5, 0.0))
    m.on_bridge(29.0, True)
    assert m.update(29.0) == []
    m.on_bridge(30.5, True)
    assert m.update(30.5) == [Action.HOLD]
    assert m.text == "aborted: time limit 30 s"


def test_a_silent_bridge_counts_as_not_enabled() -> None:
    m = flying(MissionConfig(bridge_timeout_s=1.0), (0.0, 0.0, 1.5, 0.0))
    assert m.update(0.9) == [] and m.state is MissionState.FLYING
    assert m.update(1.2) == [] and m.text == "waiting: paused: no report from the bridge for 1 s"
    m.on_bridge(5.0, True)  # a bridge (restarted) reports enabled again
    m.update(5.0)
    assert m.state is MissionState.FLYING


def test_reset_forgets_the_frame() -> None:
    m = flying(MissionConfig(goal_x=10.0), (0.0, 0.0, 1.5, 0.0))
    m.reset()
    assert m.state is MissionState.IDLE and m.frame is None
    m.on_bridge(5.0, False)
    m.start(5.0)
    m.on_pose(20.0, 0.0, 1.5, 0.0)
    assert m.goal_odom() == pytest.approx((30.0, 0.0))
