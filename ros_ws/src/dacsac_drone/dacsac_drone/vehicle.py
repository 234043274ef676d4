"""A simulated multirotor that speaks real MAVLink (pymavlink) as PX4 or ArduPilot Copter, ROS-free.

    python -m dacsac_drone.vehicle --autopilot px4 --url udpout:127.0.0.1:14540 --altitude 1.5
    ros2 run dacsac_drone sim_vehicle --autopilot ardupilot     (the same, installed)

It stands in for the flight controller in front of mavlink_bridge (which listens with udpin) and
follows each autopilot's rules for the messages the bridge and a ground station use
(dacsac_drone.autopilots; sources in docs/real_drone.md):

  in   SET_POSITION_TARGET_LOCAL_NED, SET_MODE, COMMAND_LONG (MAV_CMD_DO_SET_MODE,
       MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_NAV_LAND; answered with COMMAND_ACK), HEARTBEAT (recorded)
  out  HEARTBEAT (heartbeat_rate_hz, and at once after a mode or arming change) with base_mode /
       custom_mode / armed flag, ATTITUDE and LOCAL_POSITION_NED at rate_hz (50 Hz), STATUSTEXT

Like an autopilot with several MAVLink instances, it can serve a ground station on a second connection
(`gcs_url`, e.g. udpout:127.0.0.1:14550 toward a GCS listening with udpin) and more on `extra_urls`
(e.g. mission_node's land link): the same telemetry goes out on all, a COMMAND_LONG is answered on the
link it came in on. `cut_link(True)` stands for a broken
companion link (radio or cable): nothing is sent to or read from the bridge's connection until
`cut_link(False)`. `on_step(now)`, if given, is called after each physics step under the lock (a world
that decides collisions uses it); `reset()` puts the vehicle back at a pose, armed, in a mode.

Motion is first-order in local NED (dacsac_drone.vehicle_dynamics). One thread does the I/O and the
physics; every step wakes wait_for(), so a test waits for an event instead of sleeping.
`pilot_mode()` / `pilot_arm()` stand for the pilot's RC switches (no MAVLink).
"""

from __future__ import annotations

import argparse
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil

from dacsac_drone.autopilots import (
    FORCE_DISARM_MAGIC,
    ArduPilotAutopilot,
    ArduPilotConfig,
    Px4Autopilot,
    Px4Config,
    Setpoint,
    SimAutopilot,
)
from dacsac_drone.modes import ARDUPILOT, PX4
from dacsac_drone.vehicle_dynamics import DynamicsConfig, Vector3, VehicleState, step

MAV = mavutil.mavlink


@dataclass(frozen=True)
class VehicleConfig:
    """url: pymavlink connection (udpout:127.0.0.1:PORT reaches a bridge listening with udpin);
    autopilot: "px4" | "ardupilot"; start_position_ned in m (z = -altitude), start_yaw in rad
    (clockwise from North); start_mode: None = POSCTL (PX4) / LOITER (ArduPilot); gcs_url: a second
    pymavlink connection for a ground station (None: none); extra_urls: further connections that
    are served as the ground station's is (a mission node's own link for its land command)."""

    url: str
    autopilot: str = PX4
    system_id: int = 1
    component_id: int = 1
    rate_hz: float = 50.0
    heartbeat_rate_hz: float = 1.0
    start_position_ned: Vector3 = (0.0, 0.0, -1.5)
    start_yaw: float = 0.0
    start_armed: bool = True
    start_mode: str | None = None
    gcs_url: str | None = None
    extra_urls: tuple[str, ...] = ()
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    px4: Px4Config = field(default_factory=Px4Config)
    ardupilot: ArduPilotConfig = field(default_factory=ArduPilotConfig)


@dataclass(frozen=True)
class ReceivedSetpoint:
    """One SET_POSITION_TARGET_LOCAL_NED as it arrived: monotonic time, the message, accepted?"""

    t: float
    msg: Any
    accepted: bool


DEFAULT_START_MODES = {PX4: "POSCTL", ARDUPILOT: "LOITER"}  # a pilot's position-hold modes


def make_autopilot(config: VehicleConfig, state: VehicleState) -> SimAutopilot:
    if config.autopilot == PX4:
        return Px4Autopilot(state, config.start_armed, config.start_mode or "POSCTL", config.px4)
    if config.autopilot == ARDUPILOT:
        return ArduPilotAutopilot(state, config.start_armed, config.start_mode or "LOITER", config.ardupilot)
    raise ValueError(f"autopilot must be {PX4} or {ARDUPILOT}, got {config.autopilot!r}")


