"""Read dacsac bags back: raw messages (tolerant), decoded pieces, whole episodes of transitions.

Reading is tolerant, file by file: a bag folder with or without ``metadata.yaml`` (then every
``*.mcap`` in it, in split order), or one ``.mcap`` file. Records are read sequentially with the
``mcap`` library's stream reader, so a file without its summary (a killed recorder) is read up to its
last whole chunk. Messages are decoded with rosbags' typestore; a type the store does not know is
registered from the definition the file carries. Every problem (a truncated, corrupt or empty file,
an undecodable message, an unknown type, a topic a rebuild needs and the bag lacks, stamps that go
backwards) is counted in :class:`BagReport` with the file and the topic it concerns; whatever is
readable is still used.

Episodes are rebuilt by :class:`EpisodeReader`, one :class:`~dacsac_trainer.session.SimSession` per
simulator namespace, so the pairing is exactly the trainer's (by stamp and step id, never by arrival):

- **stack bags** (``step_info`` recorded): pieces go to the session as ``trainer_node`` hands them;
  each episode whose step 0 is in the bag is started with ``episode_started``; reward, done and outcome
  come from ``step_info``;
- **drone bags** (no ``step_info``: depth, odometry, velocity commands, a goal from the bag or the
  command line): :class:`DroneRules` makes the step records. Observation k is a depth image with the
  odometry nearest its stamp, its action the command stamped like it (else the first one before the
  next image); the paper's reward (``uav_sim.task.total_reward``) is recomputed from odometry and the
  goal; collisions come from a rule (``world``: clearance to the world's obstacles, as the simulator
  checks; ``depth:M``: nearest valid depth below M metres; ``topic:/name``: a ``std_msgs/Bool`` event);
  arrival from the safety zone (``--world``) or a radius around the goal; an episode ends at its first
  terminal step and the next one starts at a reset (odometry jumps more than ``jump_m``) or a pause
  (stamps ``gap_s`` apart); an episode starts at a commanded frame: a first frame that no command
  answers before the next image (a simulator's own episode 0 waiting for its first reset, a camera
  streaming before the flight) is left out and the next frame is step 0. Episodes are labelled success
  (arrived) or failure for the dual pools.
"""

from __future__ import annotations

import math
import re
from collections import Counter, deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from dacsac_ros.stamps import NS_PER_S, stamp_to_ns, yaw_from_quaternion

from dacsac_trainer.action_bounds import DEFAULT_ACTION_HIGH, DEFAULT_ACTION_LOW
from dacsac_trainer.assembler import FinishedEpisode, StepRecord
from dacsac_trainer.bags.types import NS_TOPICS, WEIGHTS_TYPE, split_topic, typestore
from dacsac_trainer.session import SessionSettings, SimSession

NS = NS_PER_S
OUTCOME_NAMES = {0: "running", 1: "collision", 2: "arrived", 3: "height_overrun", 4: "max_steps"}
_SPLIT_RE = re.compile(r"_(\d+)\.mcap$")


class BagError(RuntimeError):
    """A bag that cannot be used at all (no readable file, nothing a rebuild needs)."""


@dataclass
class RawMessage:
    file: str
    topic: str
    msgtype: str
    log_time: int
    data: bytes


@dataclass
class BagReport:
    """What reading found: counts per topic, files read whole or cut short, problems (file, topic, text)."""

    files: dict[str, str] = field(
        default_factory=dict
    )  # file -> "complete" | "no summary" | "truncated: ..."
    counts: Counter = field(default_factory=Counter)  # topic -> messages read
    bytes: Counter = field(default_factory=Counter)  # topic -> payload bytes read
    types: dict[str, str] = field(default_factory=dict)  # topic -> type
    problems: dict[tuple[str, str, str], list] = field(
        default_factory=dict
    )  # (file, topic, kind) -> [n, text]
    first_time: int = 0
    last_time: int = 0

    def problem(self, file: str, topic: str, kind: str, text: str) -> None:
        key = (file, topic, kind)
        if key in self.problems:
            self.problems[key][0] += 1
        else:
            self.problems[key] = [1, text]

    def problem_lines(self) -> list[str]:
        out = []
        for (file, topic, kind), (n, text) in self.problems.items():
            where = f"{file}" + (f", topic {topic}" if topic else "")
            out.append(f"{where}: {kind}: {text}" + (f" ({n} times)" if n > 1 else ""))
        return out

    @property
    def duration_s(self) -> float:
        return max(0, self.last_time - self.first_time) / NS if self.counts else 0.0


