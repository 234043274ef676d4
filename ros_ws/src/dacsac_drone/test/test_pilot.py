"""The scripted pilot against the simulated vehicle over real MAVLink on 127.0.0.1 (no ROS): arming,
OFFBOARD only once a companion streams setpoints, GUIDED, takeover; the vehicle's ground-station link,
MAV_CMD_NAV_LAND and a cut companion link. The bridge's enable is the callable the pilot is given;
here it records the calls (the real bridge answers it in tests/test_fly_mavlink.py)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from dacsac_drone.link import TYPE_MASK_VELOCITY_YAW_RATE
from dacsac_drone.pilot import PilotError, ScriptedPilot
from dacsac_drone.vehicle import SimulatedVehicle, VehicleConfig
from pymavlink import mavutil

MAV = mavutil.mavlink


class Companion:
    """The bridge's side of the vehicle: listens (udpin); streams zero setpoints while `streaming`."""

    def __init__(self) -> None:
        self.conn: Any = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1,
                                                    source_component=191)
        self.port = self.conn.port.getsockname()[1]
        self.streaming = threading.Event()
        self.received = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            while self.conn.recv_msg() is not None:
                self.received += 1
            if self.streaming.is_set():
                self.conn.mav.set_position_target_local_ned_send(
                    0, 1, 1, MAV.MAV_FRAME_BODY_NED, TYPE_MASK_VELOCITY_YAW_RATE,
                    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()


class Enable:
    """Stands for the bridge's enable service: refuses the first `refusals` calls."""

    def __init__(self, refusals: int = 0) -> None:
        self.calls: list[bool] = []
        self.refusals = refusals

    def __call__(self, on: bool) -> tuple[bool, str]:
        self.calls.append(on)
        ok = len(self.calls) > self.refusals
        return ok, "enabled" if ok else "refused: vehicle not yet seen in OFFBOARD"


@pytest.fixture
def rig(request: pytest.FixtureRequest) -> Iterator[tuple[SimulatedVehicle, Companion, ScriptedPilot,
                                                            Enable]]:
    autopilot, armed, refusals = request.param
    companion = Companion()
    gcs: Any = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    gcs_port = gcs.port.getsockname()[1]
    gcs.close()  # the pilot opens it again; the vehicle sends there
    vehicle = SimulatedVehicle(VehicleConfig(f"udpout:127.0.0.1:{companion.port}", autopilot,
                                             heartbeat_rate_hz=4.0, start_armed=armed,
                                             gcs_url=f"udpout:127.0.0.1:{gcs_port}"))
    enable = Enable(refusals)
    pilot = ScriptedPilot(f"udpin:127.0.0.1:{gcs_port}", autopilot, enable)
    try:
        yield vehicle, companion, pilot, enable
    finally:
        pilot.close()
        vehicle.close()
        companion.close()


@pytest.mark.parametrize("rig", [("px4", False, 2)], indirect=True)
def test_px4_engage_arms_waits_for_the_stream_then_enables(rig: Any) -> None:
    vehicle, companion, pilot, enable = rig
    with pytest.raises(PilotError, match="OFFBOARD refused"):
        pilot.engage(timeout=1.0)  # no setpoint stream: PX4 refuses OFFBOARD
    assert vehicle.armed and vehicle.mode == "POSCTL" and enable.calls == []
    companion.streaming.set()
    pilot.engage(timeout=10.0)
    assert vehicle.mode == "OFFBOARD" and pilot.status.mode == "OFFBOARD"
    assert enable.calls == [True, True, True]  # refused twice (bridge not caught up), then enabled
    assert pilot.take_over() == MAV.MAV_RESULT_ACCEPTED
    assert vehicle.mode == "POSCTL" and not pilot.status.external_control


@pytest.mark.parametrize("rig", [("ardupilot", True, 0)], indirect=True)
def test_ardupilot_guided_give_back_and_land_over_the_ground_station_link(rig: Any) -> None:
    vehicle, _companion, pilot, enable = rig
    pilot.engage(timeout=5.0)
    assert vehicle.mode == "GUIDED" and enable.calls == [True]
    pilot.take_over()
    assert vehicle.mode == "LOITER"
    pilot.give_back()
    assert vehicle.mode == "GUIDED" and enable.calls == [True, True]
    assert pilot._command(MAV.MAV_CMD_NAV_LAND, (), 5.0) == MAV.MAV_RESULT_ACCEPTED
    pilot.wait_for(lambda: pilot.status.mode == "LAND", 5, "LAND in a heartbeat")


@pytest.mark.parametrize("rig", [("ardupilot", True, 0)], indirect=True)
def test_a_cut_link_silences_the_companion_but_not_the_ground_station(rig: Any) -> None:
    vehicle, companion, pilot, _enable = rig
    vehicle.wait_for(lambda: companion.received > 10, 5, "telemetry at the companion")
    vehicle.cut_link(True)
    time.sleep(0.2)  # what was in flight when the link broke
    before, heartbeats = companion.received, vehicle.heartbeats_sent
    vehicle.wait_for(lambda: vehicle.heartbeats_sent >= heartbeats + 3, 5, "heartbeats to the GCS")
    assert companion.received == before
    assert pilot.set_mode("POSHOLD") == MAV.MAV_RESULT_ACCEPTED  # the GCS link still works
    vehicle.cut_link(False)
    vehicle.wait_for(lambda: companion.received > before + 10, 5, "telemetry back at the companion")
