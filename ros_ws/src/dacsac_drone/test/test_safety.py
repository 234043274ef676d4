"""safety: hold/enable, the vehicle's mode and arming, emergency stop latch, link loss, stale odometry
and commands, the enable ramp, the stream stop, limits, fence and altitude floor."""

from __future__ import annotations

import math

import pytest
from dacsac_drone.frames import ZERO_COMMAND, VelocityCommand
from dacsac_drone.modes import VehicleStatus
from dacsac_drone.safety import Geofence, Mode, SafetyConfig, SafetyGate, apply_geofence, clamp_command

FENCE = Geofence(x_min=0.0, x_max=10.0, y_min=-2.0, y_max=2.0, z_min=0.5, z_max=3.0, horizon_s=1.0)
CONFIG = SafetyConfig(geofence=FENCE, cmd_timeout_s=0.5, link_timeout_s=2.0, odom_timeout_s=0.5,
                      max_horizontal_speed=2.0, max_vertical_speed=1.0, max_yaw_rate=1.0, enable_ramp_s=0.0,
                      stop_stream_after_s=2.0)
CMD = VelocityCommand(1.0, 0.5, 0.2, 0.3)
OFFBOARD = VehicleStatus("px4", True, "OFFBOARD", True, 6 << 16)
POSCTL = VehicleStatus("px4", True, "POSCTL", False, 3 << 16)
DISARMED = VehicleStatus("px4", False, "OFFBOARD", True, 6 << 16)
GUIDED = VehicleStatus("ardupilot", True, "GUIDED", True, 4)


def live_gate(t: float = 0.0, position: tuple[float, float, float] = (5.0, 0.0, 1.5),
              yaw: float = 0.0, config: SafetyConfig = CONFIG) -> SafetyGate:
    gate = SafetyGate(config)
    gate.on_heartbeat(t, OFFBOARD)
    gate.on_odometry(t, position, yaw)
    return gate


def keep_alive(gate: SafetyGate, t: float, cmd: VelocityCommand | None = CMD,
               position: tuple[float, float, float] = (5.0, 0.0, 1.5)) -> None:
    gate.on_heartbeat(t, OFFBOARD)
    gate.on_odometry(t, position, 0.0)
    if cmd is not None:
        gate.on_command(t, cmd)


def test_starts_in_hold_and_sends_zero_until_enabled() -> None:
    gate = live_gate()
    gate.on_command(0.0, CMD)
    assert gate.mode is Mode.HOLD
    assert gate.update(0.1).command == ZERO_COMMAND
    assert gate.request_enable(0.1, True) == (True, "enabled")
    gate.on_command(0.1, CMD)
    decision = gate.update(0.2)
    assert decision.forwarding and decision.command == CMD and decision.fenced == ()
    assert gate.request_enable(0.2, False)[0] is True
    assert gate.mode is Mode.HOLD and gate.update(0.25).command == ZERO_COMMAND


def test_enable_is_refused_without_link_or_odometry_or_during_estop() -> None:
    gate = SafetyGate(CONFIG)
    assert gate.request_enable(0.0, True) == (False, "refused: no autopilot heartbeat")
    gate.on_heartbeat(0.0, OFFBOARD)
    assert gate.request_enable(0.0, True)[1].startswith("refused: no fresh odometry")
    gate.on_odometry(0.0, (5.0, 0.0, 1.5), 0.0)
    gate.set_emergency_stop(True)
    assert gate.request_enable(0.1, True) == (False, "refused: emergency stop engaged")
    assert gate.mode is Mode.EMERGENCY_STOP


def test_enable_needs_an_armed_vehicle_in_offboard_or_guided_above_the_floor() -> None:
    gate = live_gate()
    gate.on_heartbeat(0.0, POSCTL)
    ok, text = gate.request_enable(0.0, True)
    assert not ok and text == "refused: vehicle in POSCTL, not OFFBOARD: switch the mode first, then enable"
    gate.on_heartbeat(0.0, DISARMED)
    ok, text = gate.request_enable(0.0, True)
    assert not ok and text.startswith("refused: vehicle disarmed")
    gate.on_heartbeat(0.0, VehicleStatus("ardupilot", True, "LOITER", False, 5))
    assert gate.request_enable(0.0, True)[1].endswith("not GUIDED: switch the mode first, then enable")
    gate.on_heartbeat(0.0, GUIDED)
    gate.on_odometry(0.0, (5.0, 0.0, 0.4), 0.0)  # floor 0.5 m
    ok, text = gate.request_enable(0.0, True)
    assert not ok and text.startswith("refused: below the altitude floor")
    gate.on_odometry(0.0, (5.0, 0.0, 1.5), 0.0)
    assert gate.request_enable(0.0, True) == (True, "enabled") and gate.mode is Mode.ENABLED