# ------------------------------------------------------------------------------------- raw reading
def bag_files(path: str | Path, report: BagReport | None = None) -> list[Path]:
    """The MCAP files of a bag folder (metadata.yaml order, else split order) or the file itself."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagError(f"bag {path} does not exist")
    found = sorted(
        path.glob("*.mcap"),
        key=lambda p: (int(m.group(1)) if (m := _SPLIT_RE.search(p.name)) else -1, p.name),
    )
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            import yaml

            info = (yaml.safe_load(meta.read_text()) or {})["rosbag2_bagfile_information"]
            listed = [path / p for p in info.get("relative_file_paths", [])]
            for p in listed:
                if not p.is_file() and report is not None:
                    report.problem(str(p), "", "missing file", "listed in metadata.yaml but not there")
            extra = [p for p in found if p not in listed]
            found = [p for p in listed if p.is_file()] + extra
        except Exception as exc:  # unreadable metadata: the files are what counts
            if report is not None:
                report.problem(str(meta), "", "bad metadata", f"ignored ({exc}); reading the .mcap files")
    elif report is not None and found:
        report.problem(
            str(path), "", "no metadata.yaml", "read from the .mcap files (dacsac bag reindex writes one)"
        )
    if not found:
        raise BagError(f"bag {path} has no .mcap file")
    return found


def iter_raw(
    path: str | Path, report: BagReport | None = None, topics: set[str] | None = None
) -> Iterator[RawMessage]:
    """Every readable message of a bag in file order; problems go to ``report``."""
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    report = report if report is not None else BagReport()
    for file in bag_files(path, report):
        name = str(file)
        schemas: dict[int, Any] = {}
        channels: dict[int, Any] = {}
        unusable: set[int] = set()
        n = 0
        status = "no summary (recorder did not close it; read up to its last chunk)"
        if file.stat().st_size == 0:
            report.problem(name, "", "empty file", "0 bytes")
            report.files[name] = "empty"
            continue
        with file.open("rb") as fh:
            try:
                for rec in StreamReader(fh, record_size_limit=1 << 31).records:
                    if isinstance(rec, Message):
                        ch = channels.get(rec.channel_id)
                        if ch is None:
                            report.problem(
                                name, "", "unknown channel", f"message on channel {rec.channel_id}"
                            )
                            continue
                        if topics is not None and ch.topic not in topics:
                            continue
                        sc = schemas.get(ch.schema_id)
                        if ch.schema_id in unusable:
                            report.problem(
                                name,
                                ch.topic,
                                "unknown type",
                                f"{sc.name}: no usable definition; counted, not decodable",
                            )
                        msgtype = sc.name if sc is not None else ""
                        report.counts[ch.topic] += 1
                        report.bytes[ch.topic] += len(rec.data)
                        report.types.setdefault(ch.topic, msgtype)
                        if not report.first_time or rec.log_time < report.first_time:
                            report.first_time = rec.log_time
                        report.last_time = max(report.last_time, rec.log_time)
                        n += 1
                        yield RawMessage(name, ch.topic, msgtype, rec.log_time, rec.data)
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec
                        if not _register(rec, report, name):
                            unusable.add(rec.id)
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Footer):
                        status = "complete"
            except Exception as exc:  # truncated or corrupt: keep what was read
                status = f"truncated or corrupt after {n} messages ({type(exc).__name__}: {exc})"
                kind = "not an MCAP file" if n == 0 and "magic" in str(exc).lower() else "truncated"
                report.problem(name, "", kind, status)
        report.files[name] = status
        if n == 0 and status == "complete":
            report.problem(name, "", "empty", "no messages")


def _register(schema: Any, report: BagReport, file: str) -> bool:
    """Make a schema the typestore lacks known from the definition the file carries."""
    store = typestore()
    if schema.name in store.types or not schema.name:
        return True
    try:
        from rosbags.typesys import get_types_from_idl, get_types_from_msg

        text = schema.data.decode()
        types = (
            get_types_from_idl(text)
            if schema.encoding == "ros2idl"
            else get_types_from_msg(text, schema.name)
        )
        store.register(types)
    except Exception as exc:
        report.problem(file, "", "unknown type", f"{schema.name}: definition not usable ({exc})")
        return False
    return True


def decode(msg: RawMessage) -> Any:
    return typestore().deserialize_cdr(msg.data, msg.msgtype)


# ------------------------------------------------------------------------------------ drone rules
@dataclass
class DroneRules:
    """How a bag without ``step_info`` becomes step records (docs/offline.md, real-drone bags)."""

    goal: tuple[float, float, float] | None = None  # None: the bag's goal topic
    world: str | None = None  # safety zone, altitude limits and (collision "world") obstacles
    obstacle_order: str | None = None
    collision: str = "depth:0.35"  # world | depth:M | topic:/name (std_msgs/Bool, true = collision)
    arrival_radius_m: float = 1.0  # without a world: arrived within this distance of the goal
    altitude: tuple[float, float] | None = None  # without a world: (min, max) z, m
    max_steps: int = 400
    gap_s: float = 1.0  # a pause between images longer than this starts a new episode
    jump_m: float = 2.0  # an odometry jump longer than this between images is a reset
    odom_tolerance_s: float = 0.05  # odometry farther than this from an image's stamp is not used
    lag_s: float = 1.0  # bag time to wait for an image's odometry and command before using it

    def __post_init__(self) -> None:
        self._world = None
        if self.world:
            from uav_sim.world import load_world

            self._world = load_world(self.world, self.obstacle_order)
            if self.goal is None:
                self.goal = tuple(float(v) for v in self._world.goal)
        kind, _, arg = self.collision.partition(":")
        if kind not in ("world", "depth", "topic"):
            raise ValueError(f"collision rule {self.collision!r}: expected world, depth:M or topic:/name")
        if kind == "world" and self._world is None:
            raise ValueError("collision rule 'world' needs a world (--world)")
        if kind == "depth":
            float(arg)
        if kind == "topic" and not arg:
            raise ValueError("collision rule topic: needs a topic name (topic:/sim0/collision)")
        self.collision_kind, self.collision_arg = kind, arg

    @property
    def collision_topic(self) -> str | None:
        return self.collision_arg if self.collision_kind == "topic" else None

    def outcome(self, pos: np.ndarray, depth: np.ndarray | None, step: int, event: bool) -> str:
        """Outcome of the step that ended at ``pos`` (priority as uav_sim.task.classify)."""
        collided = event
        if self.collision_kind == "world":
            from uav_sim.geometry import collides

            collided = bool(collides(self._world, pos[None])[0])
        elif self.collision_kind == "depth" and depth is not None:
            valid = depth[np.isfinite(depth) & (depth > 0)]
            collided = bool(valid.size and valid.min() < float(self.collision_arg))
        if self._world is not None:
            z = self._world.safety_zone
            arrived = z.x_min <= pos[0] <= z.x_max and z.y_min <= pos[1] <= z.y_max
            lo, hi = self._world.altitude.min, self._world.altitude.max
        else:
            arrived = (
                self.goal is not None
                and float(np.linalg.norm(pos - np.asarray(self.goal))) <= self.arrival_radius_m
            )
            lo, hi = self.altitude if self.altitude is not None else (-math.inf, math.inf)
        over = not lo <= pos[2] <= hi
        from uav_sim.task import classify_one

        return classify_one(collided, arrived, over, step, self.max_steps).value

    def reward(self, outcome: str, pos: np.ndarray, yaw: float, prev_pos: np.ndarray) -> tuple[float, float]:
        """(reward, distance) of the step prev_pos -> pos, as uav_sim's batch step computes it."""
        from uav_sim.task import Outcome, heading_error, total_reward

        goal = np.asarray(self.goal, dtype=np.float64)
        d = float(np.linalg.norm(pos - goal))
        d0 = float(np.linalg.norm(prev_pos - goal))
        err = float(heading_error(pos[0], pos[1], yaw, (goal[0], goal[1])))
        if outcome not in {o.value for o in Outcome}:  # interrupted: the step term only
            return total_reward("running", d, err, d0 - d), d
        return total_reward(outcome, d, err, d0 - d), d


