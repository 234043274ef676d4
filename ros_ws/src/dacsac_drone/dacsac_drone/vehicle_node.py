"""ROS 2 node `vehicle_node`: the simulated MAVLink vehicle (dacsac_drone.vehicle) flying a uav_sim world
in real time, with a RealSense-style depth driver, for the whole real-drone chain without hardware.

What it offers is what a real drone offers:
  MAVLink  the vehicle's own (PX4 or ArduPilot Copter rules) on `mavlink_url` toward mavlink_bridge,
           and on `gcs_url` toward a ground station / scripted pilot (dacsac_drone.pilot), and on
           `mission_url` toward mission_node's land link (its land_url), as a further MAVLink instance
  pub  camera/camera/depth/image_rect_raw  sensor_msgs/Image 16UC1 (mm), best effort, camera_rate Hz
  pub  camera/camera/depth/camera_info     sensor_msgs/CameraInfo, same stamp: K of the rendering camera
                                           (a `camera` preset's native K, e.g. d435 848 x 480 fx = fy =
                                           427; or, with camera '', fx = fy = W / (2 tan(hfov/2)),
                                           cx = W/2, cy = H/2 - 1 for its corner sampling), best effort
(realsense-ros >= 4.54 names; at the root namespace these are /camera/camera/depth/...). Rendering is
uav_sim's analytic camera at the vehicle's pose; the world's placement in local NED is
dacsac_drone.sim_world.WorldPlacement (home = the world start on the floor, world +x at `heading_deg`).
Its velocity and yaw-rate loops lag as uav_sim's drone does (`velocity_lag`, `yaw_rate_lag`; default
sim_world.uav_sim_airframe(), the drone dacsac eval flies; the vehicle's own former 0.25 / 0.15 s cost
the 4 Hz chain Env3 rounds, docs/real_drone.md).

The simulator's own instruments (not a drone's):
  pub  sim/status  std_msgs/String, JSON, status_rate Hz: round, outcome
                   (running / collision / arrived / height_overrun, as CorridorEnv decides) and when it
                   ended (ended_t, monotonic s), mode,
                   armed, world position (m) and yaw (rad), speed (m/s), min_height (m), setpoints this
                   round, the newest setpoint (FRD m/s, rad/s) and its age (s), zero_since
                   (when the newest run of zero-velocity setpoints began, monotonic s), latency from a depth
                   frame's publication to the first MAVLink setpoint received after its cmd_vel (ms;
                   only setpoints that carry motion count: hold setpoints answer no frame),
                   land_commands (MAV_CMD_NAV_LAND accepted so far, on any link)
  sub  cmd_vel     geometry_msgs/TwistStamped: only to time that latency (the stamp names the frame)
  srv  sim/reset   std_srvs/Trigger: the next round: back to CorridorEnv's start pose for seed + round,
                   at rest, armed, in the pilot's hold mode (POSCTL / LOITER)
  srv  sim/cut_link       std_srvs/SetBool: true breaks the bridge's MAVLink link (not the pilot's)
  srv  sim/camera_pause   std_srvs/SetBool: true stops the depth stream (a stalled camera)

A collision or height overrun ends the flight: the vehicle stops dead and the autopilot is switched
to its land mode (AUTO.LAND / LAND), as a crashed drone ends up on the floor; an arrival only marks
the round (the mission layer holds the vehicle). Every callback is guarded: one bad message is
logged and counted, never fatal.
"""

from __future__ import annotations

import json
import math
import time
from collections import OrderedDict, deque
from dataclasses import replace
from typing import Any

import numpy as np
from dacsac_ros.params import ParameterTable, declare_parameters, float_range, int_range
from dacsac_ros.qos import reliable_qos, sensor_qos
from dacsac_ros.spin import run_node
from dacsac_ros.stamps import stamp_to_ns
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from uav_sim.camera import CameraConfig
from uav_sim.cameras import camera_model
from uav_sim.depth import AnalyticDepthCamera
from uav_sim.ros_io import camera_config_info_msg
from uav_sim.task import Outcome
from uav_sim.world import load_world

from dacsac_drone.autopilots import Px4Config
from dacsac_drone.guard import guarded
from dacsac_drone.modes import ARDUPILOT, PX4
from dacsac_drone.sim_world import (
    RoundJudge,
    WorldPlacement,
    depth_to_millimetres,
    start_pose,
    uav_sim_airframe,
)
from dacsac_drone.vehicle import MAV, SimulatedVehicle, VehicleConfig