@pytest.mark.parametrize(("status", "needle"), [
    (POSCTL, "vehicle mode POSCTL (was OFFBOARD)"),
    (DISARMED, "vehicle disarmed"),
    (VehicleStatus("px4", True, "AUTO.LOITER", False, 4 << 16 | 3 << 24), "vehicle mode AUTO.LOITER"),
])
def test_any_mode_change_or_disarm_drops_to_hold_for_good(status: VehicleStatus, needle: str) -> None:
    gate = live_gate()
    assert gate.request_enable(0.0, True)[0]
    gate.on_command(0.1, CMD)
    assert gate.update(0.1).command == CMD
    gate.on_heartbeat(0.2, status)
    assert gate.mode is Mode.HOLD and needle in gate.last_event
    # the pilot switches back to OFFBOARD: still hold until a new enable
    keep_alive(gate, 0.3)
    assert gate.update(0.3).command == ZERO_COMMAND and gate.mode is Mode.HOLD
    assert gate.request_enable(0.3, True)[0]
    assert gate.update(0.35).command == CMD


def test_same_heartbeat_keeps_enabled() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    keep_alive(gate, 0.1)
    assert gate.mode is Mode.ENABLED and gate.update(0.1).forwarding


def test_stale_command_drops_to_hold_after_exactly_the_timeout() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    gate.on_command(0.0, CMD)
    keep_alive(gate, 0.5, cmd=None)
    assert gate.update(0.5).command == CMD  # age 0.5 s: not yet stale
    keep_alive(gate, 0.51, cmd=None)
    decision = gate.update(0.51)
    assert decision.command == ZERO_COMMAND and decision.reason == "hold" and gate.mode is Mode.HOLD
    assert "no live cmd_vel" in gate.last_event
    keep_alive(gate, 0.6)  # the policy is back: no motion without a new enable
    assert gate.update(0.6).command == ZERO_COMMAND


def test_an_all_zero_command_is_not_a_live_one() -> None:
    """policy_node publishes exact zeros when its camera or odometry is stale: that ages like silence."""
    gate = live_gate()
    gate.request_enable(0.0, True)
    for t in (0.0, 0.2, 0.4):
        keep_alive(gate, t, ZERO_COMMAND)
        assert gate.update(t).forwarding
    keep_alive(gate, 0.6, ZERO_COMMAND)
    assert gate.update(0.6).reason == "hold" and gate.mode is Mode.HOLD


def test_stream_stops_after_the_hold_time_without_a_live_command_and_resumes_with_one() -> None:
    gate = live_gate()  # the start (t = 0) counts as live
    assert gate.streaming(2.5)
    assert not gate.streaming(2.51)  # cmd_timeout 0.5 + stop_stream_after 2.0
    keep_alive(gate, 3.0)
    assert gate.streaming(3.0) and gate.streaming(5.5) and not gate.streaming(5.51)
    keep_alive(gate, 6.0, ZERO_COMMAND)  # zeros do not keep the stream going
    assert not gate.streaming(6.0)


def test_enable_ramps_the_speed_up_from_zero() -> None:
    gate = live_gate(config=SafetyConfig(geofence=FENCE, enable_ramp_s=2.0, max_yaw_rate=1.0))
    keep_alive(gate, 10.0)
    gate.request_enable(10.0, True)
    scales = []
    for t in (10.0, 10.5, 11.0, 12.0, 13.0):
        keep_alive(gate, t)
        d = gate.update(t)
        scales.append(d.command.vx / CMD.vx)
        k = scales[-1]
        assert (d.command.vy, d.command.yaw_rate) == pytest.approx((CMD.vy * k, CMD.yaw_rate * k))
    assert scales == pytest.approx([0.0, 0.25, 0.5, 1.0, 1.0])
    # a new enable after hold ramps again
    gate.request_enable(13.0, False)
    gate.request_enable(13.0, True)
    keep_alive(gate, 13.5)
    assert gate.update(13.5).command.vx == pytest.approx(0.25 * CMD.vx)


def test_below_the_altitude_floor_nothing_moves() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    keep_alive(gate, 0.1, VelocityCommand(1.0, 0.5, 0.5, 0.3), position=(5.0, 0.0, 0.45))
    decision = gate.update(0.1)
    assert decision.reason == "below_altitude_floor" and decision.command == ZERO_COMMAND
    keep_alive(gate, 0.2, VelocityCommand(1.0, 0.5, 0.5, 0.3), position=(5.0, 0.0, 0.55))
    assert gate.update(0.2).forwarding