# -------------------------------------------------------------------------------- episode reading
@dataclass
class ReadStats:
    episodes: int = 0
    successes: int = 0
    transitions: int = 0
    incomplete_at_end: int = 0  # episodes the bag ends in
    outcomes: Counter = field(default_factory=Counter)
    per_ns: dict[str, dict[str, int]] = field(default_factory=dict)
    weights_versions: dict[str, list[int]] = field(default_factory=dict)
    mode: dict[str, str] = field(default_factory=dict)  # ns -> stack | drone


def _stamp(header: Any) -> int:
    return stamp_to_ns(header.stamp)


class _DroneStream:
    """One namespace of a drone bag: images, odometry and commands -> pieces + step records."""

    def __init__(self, ns: str, rules: DroneRules, session: SimSession, out: list) -> None:
        self.ns, self.rules, self.session, self.out = ns, rules, session, out
        self.frames: deque = deque()  # (log_time, stamp, image msg) not yet used
        self.odom: dict[int, tuple[np.ndarray, float]] = {}  # stamp -> (pos, yaw)
        self.odom_sorted: list[int] = []
        self.cmds: dict[int, tuple[float, float]] = {}
        self.events: list[int] = []  # stamps (or log times) of collision events
        self.episode = -1
        self.step = 0
        self.ended = True  # waiting for a reset / pause before the next episode
        self.prev: dict[str, Any] | None = None  # last frame used (stamp, pos, yaw, record pending)
        self.last_stamp = -1
        self.goal_from_bag: tuple[float, float, float] | None = None

    def add_odom(self, stamp: int, pos: np.ndarray, yaw: float) -> None:
        if stamp not in self.odom:
            self.odom[stamp] = (pos, yaw)
            if self.odom_sorted and stamp < self.odom_sorted[-1]:
                self.odom_sorted.append(stamp)
                self.odom_sorted.sort()
            else:
                self.odom_sorted.append(stamp)

    def add_frame(self, log_time: int, stamp: int, image: Any) -> None:
        self.frames.append((log_time, stamp, image))

    def pump(self, now_log: int | None) -> Iterator[None]:
        """Use every frame old enough (``lag_s`` of bag time; all of them when ``now_log`` is None),
        yielding after each so that the caller hands out an episode as soon as it is finished (a
        session holds one finished episode at a time)."""
        lag = int(self.rules.lag_s * NS)
        while self.frames and (now_log is None or now_log - self.frames[0][0] > lag):
            log_time, stamp, image = self.frames.popleft()
            nxt = self.frames[0][1] if self.frames else None
            self._use(log_time, stamp, image, nxt)
            yield
        if now_log is None and self.prev is not None:
            self._emit_prev(done_reason="interrupted")
            yield
        self._prune()

    def _prune(self) -> None:
        if len(self.odom_sorted) > 4096:
            for s in self.odom_sorted[:-2048]:
                self.odom.pop(s, None)
            self.odom_sorted = self.odom_sorted[-2048:]
        if len(self.cmds) > 4096:
            for s in sorted(self.cmds)[:-2048]:
                self.cmds.pop(s)

    def _nearest_odom(self, stamp: int) -> tuple[np.ndarray, float] | None:
        if stamp in self.odom:
            return self.odom[stamp]
        import bisect

        i = bisect.bisect_left(self.odom_sorted, stamp)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(self.odom_sorted):
                s = self.odom_sorted[j]
                if abs(s - stamp) <= self.rules.odom_tolerance_s * NS and (
                    best is None or abs(s - stamp) < abs(best - stamp)
                ):
                    best = s
        return self.odom[best] if best is not None else None

    def _command(self, stamp: int, nxt: int | None) -> tuple[float, float] | None:
        if stamp in self.cmds:
            return self.cmds[stamp]
        later = [s for s in self.cmds if s > stamp and (nxt is None or s < nxt)]
        return self.cmds[min(later)] if later else None

    def _use(self, log_time: int, stamp: int, image: Any, nxt: int | None) -> None:
        if stamp <= self.last_stamp:
            self.out.append(("non_monotonic" if stamp < self.last_stamp else "duplicate", self.ns))
            prev = self.prev
            if stamp == self.last_stamp and prev is not None and not prev["done"] and not prev.get("cmd"):
                cmd = self._command(stamp, nxt)  # a republished frame: its command may have come since
                if cmd is not None:
                    prev["cmd"] = self.session.add_command(stamp, *cmd)
            return
        self.last_stamp = stamp
        od = self._nearest_odom(stamp)
        if od is None:
            self.out.append(("no_odom", self.ns))
            return
        pos, yaw = od
        if self.rules.goal is None and self.goal_from_bag is not None:
            self.rules.goal = self.goal_from_bag
        if self.rules.goal is None:
            self.out.append(("no_goal", self.ns))
            return
        prev = self.prev
        split = (
            prev is None
            or (stamp - prev["stamp"] > self.rules.gap_s * NS)
            or float(np.linalg.norm(pos - prev["pos"])) > self.rules.jump_m
        )
        if split:
            if prev is not None and not prev["done"]:
                self._emit_prev(done_reason="interrupted")
            self.ended = False
            self.episode += 1
            self.step = 0
            self.session.set_goal(self.rules.goal[0], self.rules.goal[1])
            self.session.episode_started(self.episode, 0.0)
        elif self.ended:
            return  # after a terminal step: wait for a reset or a pause
        else:
            if not prev.get("cmd"):  # its command may have come after it was used
                cmd = self._command(prev["stamp"], stamp)
                if cmd is not None:
                    prev["cmd"] = self.session.add_command(prev["stamp"], *cmd)
            if prev["step"] == 0 and not prev.get("cmd"):
                # nothing flew from the episode's first frame: the episode starts at this one instead
                self.out.append(("uncommanded_start", self.ns))
            else:
                self._emit_prev()
                self.step += 1
        depth = self._decode(stamp, image)
        if depth is None:
            return
        rec: dict[str, Any] = {
            "stamp": stamp,
            "log": log_time,
            "pos": pos,
            "yaw": yaw,
            "step": self.step,
            "done": False,
        }
        if self.step == 0:
            rec["record"] = StepRecord(
                self.episode,
                0,
                0.0,
                False,
                False,
                "running",
                float(np.linalg.norm(pos - np.asarray(self.rules.goal))),
            )
        else:
            event = any(prev["log"] < s <= log_time for s in self.events)
            outcome = self.rules.outcome(pos, depth, self.step, event)
            reward, dist = self.rules.reward(outcome, pos, yaw, prev["pos"])
            terminated = outcome in ("collision", "arrived", "height_overrun")
            truncated = outcome == "max_steps"
            rec["record"] = StepRecord(
                self.episode, self.step, float(np.float32(reward)), terminated, truncated, outcome, dist
            )
            rec["done"] = terminated or truncated
        self.session.add_odom(stamp, float(pos[0]), float(pos[1]), yaw)
        if not rec["done"]:
            cmd = self._command(stamp, nxt)
            if cmd is not None:
                rec["cmd"] = self.session.add_command(stamp, *cmd)
        self.prev = rec
        if rec["done"]:
            self._emit_prev()
            self.ended = True

    def _decode(self, stamp: int, image: Any) -> np.ndarray | None:
        from dacsac_policy.preprocess import ImageError, decode_depth_image

        try:
            depth = decode_depth_image(
                image.encoding,
                int(image.height),
                int(image.width),
                int(image.step),
                image.data.tobytes(),
                bool(image.is_bigendian),
                self.session.settings.max_range_m,
            )
        except ImageError:
            self.out.append(("bad_image", self.ns))
            return None
        self.session.add_depth(stamp, depth)
        return depth

    def _emit_prev(self, done_reason: str | None = None) -> None:
        prev = self.prev
        if prev is None or prev.get("emitted"):
            return
        rec: StepRecord = prev["record"]
        if done_reason == "interrupted" and not rec.done:
            rec = StepRecord(
                rec.episode_id, rec.step, rec.reward, False, True, "interrupted", rec.distance_to_goal
            )
        prev["emitted"] = True
        if rec.step == 0 and rec.done:
            return  # a one-frame episode has no transition
        self.session.add_step_info(prev["stamp"], rec, 0.0)