LAND_ACCEPTED = (MAV.MAV_CMD_NAV_LAND, MAV.MAV_RESULT_ACCEPTED)
FRAMES_KEPT = 256  # published frames remembered for the latency match
SETPOINTS_KEPT_S = 5.0  # received setpoints older than this are dropped from the vehicle's record
AIRFRAME = uav_sim_airframe()  # uav_sim's drone: what dacsac eval flies

PARAMETERS: ParameterTable = {
    "autopilot": (PX4, "px4 | ardupilot: whose MAVLink rules the vehicle follows", {}, True),
    "mavlink_url": ("udpout:127.0.0.1:14540", "pymavlink URL toward the bridge (it listens with udpin)",
                    {}, True),
    "gcs_url": ("udpout:127.0.0.1:14550", "pymavlink URL toward a ground station / pilot ('' = none)",
                {}, True),
    "mission_url": ("", "pymavlink URL toward mission_node's land_url ('' = none)", {}, True),
    "world": ("env1", "uav_sim world name or YAML", {}, True),
    "obstacle_order": ("", "obstacle order (env2), '' = the world's", {}, True),
    "seed": (0, "round r starts at CorridorEnv's start pose for seed + r", int_range(0, 2**31 - 1), True),
    "heading_deg": (0.0, "compass heading of the world's +x axis in local NED (deg, clockwise from North)",
                    float_range(-360.0, 360.0), True),
    "camera_rate": (30.0, "depth frames per second", float_range(1.0, 90.0), True),
    "image_width": (160, "depth image width (px)", int_range(8, 1280), True),
    "image_height": (120, "depth image height (px)", int_range(8, 960), True),
    "hfov_deg": (106.0, "horizontal field of view (deg); vfov follows from the aspect ratio",
                 float_range(10.0, 170.0), True),
    "max_range": (20.0, "far plane (m): no-return pixels read this", float_range(0.5, 65.0), True),
    "camera": ("", "camera preset (d435, d455, azure_wfov, square90) or camera_info YAML, rendered at its "
               "native size (d435: 848 x 480, about 1 ms a frame on a level camera); '' = image_width, "
               "image_height, hfov_deg and max_range", {}, True),
    "camera_frame_id": ("camera_depth_optical_frame", "header.frame_id of image and camera_info", {}, True),
    "velocity_lag": (AIRFRAME.time_constant_s, "first-order lag of the velocity loop (s); default uav_sim's "
                     "drone (speed_tau), the one dacsac eval flies", float_range(0.01, 2.0), True),
    "yaw_rate_lag": (AIRFRAME.yaw_time_constant_s, "first-order lag of the yaw-rate loop (s); default "
                     "uav_sim's drone (yaw_rate_tau)", float_range(0.01, 2.0), True),
    "physics_rate": (50.0, "vehicle steps and telemetry per second", float_range(10.0, 400.0), True),
    "heartbeat_rate": (2.0, "autopilot HEARTBEATs per second", float_range(0.2, 10.0), True),
    "offboard_loss_action": ("hold", "PX4 COM_OBL_RC_ACT: hold (AUTO.LOITER) or land", {}, True),
    "status_rate": (10.0, "sim/status messages per second", float_range(0.5, 100.0), True),
}


def percentiles_ms(values: list[float]) -> dict[str, float | int | None]:
    """count, p50, p99, max of latencies given in seconds, reported in milliseconds."""
    if not values:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    a = np.asarray(values) * 1000.0
    return {"count": len(values), "p50": round(float(np.percentile(a, 50)), 2),
            "p99": round(float(np.percentile(a, 99)), 2), "max": round(float(a.max()), 2)}


