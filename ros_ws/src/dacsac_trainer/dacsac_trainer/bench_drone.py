"""Benchmark the flight profile against a RealSense-style camera driver: answers, latency, stream loss.

Starts ``policy_node`` as its own process with ``dacsac_bringup/config/drone.yaml`` (realtime,
deterministic, best-effort sensor QoS, depth and odometry timeouts) and a checkpoint, and plays the
driver and the flight controller in this process:

  depth/image        sensor_msgs/Image 16UC1 (mm) 640 x 480 at ``--rate`` Hz (30), best effort
                     (``qos_profile_sensor_data``, REP 2003), rendered from Env1 by uav_sim's analytic
                     camera with sensor noise and clustered holes
  depth/camera_info  sensor_msgs/CameraInfo with every frame (a 110 deg camera: the node crops it)
  odom               nav_msgs/Odometry with every frame, best effort
  goal               geometry_msgs/PoseStamped, latched

Both sides use the Fast DDS profile ``--dds-profile`` (default: dacsac_bringup's
``fastdds_large_images.xml``; ``''`` for the Fast DDS defaults); ``--qos reliable`` makes the driver
and the node reliable; ``--size`` changes the image. Measured: the share of frames answered by a
cmd_vel with the frame's stamp, the latency from publish to the answer's arrival (p50 / p99 / max,
ms), then how long after the depth stream stops, and after the odometry stream stops, the first
zero-velocity command arrives. Prints one JSON object;
``--json PATH`` writes it too.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from dacsac_ros.domains import StackDomain, add_domain_argument, child_domain_environment, enter_domain
from dacsac_ros.stamps import stamp_to_ns

from dacsac_trainer.json_out import emit_json

REPO_ROOT = Path(__file__).resolve().parents[4]
DRONE_YAML = REPO_ROOT / "ros_ws" / "src" / "dacsac_bringup" / "config" / "drone.yaml"
DDS_PROFILE = REPO_ROOT / "ros_ws" / "src" / "dacsac_bringup" / "config" / "fastdds_large_images.xml"
DEFAULT_CHECKPOINT = REPO_ROOT / "models" / "dacsac_env12_actor.safetensors"
NS = 1_000_000_000
HFOV_DEG = 110.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, help="actor or checkpoint")
    parser.add_argument("--params-file", type=Path, default=DRONE_YAML, help="policy_node parameters")
    parser.add_argument("--rate", type=float, default=30.0, help="camera frame rate, Hz (default 30)")
    parser.add_argument("--seconds", type=float, default=10.0, help="measured streaming time (default 10)")
    parser.add_argument("--size", default="640x480", help="image WIDTHxHEIGHT (default 640x480)")
    parser.add_argument("--qos", choices=("best_effort", "reliable"), default="best_effort",
                        help="driver publishers' reliability (reliable also sets the node's sensor_qos)")
    parser.add_argument("--dds-profile", default=str(DDS_PROFILE),
                        help="Fast DDS XML profile for both sides (default: the shipped large-image profile; "
                             "'' = Fast DDS defaults)")
    parser.add_argument("--json", type=Path, help="also write the JSON report here")
    add_domain_argument(parser)


def render_frames(n: int, width: int, height: int, seed: int = 0) -> list[bytes]:
    """``n`` 16UC1 frames of Env1 seen from the start, with 2 % noise, 3 % salt, 5 % holes."""
    from uav_sim.depth import AnalyticDepthCamera, CameraConfig, DepthNoise
    from uav_sim.world import load_world

    camera = AnalyticDepthCamera(load_world("env1"), CameraConfig(width=width, height=height,
                                                                   hfov_deg=HFOV_DEG, max_range=20.0))
    noise = DepthNoise(std_rel=0.02, dropout=0.03, holes=0.05)
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        depth = camera.render((1.0 + 0.02 * i, 0.0, 1.5), 0.0)
        depth = noise.apply(np.asarray(depth, dtype=np.float32), rng, 20.0)
        mm = np.clip(np.rint(depth * 1000.0), 0, 65535).astype("<u2")
        frames.append(mm.tobytes())
    return frames


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def run(args: argparse.Namespace, domain: StackDomain) -> dict[str, Any]:
    """The benchmark, the policy node and this driver on ``domain`` (dacsac_ros.domains)."""
    import rclpy
    from dacsac_ros.qos import latched_qos, reliable_qos, sensor_qos
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import CameraInfo, Image

    width, height = (int(v) for v in args.size.lower().split("x"))
    frames = render_frames(8, width, height)
    if args.dds_profile:  # read when a participant is created: set before ours and the node's exist
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(Path(args.dds_profile).resolve())
    else:
        os.environ.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    namespace = f"/bench_drone_{os.getpid()}"
    # after the profile: the policy node reads it from its environment too
    env = {**child_domain_environment(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")}
    log = tempfile.NamedTemporaryFile("w+", prefix="bench_drone_", suffix=".log", delete=False)  # noqa: SIM115
    node_cmd = [sys.executable, "-m", "dacsac_policy.policy_node", "--ros-args", "--params-file",
                str(args.params_file), "-p", f"checkpoint:={args.checkpoint}", "-r", f"__ns:={namespace}"]
    if args.qos == "reliable":
        node_cmd += ["-p", "sensor_qos:=reliable"]
    proc = subprocess.Popen(node_cmd, env=env, stdout=log, stderr=subprocess.STDOUT)

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain.domain_id)
    node = rclpy.create_node("bench_drone_driver", namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    latched = latched_qos()
    sensor = sensor_qos(5, args.qos)  # best effort: what SensorDataQoS is
    depth_pub = node.create_publisher(Image, "depth/image", sensor)
    info_pub = node.create_publisher(CameraInfo, "depth/camera_info", sensor)
    odom_pub = node.create_publisher(Odometry, "odom", sensor)
    goal_pub = node.create_publisher(PoseStamped, "goal", latched)
    sent: dict[int, float] = {}
    answers: list[tuple[float, int, float, float]] = []  # receive time, stamp, v, w

    def on_cmd(msg: TwistStamped) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        answers.append((time.monotonic(), stamp, msg.twist.linear.x, msg.twist.angular.z))

    node.create_subscription(TwistStamped, "cmd_vel", on_cmd, reliable_qos(100))
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x, goal.pose.position.z, goal.pose.orientation.w = 54.0, 1.5, 1.0
    goal_pub.publish(goal)

    info = CameraInfo()
    info.width, info.height = width, height
    f = 0.5 * width / math.tan(math.radians(HFOV_DEG) / 2.0)
    info.k = [f, 0.0, width / 2.0, 0.0, f, height / 2.0, 0.0, 0.0, 1.0]
    info.header.frame_id = "camera_optical"
    image = Image()
    image.header.frame_id = "camera_optical"
    image.height, image.width, image.encoding, image.step = height, width, "16UC1", 2 * width
    odom = Odometry()
    odom.header.frame_id, odom.child_frame_id = "odom", "base_link"
    odom.pose.pose.position.x, odom.pose.pose.position.z, odom.pose.pose.orientation.w = 1.0, 1.5, 1.0
    period = 1.0 / args.rate
    count = 0

    def publish(depth: bool = True, odometry: bool = True) -> None:
        nonlocal count
        now_ns = time.time_ns()
        stamp = divmod(now_ns, NS)
        if odometry:
            odom.header.stamp.sec, odom.header.stamp.nanosec = stamp
            odom_pub.publish(odom)
        if depth:
            info.header.stamp.sec, info.header.stamp.nanosec = stamp
            info_pub.publish(info)
            image.header.stamp.sec, image.header.stamp.nanosec = stamp
            image.data = frames[count % len(frames)]
            sent[now_ns] = time.monotonic()
            depth_pub.publish(image)
        count += 1

    def stream(seconds: float, until: Callable[[], bool] | None = None, **what: bool) -> None:
        """Publish at the camera rate for ``seconds``, or until ``until()`` holds."""
        t_next = time.monotonic()
        end = t_next + seconds
        while time.monotonic() < end and not (until is not None and until()):
            publish(**what)
            t_next += period
            while time.monotonic() < t_next:
                executor.spin_once(timeout_sec=max(0.0, t_next - time.monotonic()))

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.005)

    report: dict[str, Any] = {}
    try:
        t0 = time.monotonic()
        while not any(v != 0.0 for _, _, v, _ in answers):  # discovery, checkpoint load, camera_info
            if proc.poll() is not None or time.monotonic() - t0 > 60:
                log.seek(0)
                raise RuntimeError("policy_node never flew the stream:\n" + log.read()[-3000:])
            stream(0.5)
        report["startup_s"] = round(time.monotonic() - t0, 2)
        spin(0.3)
        sent.clear()
        answers.clear()
        stream(args.seconds)
        spin(0.3)
        by_stamp = {s: r for r, s, _, _ in answers}
        lat = [1e3 * (by_stamp[s] - t) for s, t in sent.items() if s in by_stamp]
        nonzero = sum(1 for _, s, v, w in answers if s in sent and (v != 0.0 or w != 0.0))
        report.update({
            "frames_published": len(sent),
            "frames_answered": len(lat),
            "answered_fraction": round(len(lat) / max(len(sent), 1), 4),
            "nonzero_answers": nonzero,
            "latency_ms_p50": round(_percentile(lat, 50), 2),
            "latency_ms_p99": round(_percentile(lat, 99), 2),
            "latency_ms_max": round(max(lat), 2) if lat else math.nan,
        })
        for name, what in (("depth", {"depth": False}), ("odom", {"odometry": False})):
            stream(1.0)
            stop = time.monotonic()
            n = len(answers)

            def first_zero(n: int = n, stop: float = stop) -> float | None:
                return next((r for r, _, v, w in answers[n:] if r > stop and v == 0.0 and w == 0.0), None)

            stream(1.5, until=lambda: first_zero() is not None, **what)  # at most 1.5 s without the stream
            zero = first_zero()
            report[f"zero_after_{name}_stop_s"] = round(zero - stop, 3) if zero is not None else None
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
        os.unlink(log.name)
    report.update({
        "image": f"16UC1 {width}x{height}, {HFOV_DEG:.0f} deg, {args.qos.replace('_', ' ')}",
        "rate_hz": args.rate,
        "checkpoint": str(args.checkpoint),
        "params_file": str(args.params_file),
        "dds_profile": args.dds_profile or "Fast DDS defaults",
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "load_avg_1m": round(os.getloadavg()[0], 2)},
    })
    return report


def main(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        domain = enter_domain(stack, "bench drone", args.domain_id)
        if domain is None:
            return 2
        report = {**run(args, domain), "ros_domain": domain.describe()}
    emit_json(report, args.json)
    return 0