class SimulatedVehicle:
    """The vehicle thread; read its attributes under `lock` (wait_for's predicate already is)."""

    def __init__(self, config: VehicleConfig, on_step: Callable[[float], None] | None = None) -> None:
        self.config = config
        self.on_step = on_step
        self.link_cut = False
        self.state = VehicleState(list(config.start_position_ned), [0.0, 0.0, 0.0], config.start_yaw)
        if config.start_position_ned[2] >= 0.0:
            self.state.position[2] = 0.0
        self.autopilot = make_autopilot(config, self.state)
        self.lock = threading.Condition()
        self.setpoints: list[ReceivedSetpoint] = []
        self.acks: list[tuple[int, int]] = []  # (command, MAV_RESULT) sent
        self.statustexts: list[tuple[int, str]] = []  # (severity, text) sent
        self.heartbeats_sent = 0
        self.peer_heartbeats: list[Any] = []  # HEARTBEATs of the companion computer (the bridge)
        self.errors = 0
        self.last_error = ""
        self.conn: Any = mavutil.mavlink_connection(
            config.url, source_system=config.system_id, source_component=config.component_id
        )
        self.gcs_conns: list[Any] = [  # the ground station's link first, then the extra ones
            mavutil.mavlink_connection(url, source_system=config.system_id,
                                       source_component=config.component_id)
            for url in ([config.gcs_url] if config.gcs_url else []) + list(config.extra_urls)
        ]
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="simulated-vehicle", daemon=True)
        self._thread.start()

    # for tests and the pilot ----------------------------------------------------------------------
    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Block until predicate() (evaluated under the lock after each step) holds; AssertionError
        after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        with self.lock:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    raise AssertionError(
                        f"simulated vehicle: timed out after {timeout} s waiting for {what}; "
                        f"mode {self.autopilot.mode}, armed {self.autopilot.armed}, "
                        f"events {self.autopilot.events[-5:]}"
                    )
                self.lock.wait(min(left, 0.1))

    def pilot_mode(self, mode: str) -> int:
        """The pilot's mode switch: MAV_RESULT of the change."""
        with self.lock:
            return self._after_change(lambda: self.autopilot.request_mode(self._now(), mode))

    def pilot_arm(self, arm: bool, force: bool = False) -> int:
        with self.lock:
            return self._after_change(lambda: self.autopilot.request_arm(self._now(), arm, force))

    @property
    def mode(self) -> str:
        return self.autopilot.mode

    @property
    def armed(self) -> bool:
        return self.autopilot.armed

    def cut_link(self, cut: bool) -> None:
        """Break (True) or restore (False) the bridge's connection; the GCS link stays up."""
        with self.lock:
            self.link_cut = cut

    def reset(self, position_ned: Vector3, yaw: float, mode: str | None = None, armed: bool = True) -> None:
        """Put the vehicle at position_ned (m) / yaw (rad, CW from North) at rest, armed or not, in
        `mode` (None: the start mode); what it received so far is forgotten."""
        with self.lock:
            now = self._now()
            self.state.position[:] = list(position_ned)
            self.state.velocity[:] = [0.0, 0.0, 0.0]
            self.state.yaw, self.state.yaw_rate = yaw, 0.0
            start = self.config.start_mode or DEFAULT_START_MODES[self.config.autopilot]
            self._after_change(lambda: self.autopilot.reset(now, armed, mode or start))
            self.setpoints.clear()

    def setpoints_since(self, t: float) -> list[ReceivedSetpoint]:
        with self.lock:
            return [s for s in self.setpoints if s.t >= t]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()
        for conn in self.gcs_conns:
            conn.close()

    # the thread -----------------------------------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic()

    def _run(self) -> None:
        period = 1.0 / self.config.rate_hz
        last = time.monotonic()
        next_heartbeat = last
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                try:
                    self._receive(now)
                    step(self.state, self.autopilot.target, now - last, self.config.dynamics)
                    if self.on_step is not None:
                        self.on_step(now)
                    self._after_change(lambda now=now: self.autopilot.tick(now))
                    if now >= next_heartbeat:
                        self._send_heartbeat()
                        next_heartbeat = now + 1.0 / self.config.heartbeat_rate_hz
                    self._send_telemetry(now)
                    self._send_texts()
                except Exception as exc:  # one bad message or a full socket never ends the vehicle
                    self.errors += 1
                    self.last_error = repr(exc)
                self.lock.notify_all()
            last = now
            self._stop.wait(max(0.0, period - (time.monotonic() - now)))

    def _after_change(self, action: Callable[[], Any]) -> Any:
        """Run action; a changed mode or armed flag goes out in a HEARTBEAT at once."""
        before = (self.autopilot.mode, self.autopilot.armed)
        result = action()
        if (self.autopilot.mode, self.autopilot.armed) != before:
            self._send_heartbeat()
            self.lock.notify_all()
        return result

    def _for_me(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.config.system_id) and target_component in (
            0,
            self.config.component_id,
        )

    def _links(self) -> list[Any]:
        """The connections in use: the bridge's (unless cut), the ground station's and the extra ones."""
        return ([] if self.link_cut else [self.conn]) + self.gcs_conns

    def _receive(self, now: float) -> None:
        if self.link_cut:
            while self.conn.recv_msg() is not None:  # what a broken link carries never arrives
                pass
        for conn in self._links():
            self._receive_on(conn, now)

    def _receive_on(self, conn: Any, now: float) -> None:
        for _ in range(500):
            msg = conn.recv_msg()
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "SET_POSITION_TARGET_LOCAL_NED" and self._for_me(
                msg.target_system, msg.target_component
            ):
                accepted = self._after_change(
                    lambda msg=msg: self.autopilot.on_setpoint(now, Setpoint.from_msg(msg))
                )
                self.setpoints.append(ReceivedSetpoint(now, msg, accepted))
            elif kind == "SET_MODE" and msg.target_system in (0, self.config.system_id):
                mode = self.autopilot.mode_from_request(msg.base_mode, msg.custom_mode, 0)
                self._after_change(lambda mode=mode: self.autopilot.request_mode(now, mode))
            elif kind == "COMMAND_LONG" and self._for_me(msg.target_system, msg.target_component):
                self._command(conn, now, msg)
            elif kind == "HEARTBEAT":
                self.peer_heartbeats.append(msg)

    def _command(self, conn: Any, now: float, msg: Any) -> None:
        if msg.command == MAV.MAV_CMD_DO_SET_MODE:
            mode = self.autopilot.mode_from_request(int(msg.param1), int(msg.param2), int(msg.param3))
            result = self._after_change(lambda: self.autopilot.request_mode(now, mode))
        elif msg.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM:
            arm, force = msg.param1 > 0.5, int(msg.param2) == FORCE_DISARM_MAGIC
            result = self._after_change(lambda: self.autopilot.request_arm(now, arm, force))
        elif msg.command == MAV.MAV_CMD_NAV_LAND:  # land here (both autopilots take it in flight)
            result = self._after_change(lambda: self.autopilot.request_mode(now, self.autopilot.land_mode))
        else:
            result = MAV.MAV_RESULT_UNSUPPORTED
        conn.mav.command_ack_send(msg.command, result)
        self.acks.append((msg.command, result))

    def _send_heartbeat(self) -> None:
        base_mode, custom_mode, status = self.autopilot.heartbeat()
        for conn in self._links():
            conn.mav.heartbeat_send(
                MAV.MAV_TYPE_QUADROTOR, self.autopilot.mav_autopilot, base_mode, custom_mode, status
            )
        self.heartbeats_sent += 1

    def _send_telemetry(self, now: float) -> None:
        ms = int(1000 * (now - self._t0)) & 0xFFFFFFFF
        s = self.state
        for conn in self._links():
            conn.mav.attitude_send(ms, 0.0, 0.0, s.yaw, 0.0, 0.0, s.yaw_rate)
            conn.mav.local_position_ned_send(ms, *s.position, *s.velocity)

    def _send_texts(self) -> None:
        texts = self.autopilot.texts
        while texts:
            severity, text = texts.popleft()
            for conn in self._links():
                conn.mav.statustext_send(severity, text.encode())
            self.statustexts.append((severity, text))