def test_emergency_stop_latches_hold_until_released_and_re_enabled() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    gate.on_command(0.0, CMD)
    gate.set_emergency_stop(True)
    assert gate.update(0.1) .reason == "emergency_stop"
    gate.set_emergency_stop(False)
    gate.on_command(0.2, CMD)
    decision = gate.update(0.2)
    assert gate.mode is Mode.HOLD and decision.command == ZERO_COMMAND, "released estop resumed motion"
    assert gate.request_enable(0.2, True)[0] is True
    assert gate.update(0.2).command == CMD


def test_link_loss_drops_to_hold_and_needs_a_new_enable() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    gate.on_command(0.0, CMD)
    for t in (0.4, 0.8, 1.2, 1.6, 2.0, 2.4):
        gate.on_command(t, CMD)
        gate.on_odometry(t, (5.0, 0.0, 1.5), 0.0)
    assert gate.update(2.0).command == CMD  # heartbeat 2.0 s old: still alive
    decision = gate.update(2.4)
    assert decision.reason == "hold" and gate.mode is Mode.HOLD
    assert "heartbeat lost" in gate.last_event
    gate.on_heartbeat(2.5, OFFBOARD)
    assert gate.update(2.5).command == ZERO_COMMAND  # the link is back, but motion needs enable


def test_stale_odometry_stops() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    gate.on_command(0.55, CMD)
    gate.on_heartbeat(0.55, OFFBOARD)
    assert gate.update(0.55).reason == "stale_odometry"


def test_non_finite_command_is_replaced_by_zero() -> None:
    gate = live_gate()
    gate.request_enable(0.0, True)
    gate.on_command(0.0, CMD)
    assert gate.on_command(0.1, VelocityCommand(math.nan, 0.0, 0.0, 0.0)) is False
    decision = gate.update(0.1)
    assert decision.forwarding and decision.command == ZERO_COMMAND


def test_speed_limits() -> None:
    got = clamp_command(VelocityCommand(3.0, 4.0, -2.5, 1.7), CONFIG)
    assert (got.vx, got.vy, got.vz, got.yaw_rate) == pytest.approx((1.2, 1.6, -1.0, 1.0))
    assert clamp_command(CMD, CONFIG) == CMD


def test_geofence_zeroes_only_the_outward_axis() -> None:
    # facing +x (yaw 0), 0.5 m short of x_max: forward would cross within 1 s -> zeroed; left stays
    cmd, cut = apply_geofence(VelocityCommand(1.0, 0.5, 0.0, 0.3), (9.5, 0.0, 1.5), 0.0, FENCE)
    assert cut == ("x+",) and (cmd.vx, cmd.vy, cmd.vz, cmd.yaw_rate) == pytest.approx((0.0, 0.5, 0.0, 0.3))
    # backing away from the face is allowed
    cmd, cut = apply_geofence(VelocityCommand(-1.0, 0.0, 0.0, 0.0), (9.5, 0.0, 1.5), 0.0, FENCE)
    assert cut == () and cmd.vx == -1.0
    # facing +y (yaw pi/2) near y_max: forward is +y -> zeroed; body left is -x and stays
    cmd, cut = apply_geofence(VelocityCommand(1.0, 0.5, 0.0, 0.0), (5.0, 1.5, 1.5), math.pi / 2, FENCE)
    assert cut == ("y+",) and (cmd.vx, cmd.vy) == pytest.approx((0.0, 0.5), abs=1e-12)
    # altitude: climbing at the ceiling and descending at the floor are cut
    assert apply_geofence(VelocityCommand(0.0, 0.0, 0.6, 0.0), (5.0, 0.0, 2.5), 0.0, FENCE)[1] == ("z+",)
    assert apply_geofence(VelocityCommand(0.0, 0.0, -0.6, 0.0), (5.0, 0.0, 1.0), 0.0, FENCE)[1] == ("z-",)
    assert apply_geofence(VelocityCommand(0.0, 0.0, -0.4, 0.0), (5.0, 0.0, 1.0), 0.0, FENCE)[1] == ()


def test_gate_applies_fence_and_reports_faces() -> None:
    gate = live_gate(position=(9.5, 0.0, 1.5))
    gate.request_enable(0.0, True)
    gate.on_command(0.0, VelocityCommand(1.0, 0.0, 0.0, 0.0))
    decision = gate.update(0.1)
    assert decision.fenced == ("x+",) and decision.command == ZERO_COMMAND


@pytest.mark.parametrize(("fence", "needle"), [
    (Geofence(x_min=5.0, x_max=5.0), "geofence x"),
    (Geofence(z_min=3.0, z_max=1.0), "geofence z"),
    (Geofence(horizon_s=-1.0), "horizon"),
])
def test_bad_fence_is_rejected(fence: Geofence, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        SafetyGate(SafetyConfig(geofence=fence))
