"""A scripted pilot, ROS-free: talks MAVLink to the autopilot like a ground station (pymavlink) and
asks the bridge for `enable` through a callable the caller gives (a ROS service client in
fly-mavlink), so one flight is scripted the way a pilot flies it on a real drone:

  engage()     arm (if not armed), switch to the mode that takes external setpoints (PX4 OFFBOARD,
               only accepted once the bridge's setpoint stream exists, so the switch is retried while
               PX4 answers TEMPORARILY_REJECTED; ArduPilot GUIDED), then call the bridge's enable
               (retried until the bridge has seen the new mode in a HEARTBEAT).
  take_over()  switch to the pilot's position-hold mode (PX4 POSCTL, ArduPilot LOITER): the bridge
               drops to hold at the mode change and forwards nothing until a new enable.
  give_back()  engage() again.

Mode requests are MAV_CMD_DO_SET_MODE (COMMAND_LONG; param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
param2 / param3 = PX4 main / sub mode or the ArduPilot Copter mode number), arming is
MAV_CMD_COMPONENT_ARM_DISARM; each waits for its COMMAND_ACK and then for the HEARTBEAT that shows
the change. Times are seconds (monotonic clock).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil

from dacsac_drone.guard import wait_until
from dacsac_drone.modes import (
    ARDUPILOT,
    ARDUPILOT_EXTERNAL_MODE,
    ARDUPILOT_MODES,
    PX4,
    PX4_EXTERNAL_MODE,
    PX4_MODES,
    VehicleStatus,
    status_from_heartbeat,
)

MAV = mavutil.mavlink
PILOT_HOLD_MODES = {PX4: "POSCTL", ARDUPILOT: "LOITER"}
EXTERNAL_MODES = {PX4: PX4_EXTERNAL_MODE, ARDUPILOT: ARDUPILOT_EXTERNAL_MODE}
EnableCall = Callable[[bool], tuple[bool, str]]


class PilotError(RuntimeError):
    """The autopilot or the bridge did not do what the pilot asked in time."""


class ScriptedPilot:
    """One GCS connection to the autopilot (target_system / target_component) with a reader thread."""

    def __init__(self, url: str, autopilot: str, enable: EnableCall, target_system: int = 1,
                 target_component: int = 1, source_system: int = 255, source_component: int = 190) -> None:
        if autopilot not in (PX4, ARDUPILOT):
            raise ValueError(f"autopilot must be {PX4} or {ARDUPILOT}, got {autopilot!r}")
        self.autopilot = autopilot
        self.enable_call = enable
        self.target = (target_system, target_component)
        self.conn: Any = mavutil.mavlink_connection(url, source_system=source_system,
                                                    source_component=source_component)
        self.lock = threading.Condition()
        self.status: VehicleStatus | None = None
        self.acks: list[tuple[float, int, int]] = []  # (time, command, result)
        self.texts: list[str] = []
        self.log: list[tuple[float, str]] = []  # what the pilot did, for reports
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="scripted-pilot", daemon=True)
        self._thread.start()

    # the reader -----------------------------------------------------------------------------------
    def _read(self) -> None:
        next_heartbeat = 0.0
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                if now >= next_heartbeat:
                    self.conn.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 MAV.MAV_STATE_ACTIVE)
                    next_heartbeat = now + 1.0
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
                if msg is None or msg.get_srcSystem() != self.target[0]:
                    continue
                self._handle(msg)
            except Exception as exc:  # one bad datagram never ends the pilot
                self.log.append((time.monotonic(), f"read error {exc!r}"))

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        with self.lock:
            if kind == "HEARTBEAT" and msg.autopilot != MAV.MAV_AUTOPILOT_INVALID:
                self.status = status_from_heartbeat(msg.autopilot, msg.base_mode, msg.custom_mode)
            elif kind == "COMMAND_ACK":
                self.acks.append((time.monotonic(), msg.command, msg.result))
            elif kind == "STATUSTEXT":
                self.texts.append(str(msg.text))
            self.lock.notify_all()

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        wait_until(self.lock, predicate, timeout, lambda: PilotError(
            f"pilot: timed out after {timeout} s waiting for {what}; vehicle {self.status}"))

    # commands -------------------------------------------------------------------------------------
    def _command(self, command: int, params: tuple[float, ...], timeout: float) -> int:
        """Send a COMMAND_LONG and return its ACK's MAV_RESULT."""
        sent = time.monotonic()
        p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
        self.conn.mav.command_long_send(*self.target, command, 0, *p)
        found: list[int] = []

        def acked() -> bool:
            found[:] = [r for t, c, r in self.acks if c == command and t >= sent]
            return bool(found)

        self.wait_for(acked, timeout, f"COMMAND_ACK of command {command}")
        return found[0]

    def mode_params(self, mode: str) -> tuple[float, float, float]:
        if self.autopilot == PX4:
            main, sub = PX4_MODES[mode]
            return float(MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
        return float(MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(ARDUPILOT_MODES[mode]), 0.0

    def set_mode(self, mode: str, timeout: float = 5.0) -> int:
        """Ask for `mode`; on ACCEPTED wait for the HEARTBEAT showing it. Returns the MAV_RESULT."""
        result = self._command(MAV.MAV_CMD_DO_SET_MODE, self.mode_params(mode), timeout)
        self.log.append((time.monotonic(), f"mode {mode}: result {result}"))
        if result == MAV.MAV_RESULT_ACCEPTED:
            self.wait_for(lambda: self.status is not None and self.status.mode == mode, timeout,
                          f"HEARTBEAT in {mode}")
        return result

    def arm(self, timeout: float = 5.0) -> None:
        if self.status is not None and self.status.armed:
            return
        result = self._command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), timeout)
        if result != MAV.MAV_RESULT_ACCEPTED:
            raise PilotError(f"arming refused (MAV_RESULT {result})")
        self.wait_for(lambda: self.status is not None and self.status.armed, timeout, "armed HEARTBEAT")

    def engage(self, timeout: float = 10.0) -> None:
        """Arm, switch to OFFBOARD / GUIDED (retrying while refused), then enable the bridge."""
        deadline = time.monotonic() + timeout
        self.wait_for(lambda: self.status is not None, timeout, "an autopilot HEARTBEAT")
        self.arm()
        mode = EXTERNAL_MODES[self.autopilot]
        while True:
            result = self.set_mode(mode, max(0.5, deadline - time.monotonic()))
            if result == MAV.MAV_RESULT_ACCEPTED:
                break
            if time.monotonic() > deadline:
                raise PilotError(f"{mode} refused (MAV_RESULT {result}): {self.texts[-1:]}")
            time.sleep(0.2)  # PX4: the setpoint stream must exist first
        while True:
            ok, text = self.enable_call(True)
            self.log.append((time.monotonic(), f"enable: {ok} {text}"))
            if ok:
                return
            if time.monotonic() > deadline:
                raise PilotError(f"the bridge refused enable: {text}")
            time.sleep(0.1)  # the bridge sees the new mode with the next HEARTBEAT

    def take_over(self, timeout: float = 5.0) -> int:
        """The pilot's position-hold mode: the bridge drops to hold."""
        return self.set_mode(PILOT_HOLD_MODES[self.autopilot], timeout)

    def give_back(self, timeout: float = 10.0) -> None:
        self.engage(timeout)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()