class EpisodeReader:
    """Rebuild finished episodes from one or more bags; see the module docstring.

    ``episodes()`` yields ``(namespace, FinishedEpisode)`` as each episode completes, so a large bag
    never has to fit in memory; :attr:`report` and :attr:`stats` fill while it runs.
    """

    def __init__(
        self,
        bags: Iterable[str | Path],
        action_low: Any = None,
        action_high: Any = None,
        max_range_m: float = 20.0,
        drone: DroneRules | None = None,
        force_drone: bool = False,
        flush_s: float = 2.0,
    ) -> None:
        self.bags = [Path(b) for b in bags]
        self.low = np.asarray(DEFAULT_ACTION_LOW if action_low is None else action_low, np.float32)
        self.high = np.asarray(DEFAULT_ACTION_HIGH if action_high is None else action_high, np.float32)
        self.settings = SessionSettings(flush_s=flush_s, max_range_m=max_range_m)
        self.drone = drone
        self.force_drone = force_drone
        self.report = BagReport()
        self.stats = ReadStats()

    def _session(self, ns: str, warnings: Counter) -> SimSession:
        return SimSession(
            ns, self.low, self.high, self.settings, warn=lambda key, _text: warnings.update([key])
        )

    def episodes(self) -> Iterator[tuple[str, FinishedEpisode]]:
        for bag in self.bags:
            yield from self._bag(bag)

    def _bag(self, bag: Path) -> Iterator[tuple[str, FinishedEpisode]]:
        report = self.report
        # Which namespaces have step_info decides stack or drone mode: look at the metadata / first pass.
        namespaces, has_info = self._layout(bag)
        if not namespaces:
            report.problem(str(bag), "", "missing topic", "no depth/image topic: nothing to rebuild")
            for _raw in iter_raw(bag, report):  # still count what is there
                pass
            return
        warnings: Counter = Counter()
        sessions = {ns: self._session(ns, warnings) for ns in namespaces}
        drones: dict[str, _DroneStream] = {}
        notes: list = []
        for ns in namespaces:
            drone = self.force_drone or not has_info.get(ns, False)
            self.stats.mode[ns] = "drone" if drone else "stack"
            if drone:
                if self.drone is None:
                    report.problem(
                        str(bag),
                        _topic(ns, "step_info"),
                        "missing topic",
                        "no step_info and no drone rules (--goal / --world): namespace skipped",
                    )
                    continue
                drones[ns] = _DroneStream(ns, self.drone, sessions[ns], notes)
        last_stamp: dict[str, int] = {}
        ctopic = self.drone.collision_topic if self.drone else None
        for raw in iter_raw(bag, report):
            ns, rel = split_topic(raw.topic)
            if raw.topic == ctopic:
                msg = self._decode(raw)
                if msg is not None and bool(msg.data):
                    for d in drones.values():
                        d.events.append(raw.log_time)
                continue
            if ns not in sessions or rel not in _KNOWN:
                continue
            if (
                raw.msgtype
                and raw.msgtype != _KNOWN[rel]
                and not (rel == "cmd_vel" and raw.msgtype == "geometry_msgs/msg/Twist")
            ):
                report.problem(
                    raw.file, raw.topic, "unexpected type", f"{raw.msgtype}, expected {_KNOWN[rel]}"
                )
                continue
            msg = self._decode(raw)
            if msg is None:
                continue
            session = sessions[ns]
            stamp = _stamp(msg.header) if hasattr(msg, "header") else raw.log_time
            if rel in ("depth/image", "odom", "cmd_vel", "step_info"):
                key = raw.topic
                if stamp < last_stamp.get(key, -1):
                    report.problem(
                        raw.file,
                        raw.topic,
                        "non-monotonic stamps",
                        f"stamp {stamp} after {last_stamp[key]}; paired by stamp anyway",
                    )
                last_stamp[key] = max(stamp, last_stamp.get(key, -1))
            now = raw.log_time / NS
            if ns in drones:
                self._drone_piece(drones[ns], rel, raw, msg, stamp)
                for _ in drones[ns].pump(raw.log_time):
                    yield from self._poll(ns, session, now)
            else:
                if (
                    rel == "step_info"
                    and int(msg.step) == 0
                    and int(msg.episode_id) not in session.owned
                    and session.assembler.current_episode_id != int(msg.episode_id)
                ):
                    # a new episode: hand out the previous one first (flushed if pieces never came)
                    yield from self._poll(ns, session, math.inf)
                    session.episode_started(int(msg.episode_id), now)
                self._stack_piece(session, rel, msg, stamp, now)
            yield from self._poll(ns, session, now)
        for ns, d in drones.items():
            for _ in d.pump(None):
                yield from self._poll(ns, sessions[ns], math.inf)
        for ns, session in sessions.items():
            yield from self._poll(ns, session, math.inf)
            if session.assembler.current_episode_id is not None and session.assembler.pending_steps:
                self.stats.incomplete_at_end += 1
            per = self.stats.per_ns.setdefault(ns, Counter())
            per.update({k: v for k, v in session.counters.items() if v})
            per.update(
                {
                    f"assembler_{k}": v
                    for k, v in vars(session.assembler.stats).items()
                    if isinstance(v, int) and v and k not in ("transitions", "episodes")
                }
            )
        for kind, ns in notes:
            self.stats.per_ns.setdefault(ns, Counter())[kind] += 1

    def _layout(self, bag: Path) -> tuple[list[str], dict[str, bool]]:
        """Namespaces with a depth topic, and whether each has step_info (metadata, else a scan)."""
        topics: set[str] = set()
        meta = bag / "metadata.yaml" if bag.is_dir() else None
        if meta is not None and meta.is_file():
            try:
                import yaml

                info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
                topics = {
                    t["topic_metadata"]["name"]
                    for t in info["topics_with_message_count"]
                    if t.get("message_count", 1)
                }
            except Exception:
                topics = set()
        if not topics:
            try:
                from mcap.records import Channel
                from mcap.stream_reader import StreamReader

                for file in bag_files(bag):
                    with file.open("rb") as fh:
                        try:
                            for rec in StreamReader(fh).records:
                                if isinstance(rec, Channel):
                                    topics.add(rec.topic)
                        except Exception:
                            pass
            except BagError as exc:
                self.report.problem(str(bag), "", "unreadable", str(exc))
                return [], {}
        namespaces = sorted({split_topic(t)[0] for t in topics if split_topic(t)[1] == "depth/image"})
        has_info = {ns: _topic(ns, "step_info") in topics for ns in namespaces}
        return namespaces, has_info

    def _decode(self, raw: RawMessage) -> Any:
        try:
            return decode(raw)
        except Exception as exc:
            kind = "unknown type" if raw.msgtype not in typestore().types else "undecodable message"
            self.report.problem(raw.file, raw.topic, kind, f"{raw.msgtype}: {type(exc).__name__}: {exc}")
            return None

    def _stack_piece(self, session: SimSession, rel: str, msg: Any, stamp: int, now: float) -> None:
        if rel == "depth/image":
            session.add_image(
                stamp,
                msg.encoding,
                int(msg.height),
                int(msg.width),
                int(msg.step),
                msg.data.tobytes(),
                bool(msg.is_bigendian),
            )
        elif rel == "odom":
            p = msg.pose.pose
            session.add_odom(stamp, p.position.x, p.position.y, yaw_from_quaternion(p.orientation))
        elif rel == "goal":
            session.set_goal(msg.pose.position.x, msg.pose.position.y)
        elif rel == "cmd_vel":
            tw = msg.twist if hasattr(msg, "twist") else msg
            session.add_command(stamp, tw.linear.x, tw.angular.z)
        elif rel == "step_info":
            rec = StepRecord(
                int(msg.episode_id),
                int(msg.step),
                float(msg.reward),
                bool(msg.terminated),
                bool(msg.truncated),
                OUTCOME_NAMES.get(int(msg.outcome), f"outcome_{msg.outcome}"),
                float(msg.distance_to_goal),
            )
            session.add_step_info(stamp, rec, now)
        elif rel == "policy/weights":
            v = self.stats.weights_versions.setdefault(session.ns, [])
            v.append(int(msg.version))

    def _drone_piece(self, d: _DroneStream, rel: str, raw: RawMessage, msg: Any, stamp: int) -> None:
        if rel == "depth/image":
            d.add_frame(raw.log_time, stamp, msg)
        elif rel == "odom":
            p = msg.pose.pose.position
            d.add_odom(stamp, np.array([p.x, p.y, p.z], dtype=np.float64),
                       yaw_from_quaternion(msg.pose.pose.orientation))
        elif rel == "goal":
            p = msg.pose.position
            d.goal_from_bag = (float(p.x), float(p.y), float(p.z))
        elif rel == "cmd_vel":
            tw = msg.twist if hasattr(msg, "twist") else msg
            d.cmds.setdefault(stamp, (float(tw.linear.x), float(tw.angular.z)))

    def _poll(self, ns: str, session: SimSession, now: float) -> Iterator[tuple[str, FinishedEpisode]]:
        while True:
            ep = session.poll(now)
            if ep is None:
                return
            session.episode_learned()
            if not ep.transitions:
                continue
            self.stats.episodes += 1
            self.stats.successes += int(ep.success)
            self.stats.transitions += ep.length
            self.stats.outcomes[ep.outcome] += 1
            yield ns, ep


_KNOWN = {t.name: t.msgtype for t in NS_TOPICS}
_KNOWN["policy/weights"] = WEIGHTS_TYPE


def _topic(ns: str, rel: str) -> str:
    return f"/{ns}/{rel}" if ns else f"/{rel}"