class VehicleNode(Node):
    """Vehicle thread + camera timer + status timer; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("vehicle_node", **kwargs)
        p = self.p = declare_parameters(self, PARAMETERS)
        if p["autopilot"] not in (PX4, ARDUPILOT):
            raise ValueError(f"autopilot must be {PX4} or {ARDUPILOT}, got {p['autopilot']!r}")
        self.world = load_world(p["world"], p["obstacle_order"] or None)
        if p["camera"]:
            model = camera_model(p["camera"]).native()
            cam_cfg, self.max_range = model.render_config(), model.max_range
        else:
            cam_cfg = CameraConfig(width=p["image_width"], height=p["image_height"], hfov_deg=p["hfov_deg"],
                                   max_range=p["max_range"])
            self.max_range = p["max_range"]
        self.camera = AnalyticDepthCamera(self.world, cam_cfg)
        st = self.world.start
        self.placement = WorldPlacement(st.x, st.y, math.radians(p["heading_deg"]))
        self.judge = RoundJudge(self.world)
        self.round = 0
        self.errors, self.last_error = 0, ""
        self.frames = 0
        self.camera_paused = False
        self._published: OrderedDict[int, float] = OrderedDict()  # frame stamp ns -> monotonic publish
        self._pending: deque[tuple[float, float]] = deque(maxlen=1024)  # (publish, cmd arrival)
        self._latencies: list[float] = []
        pos, yaw = self._start_of_round()
        config = VehicleConfig(
            p["mavlink_url"], p["autopilot"], rate_hz=p["physics_rate"],
            heartbeat_rate_hz=p["heartbeat_rate"],
            start_position_ned=pos, start_yaw=yaw, gcs_url=p["gcs_url"] or None,
            extra_urls=(p["mission_url"],) if p["mission_url"] else (),
            dynamics=replace(AIRFRAME, time_constant_s=p["velocity_lag"],
                             yaw_time_constant_s=p["yaw_rate_lag"]),
            px4=Px4Config(offboard_loss_action=p["offboard_loss_action"]))
        self.vehicle = SimulatedVehicle(config, on_step=self._on_step)

        sensor = sensor_qos(5)
        self.image_pub = self.create_publisher(Image, "camera/camera/depth/image_rect_raw", sensor)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera/depth/camera_info", sensor)
        self.status_pub = self.create_publisher(String, "sim/status", reliable_qos(10))
        self.create_subscription(TwistStamped, "cmd_vel", self._on_cmd_vel, reliable_qos(10))
        self.create_service(Trigger, "sim/reset", self._on_reset)
        self.create_service(SetBool, "sim/cut_link", self._on_cut_link)
        self.create_service(SetBool, "sim/camera_pause", self._on_camera_pause)
        self.create_timer(1.0 / p["camera_rate"], self._publish_depth)
        self.create_timer(1.0 / p["status_rate"], self._publish_status)
        self.get_logger().info(
            f"{p['autopilot']} vehicle in {p['world']} (heading {p['heading_deg']:g} deg, velocity / "
            f"yaw-rate lag {p['velocity_lag']:g} / {p['yaw_rate_lag']:g} s) on "
            f"{p['mavlink_url']}, pilot link {p['gcs_url'] or 'none'}; depth {cam_cfg.width}x"
            f"{cam_cfg.height} {cam_cfg.hfov_deg:g} deg at {p['camera_rate']:g} Hz")

    # rounds ---------------------------------------------------------------------------------------
    def _start_of_round(self) -> tuple[tuple[float, float, float], float]:
        """CorridorEnv's start pose for seed + round, in local NED."""
        pos, yaw = start_pose(self.world, self.p["seed"] + self.round)
        return self.placement.world_to_ned(pos), self.placement.yaw_world_to_ned(yaw)

    def _on_step(self, now: float) -> None:
        """In the vehicle thread, under its lock, after every physics step: judge the round."""
        was = self.judge.outcome
        outcome = self.judge.check(self.placement.ned_to_world(self.vehicle.state.position_tuple()), now)
        if was is Outcome.RUNNING and outcome in (Outcome.COLLISION, Outcome.HEIGHT_OVERRUN):
            self.vehicle.state.velocity[:] = [0.0, 0.0, 0.0]  # it hit something: it stops dead
            self.vehicle.pilot_mode(self.vehicle.autopilot.land_mode)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            self.round += 1
            pos, yaw = self._start_of_round()
            with self.vehicle.lock:
                self.vehicle.reset(pos, yaw)
                self.judge.reset()
            self._pending.clear()
            self._latencies = []
            response.success, response.message = True, f"round {self.round}"
        except Exception as exc:  # a service must answer
            response.success, response.message = False, f"reset failed: {exc!r}"
        self.get_logger().info(f"sim/reset: {response.message}")
        return response

    def _on_cut_link(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.vehicle.cut_link(bool(request.data))
        response.success, response.message = True, "link cut" if request.data else "link restored"
        self.get_logger().warning(f"sim/cut_link: {response.message}")
        return response

    def _on_camera_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.camera_paused = bool(request.data)
        response.success, response.message = True, "camera paused" if request.data else "camera running"
        self.get_logger().warning(f"sim/camera_pause: {response.message}")
        return response

    # the camera -----------------------------------------------------------------------------------
    @guarded("depth")
    def _publish_depth(self) -> None:
        if self.camera_paused:
            return
        with self.vehicle.lock:
            ned, yaw_ned = self.vehicle.state.position_tuple(), self.vehicle.state.yaw
        pos = self.placement.ned_to_world(ned)
        depth = self.camera.render(pos, self.placement.yaw_ned_to_world(yaw_ned))
        mm = depth_to_millimetres(depth, self.max_range)
        stamp = self.get_clock().now().to_msg()
        img = Image()
        img.header.stamp, img.header.frame_id = stamp, self.p["camera_frame_id"]
        img.height, img.width = mm.shape
        img.encoding, img.is_bigendian, img.step = "16UC1", 0, 2 * mm.shape[1]
        img.data = mm.tobytes()
        cam = self.camera.config
        info = camera_config_info_msg(cam, stamp, self.p["camera_frame_id"])
        published = time.monotonic()
        self.image_pub.publish(img)
        self.info_pub.publish(info)
        self.frames += 1
        self._published[stamp_to_ns(stamp)] = published
        while len(self._published) > FRAMES_KEPT:
            self._published.popitem(last=False)

    # latency and status ---------------------------------------------------------------------------
    @guarded("cmd_vel")
    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        published = self._published.pop(stamp_to_ns(msg.header.stamp), None)
        if published is not None:  # the first answer to a frame of ours
            self._pending.append((published, time.monotonic()))

    def _match_latencies(self) -> None:
        """Each answered frame: the first setpoint the vehicle received after the answer arrived,
        counted only when that setpoint carries motion (the bridge forwarding, not holding)."""
        if not self._pending:
            return
        since = self.vehicle.setpoints_since(self._pending[0][1])
        received = [s.t for s in since]
        moving = [any(v != 0.0 for v in (s.msg.vx, s.msg.vy, s.msg.vz, s.msg.yaw_rate)) for s in since]
        i = 0
        while self._pending and i < len(received):
            published, answered = self._pending[0]
            while i < len(received) and received[i] <= answered:
                i += 1
            if i == len(received):
                break
            if moving[i]:
                self._latencies.append(received[i] - published)
            self._pending.popleft()

    @guarded("status")
    def _publish_status(self) -> None:
        self._match_latencies()
        v = self.vehicle
        now = time.monotonic()
        with v.lock:
            cutoff = now - SETPOINTS_KEPT_S
            while v.setpoints and v.setpoints[0].t < cutoff and len(v.setpoints) > 1:
                v.setpoints.pop(0)
            ned, vel, yaw = v.state.position_tuple(), list(v.state.velocity), v.state.yaw
            last = v.setpoints[-1] if v.setpoints else None
            zero_since = None  # receipt time of the first of the newest run of zero setpoints
            for sp in reversed(v.setpoints):
                if any(c != 0.0 for c in (sp.msg.vx, sp.msg.vy, sp.msg.vz, sp.msg.yaw_rate)):
                    break
                zero_since = sp.t
            mode, armed = v.autopilot.mode, v.autopilot.armed
            lands = sum(ack == LAND_ACCEPTED for ack in v.acks)
            outcome, min_h, ended = self.judge.outcome, self.judge.min_height, self.judge.end_time
        pos = self.placement.ned_to_world(ned)
        status = {
            "round": self.round, "outcome": outcome.value, "mode": mode, "armed": armed,
            "position": [round(c, 4) for c in pos],
            "yaw": round(self.placement.yaw_ned_to_world(yaw), 4),
            "speed": round(math.sqrt(sum(c * c for c in vel)), 4),
            "min_height": None if math.isinf(min_h) else round(min_h, 4),
            "ended_t": ended,
            "last_setpoint": None if last is None else [
                round(last.msg.vx, 4), round(last.msg.vy, 4), round(last.msg.vz, 4),
                round(last.msg.yaw_rate, 4)],
            "last_setpoint_age_s": None if last is None else round(now - last.t, 3),
            "zero_since": None if zero_since is None else round(zero_since, 4),
            "latency_ms": percentiles_ms(self._latencies),
            "frames": self.frames, "link_cut": v.link_cut, "camera_paused": self.camera_paused,
            "land_commands": lands, "errors": self.errors + v.errors, "t": round(now, 3),
        }
        self.status_pub.publish(String(data=json.dumps(status)))


def main(args: list[str] | None = None) -> int:
    """`ros2 run dacsac_drone vehicle_node`: 0 after Ctrl-C / SIGTERM, 2 on a bad parameter."""
    return run_node(VehicleNode, "vehicle_node", args, close=lambda node: node.vehicle.close())


if __name__ == "__main__":
    raise SystemExit(main())
