"""Bag files without ROS processes: splits, compression, truncated / corrupt / empty files, a missing topic,
unknown types, stamps that go backwards, and drone-mode rewards against uav_sim.task by hand."""

# ruff: noqa: N806 - message classes keep their ROS names
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from dacsac_trainer.bags.drone import DroneRules
from dacsac_trainer.bags.raw import BagError, BagReport, iter_raw
from dacsac_trainer.bags.reader import EpisodeReader
from dacsac_trainer.bags.tools import bag_summary, reindex
from dacsac_trainer.bags.types import bag_qos, typestore
from dacsac_trainer.bags.writer import BagWriter

NS = 1_000_000_000


def _msgs():
    store = typestore()
    return store, store.types


def image(stamp: int, depth: float, size: int = 8) -> bytes:
    store, T = _msgs()
    header = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=stamp // NS, nanosec=stamp % NS), frame_id="camera_optical"
    )
    data = np.full((size, size), depth, np.float32).tobytes()
    msg = T["sensor_msgs/msg/Image"](
        header=header,
        height=size,
        width=size,
        encoding="32FC1",
        is_bigendian=0,
        step=4 * size,
        data=np.frombuffer(data, np.uint8),
    )
    return bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image"))


def odom(stamp: int, x: float, y: float, z: float, yaw: float) -> bytes:
    store, T = _msgs()
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    P, Q, V = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    pose = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](
            position=P(x=x, y=y, z=z), orientation=Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        ),
        covariance=np.zeros(36),
    )
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)),
        covariance=np.zeros(36),
    )
    msg = T["nav_msgs/msg/Odometry"](
        header=Header(stamp=Time(sec=stamp // NS, nanosec=stamp % NS), frame_id="odom"),
        child_frame_id="base_link",
        pose=pose,
        twist=twist,
    )
    return bytes(store.serialize_cdr(msg, "nav_msgs/msg/Odometry"))


def cmd(stamp: int, v: float, w: float) -> bytes:
    store, T = _msgs()
    V = T["geometry_msgs/msg/Vector3"]
    msg = T["geometry_msgs/msg/TwistStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=stamp // NS, nanosec=stamp % NS), frame_id="base_link"
        ),
        twist=T["geometry_msgs/msg/Twist"](linear=V(x=v, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=w)),
    )
    return bytes(store.serialize_cdr(msg, "geometry_msgs/msg/TwistStamped"))


def drone_bag(path: Path, flights: list[list[tuple[float, float, float]]], gap_s: float = 5.0, **kw) -> list:
    """A real-drone-style bag: depth, odometry and commands only, 10 Hz, flights separated by a pause."""
    store = typestore()
    frames = []
    with BagWriter(path, **kw) as w:
        c_img = w.add_connection("/d/depth/image", "sensor_msgs/msg/Image", typestore=store)
        c_odom = w.add_connection("/d/odom", "nav_msgs/msg/Odometry", typestore=store)
        c_cmd = w.add_connection("/d/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=store)
        t = 100 * NS
        for flight in flights:
            for k, (x, y, depth) in enumerate(flight):
                w.write(c_odom, t, odom(t, x, y, 1.5, 0.0))
                w.write(c_img, t, image(t, depth))
                w.write(c_cmd, t + 1000, cmd(t, 1.0, 0.1 * (k % 3)))
                frames.append((t, x, y, depth))
                t += NS // 10
            t += int(gap_s * NS)
    return frames


def test_splits_compression_and_an_independent_reader(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "split"
    flight = [(0.2 * k, 0.0, 5.0) for k in range(300)]
    drone_bag(bag, [flight], max_file_bytes=60_000, compression="zstd")
    files = sorted(bag.glob("*.mcap"))
    assert len(files) >= 3
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f"split_{i}.mcap" for i in range(len(files))]
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"] == 900
    indep: Counter = Counter()
    for f in files:
        with f.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            assert reader.get_summary().chunk_indexes[0].compression == "zstd"
            for _s, ch, _m, _msg in reader.iter_decoded_messages():
                indep[ch.topic] += 1
    assert (
        indep
        == Counter(m.topic for m in iter_raw(bag))
        == Counter({"/d/depth/image": 300, "/d/odom": 300, "/d/cmd_vel": 300})
    )


def test_truncated_corrupt_and_empty_files_name_the_file(tmp_path: Path) -> None:
    bag = tmp_path / "cut"
    drone_bag(bag, [[(0.2 * k, 0.0, 5.0) for k in range(400)]], chunk_interval_s=0.0)
    f = bag / "cut_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    report = BagReport()
    n = sum(1 for _ in iter_raw(bag, report))
    assert 0 < n < 1200
    assert any(str(f) in line and "truncated" in line for line in report.problem_lines())
    # reindex keeps what was readable
    res = reindex(bag)
    assert res["messages"] == n and (bag / "metadata.yaml").exists()
    # garbage and empty files
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"this is not an mcap file at all" * 10)
    (junk / "junk_1.mcap").write_bytes(b"")
    report = BagReport()
    assert list(iter_raw(junk, report)) == []
    lines = report.problem_lines()
    assert any("junk_0.mcap" in line for line in lines) and any(
        "junk_1.mcap: empty file" in line for line in lines
    )
    with pytest.raises(BagError, match="does not exist"):
        list(iter_raw(tmp_path / "nothing"))
    empty = tmp_path / "emptydir"
    empty.mkdir()
    with pytest.raises(BagError, match=r"no \.mcap file"):
        list(iter_raw(empty))


def test_missing_topic_unknown_type_and_backward_stamps(tmp_path: Path) -> None:
    store = typestore()
    bag = tmp_path / "odd"
    with BagWriter(bag) as w:
        c = w.add_connection(
            "/s/odom", "nav_msgs/msg/Odometry", typestore=store, offered_qos_profiles=bag_qos("x")
        )
        w.write(c, 1, odom(5 * NS, 0, 0, 1.5, 0))
        w.write(c, 2, odom(4 * NS, 0, 0, 1.5, 0))
        odd = w.add_connection(
            "/s/thing", "my_pkg/msg/Thing", msgdef="int32 a\n", rihs01="RIHS01_" + "0" * 64
        )
        w.write(odd, 3, b"\x00\x01\x00\x00\x07\x00\x00\x00")
        bad = w.add_connection(
            "/s/broken", "my_pkg/msg/Broken", msgdef="not ! a definition", rihs01="RIHS01_" + "1" * 64
        )
        w.write(bad, 4, b"\x00\x01\x00\x00")
    s = bag_summary([bag], DroneRules(goal=(10.0, 0.0, 1.5)))
    assert s["topics"]["/s/odom"]["count"] == 2 and s["topics"]["/s/thing"]["count"] == 1
    assert s["topics"]["/s/broken"]["count"] == 1
    assert any("no depth/image topic" in p and str(bag) in p for p in s["problems"])
    assert any("odd_0.mcap, topic /s/broken: unknown type: my_pkg/msg/Broken" in p for p in s["problems"])
    from dacsac_trainer.bags.raw import decode

    thing = next(m for m in iter_raw(bag) if m.topic == "/s/thing")
    assert decode(thing).a == 7  # a type the store lacked, registered from the definition in the file
    # a stack namespace with stamps that go backwards: named with the topic
    bag2 = tmp_path / "back"
    with BagWriter(bag2) as w:
        ci = w.add_connection("/s/depth/image", "sensor_msgs/msg/Image", typestore=store)
        co = w.add_connection("/s/odom", "nav_msgs/msg/Odometry", typestore=store)
        for i, t in enumerate([3, 2, 4]):
            w.write(ci, i, image(t * NS, 5.0))
            w.write(co, i, odom(t * NS, t, 0, 1.5, 0))
    reader = EpisodeReader([bag2], drone=DroneRules(goal=(10.0, 0.0, 1.5)))
    list(reader.episodes())
    lines = reader.report.problem_lines()
    assert any(
        "/s/depth/image" in line and "non-monotonic" in line and "back_0.mcap" in line for line in lines
    )
    assert reader.stats.per_ns["s"]["non_monotonic"] == 1


def test_drone_rules_split_label_and_reward_by_hand(tmp_path: Path) -> None:
    from uav_sim.task import heading_error, total_reward

    bag = tmp_path / "drone"
    goal = (20.0, 0.0, 1.5)
    ok = [(2.0 * k, 0.0, 5.0) for k in range(11)]  # reaches x = 20: within 1 m of the goal
    crash = [(0.5 * k, 0.2 * k, 5.0 if k < 4 else 0.2) for k in range(8)]  # depth 0.2 m at step 4: collision
    frames = drone_bag(bag, [ok, crash])
    reader = EpisodeReader(
        [bag], drone=DroneRules(goal=goal, collision="depth:0.35", arrival_radius_m=1.0, gap_s=1.0, lag_s=0.5)
    )
    eps = [ep for _ns, ep in reader.episodes()]
    assert [(ep.outcome, ep.length, ep.success) for ep in eps] == [
        ("arrived", 10, True),
        ("collision", 4, False),
    ]
    assert reader.stats.mode == {"d": "drone"}
    # transition 2 -> 3 of the first flight, by hand
    g = np.array(goal)
    p2, p3 = np.array([4.0, 0.0, 1.5]), np.array([6.0, 0.0, 1.5])
    d3 = float(np.linalg.norm(p3 - g))
    expected = total_reward(
        "running", d3, float(heading_error(6.0, 0.0, 0.0, goal[:2])), float(np.linalg.norm(p2 - g)) - d3
    )
    assert eps[0].transitions[2].reward == pytest.approx(expected, abs=1e-5)
    assert eps[0].transitions[-1].terminated and eps[0].transitions[-1].reward > 150  # arrival bonus 200
    assert eps[1].transitions[-1].terminated and eps[1].transitions[-1].reward < -25  # collision -30
    assert [float(a) for a in eps[0].transitions[1].action] == pytest.approx([1.0, 0.1])
    assert len(frames) == 19


def test_drone_episode_starts_at_its_first_commanded_frame(tmp_path: Path) -> None:
    """Frames nothing answers before the next image (a camera streaming before the flight, a simulator's
    own episode 0 waiting for its first reset) start no episode; a command recorded after its frame
    was used (but before the next frame's stamp) still counts."""
    store = typestore()
    bag = tmp_path / "idle"
    goal = (20.0, 0.0, 1.5)
    with BagWriter(bag) as w:
        c_img = w.add_connection("/d/depth/image", "sensor_msgs/msg/Image", typestore=store)
        c_odom = w.add_connection("/d/odom", "nav_msgs/msg/Odometry", typestore=store)
        c_cmd = w.add_connection("/d/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=store)
        t = 100 * NS
        for _ in range(3):  # the drone waits on the ground: no command answers these frames
            w.write(c_odom, t, odom(t, 0.0, 0.0, 1.5, 0.0))
            w.write(c_img, t, image(t, 4.0))
            t += NS // 10
        late = None
        for k in range(11):  # then flies to x = 20; the first command comes after the next odometry
            w.write(c_odom, t, odom(t, 2.0 * k, 0.0, 1.5, 0.0))
            if late is not None:
                w.write(c_cmd, t + 1000, late)
                late = None
            w.write(c_img, t, image(t, 5.0))
            if k == 0:
                late = cmd(t, 1.0, 0.0)
            else:
                w.write(c_cmd, t + 1000, cmd(t, 1.0, 0.0))
            t += NS if k == 0 else NS // 10
    reader = EpisodeReader(
        [bag], drone=DroneRules(goal=goal, collision="depth:0.35", arrival_radius_m=1.0, gap_s=2.0, lag_s=0.5)
    )
    eps = [ep for _ns, ep in reader.episodes()]
    assert [(ep.outcome, ep.length, ep.complete) for ep in eps] == [("arrived", 10, True)]
    assert float(eps[0].transitions[0].obs["depth"].max()) == pytest.approx(5.0)  # the flight's first frame
    assert reader.stats.per_ns["d"]["uncommanded_start"] == 3