def main(argv: list[str] | None = None) -> int:
    """Run a simulated vehicle until Ctrl-C."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autopilot", choices=(PX4, ARDUPILOT), default=PX4)
    ap.add_argument("--url", default="udpout:127.0.0.1:14540", help="pymavlink URL toward the bridge")
    ap.add_argument("--altitude", type=float, default=1.5, help="start altitude, m (0: on the ground)")
    ap.add_argument("--disarmed", action="store_true", help="start disarmed")
    ap.add_argument("--mode", default=None, help="start mode (default POSCTL / LOITER)")
    ap.add_argument("--offboard-loss-action", choices=("hold", "land"), default="hold", help="PX4 only")
    args = ap.parse_args(argv)
    config = VehicleConfig(
        args.url,
        args.autopilot,
        start_position_ned=(0.0, 0.0, -args.altitude),
        start_armed=not args.disarmed,
        start_mode=args.mode,
        px4=Px4Config(offboard_loss_action=args.offboard_loss_action),
    )
    # Ctrl-C sets a flag instead of raising KeyboardInterrupt wherever the main thread is: the vehicle's
    # thread speaks MAVLink before the constructor returns (a Ctrl-C then gave a traceback and -2), and
    # one raised between taking `vehicle.lock` and entering its block leaves it held (CPython bpo-29988)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda _signum, _frame: stop.set())
    vehicle = SimulatedVehicle(config)
    print(f"simulated {args.autopilot} vehicle on {args.url}: mode {vehicle.mode}, armed {vehicle.armed}",
          flush=True)
    last = None
    try:
        while not stop.wait(0.5):
            with vehicle.lock:
                now = (vehicle.mode, vehicle.armed, tuple(round(p, 1) for p in vehicle.state.position))
            if now != last:
                print(
                    f"mode {now[0]} armed {now[1]} NED {now[2]} alt {-now[2][2]:.1f} m "
                    f"yaw {math.degrees(vehicle.state.yaw):.0f} deg",
                    flush=True,
                )
                last = now
    finally:
        vehicle.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
