"""``dacsac bench bags``: read throughput of a large bag, raw (MB/s) and rebuilt into transitions (/s).

Without ``--bag`` it first writes a synthetic bag of ``--size-gb`` (default 1) with the recorder's own
writer (:class:`~dacsac_trainer.bags.writer.BagWriter`, split at ``--max-file-mb``): lockstep episodes of
``--steps`` steps whose every step has a 64x64 32FC1 depth image, odometry, ``step_info`` and a stamped
``cmd_vel``, and a goal per episode, exactly the messages a recorded ``dacsac collect`` run holds.
It then times two passes: every message read and framed (``iter_raw``), and every episode rebuilt by
:class:`~dacsac_trainer.bags.reader.EpisodeReader` (decode, pairing by stamp and step id, observations).
"""

# ruff: noqa: N806 - message classes keep their ROS names
from __future__ import annotations

import argparse
import json
import math
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from dacsac_trainer.bags.raw import iter_raw
from dacsac_trainer.bags.reader import EpisodeReader
from dacsac_trainer.bags.types import bag_qos, typestore
from dacsac_trainer.bags.writer import COMPRESSIONS, BagWriter

NS = 1_000_000_000


def write_synthetic(
    path: Path,
    size_bytes: int,
    steps: int = 100,
    image: int = 64,
    max_file_mb: float = 256.0,
    compression: str = "none",
    seed: int = 0,
) -> dict[str, Any]:
    """A stack bag of about ``size_bytes`` (``/sim0`` topics), lockstep episodes of ``steps`` steps."""
    store = typestore()
    T = store.types
    rng = np.random.default_rng(seed)
    Time, Header, V3 = (
        T["builtin_interfaces/msg/Time"],
        T["std_msgs/msg/Header"],
        T["geometry_msgs/msg/Vector3"],
    )
    depth_bank = [rng.uniform(0.5, 20.0, (image, image)).astype(np.float32) for _ in range(16)]
    t0 = time.perf_counter()
    written = episodes = 0
    with BagWriter(path, max_file_bytes=int(max_file_mb * 1e6), compression=compression) as w:
        c = {
            name: w.add_connection(
                f"/sim0/{name}",
                kind,
                typestore=store,
                offered_qos_profiles=bag_qos("latched" if name == "goal" else "reliable"),
            )
            for name, kind in (
                ("depth/image", "sensor_msgs/msg/Image"),
                ("odom", "nav_msgs/msg/Odometry"),
                ("step_info", "dacsac_interfaces/msg/StepInfo"),
                ("cmd_vel", "geometry_msgs/msg/TwistStamped"),
                ("goal", "geometry_msgs/msg/PoseStamped"),
            )
        }
        clock = NS
        odom = T["nav_msgs/msg/Odometry"](
            header=Header(stamp=Time(sec=0, nanosec=0), frame_id="odom"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=1.5),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
                covariance=np.zeros(36),
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)
                ),
                covariance=np.zeros(36),
            ),
        )
        while written < size_bytes:
            stamp = Time(sec=clock // NS, nanosec=clock % NS)
            goal = T["geometry_msgs/msg/PoseStamped"](
                header=Header(stamp=stamp, frame_id="odom"),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=55.0, y=0.0, z=1.5),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            w.write(c["goal"], clock, bytes(store.serialize_cdr(goal, "geometry_msgs/msg/PoseStamped")))
            arrived = episodes % 2 == 0
            for k in range(steps + 1):
                stamp = Time(sec=clock // NS, nanosec=clock % NS)
                hdr = Header(stamp=stamp, frame_id="odom")
                odom.header = hdr
                odom.pose.pose.position.x = 0.5 * k
                last = k == steps
                info = T["dacsac_interfaces/msg/StepInfo"](
                    header=hdr,
                    episode_id=episodes,
                    step=k,
                    reward=0.0 if k == 0 else (200.0 if last and arrived else 0.5),
                    terminated=last and arrived,
                    truncated=last and not arrived,
                    outcome=(2 if arrived else 4) if last else 0,
                    distance_to_goal=55.0 - 0.5 * k,
                )
                img = T["sensor_msgs/msg/Image"](
                    header=Header(stamp=stamp, frame_id="camera_optical"),
                    height=image,
                    width=image,
                    encoding="32FC1",
                    is_bigendian=0,
                    step=4 * image,
                    data=np.frombuffer(depth_bank[(episodes + k) % 16].tobytes(), np.uint8),
                )
                msgs = [
                    (c["odom"], store.serialize_cdr(odom, "nav_msgs/msg/Odometry")),
                    (c["step_info"], store.serialize_cdr(info, "dacsac_interfaces/msg/StepInfo")),
                    (c["depth/image"], store.serialize_cdr(img, "sensor_msgs/msg/Image")),
                ]
                if not last:
                    cmd = T["geometry_msgs/msg/TwistStamped"](
                        header=Header(stamp=stamp, frame_id="base_link"),
                        twist=T["geometry_msgs/msg/Twist"](
                            linear=V3(x=1.5, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.1)
                        ),
                    )
                    msgs.append((c["cmd_vel"], store.serialize_cdr(cmd, "geometry_msgs/msg/TwistStamped")))
                for conn, data in msgs:
                    w.write(conn, clock, bytes(data))
                    written += len(data)
                clock += NS // 4
            clock += NS // 4
            episodes += 1
    return {
        "episodes": episodes,
        "transitions": episodes * steps,
        "payload_bytes": written,
        "write_s": round(time.perf_counter() - t0, 2),
    }


def bag_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in Path(path).glob("*.mcap"))


def bench(path: Path) -> dict[str, Any]:
    size = bag_bytes(path)
    t0 = time.perf_counter()
    n = sum(1 for _ in iter_raw(path))
    raw_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    reader = EpisodeReader([path])
    transitions = sum(ep.length for _ns, ep in reader.episodes())
    ep_s = time.perf_counter() - t0
    return {
        "bag": str(path),
        "bag_mb": round(size / 1e6, 1),
        "messages": n,
        "raw_read_s": round(raw_s, 2),
        "raw_mb_per_s": round(size / 1e6 / raw_s, 1),
        "raw_messages_per_s": round(n / raw_s),
        "rebuild_s": round(ep_s, 2),
        "rebuild_mb_per_s": round(size / 1e6 / ep_s, 1),
        "transitions": transitions,
        "transitions_per_s": round(transitions / ep_s),
        "episodes": reader.stats.episodes,
        "problems": reader.report.problem_lines(),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", type=Path, help="bench this bag (default: write a synthetic one)")
    parser.add_argument("--size-gb", type=float, default=1.0, help="size of the synthetic bag (GB)")
    parser.add_argument(
        "--work",
        type=Path,
        default=Path("runs/bench/bag-synthetic"),
        help="where the synthetic bag goes (removed afterwards unless --keep)",
    )
    parser.add_argument("--keep", action="store_true", help="keep the synthetic bag")
    parser.add_argument("--steps", type=int, default=100, help="steps per synthetic episode")
    parser.add_argument("--max-file-mb", type=float, default=256.0, help="split size of the synthetic bag")
    parser.add_argument("--compression", choices=COMPRESSIONS, default="none")
    parser.add_argument("--json", type=Path, help="write the result here")


def main(args: argparse.Namespace) -> int:
    made: dict[str, Any] = {}
    path = args.bag
    if path is None:
        path = args.work
        if path.exists():
            shutil.rmtree(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        made = write_synthetic(
            path,
            int(args.size_gb * 1e9),
            args.steps,
            max_file_mb=args.max_file_mb,
            compression=args.compression,
        )
    try:
        res = {**bench(path), "synthetic": made or None, "compression": args.compression if made else None}
    finally:
        if made and not args.keep:
            shutil.rmtree(path, ignore_errors=True)
    for k in ("bag_mb", "raw_mb_per_s", "raw_messages_per_s", "rebuild_mb_per_s", "transitions_per_s"):
        print(f"{k:>22}: {res[k]}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0 if not math.isnan(res["raw_mb_per_s"]) else 1
