"""Read dacsac bags back: raw messages (tolerant), decoded pieces, whole episodes of transitions.

Messages come from bags/raw.py (tolerant reading, every problem in a ``BagReport``, a topic a rebuild
needs and the bag lacks among them); drone bags get their step records from bags/drone.py.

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
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from dacsac_ros.stamps import NS_PER_S, stamp_to_ns, yaw_from_quaternion

from dacsac_trainer.action_bounds import DEFAULT_ACTION_HIGH, DEFAULT_ACTION_LOW
from dacsac_trainer.assembler import FinishedEpisode, StepRecord
from dacsac_trainer.bags.drone import DroneRules, DroneStream
from dacsac_trainer.bags.raw import BagError, BagReport, RawMessage, bag_files, decode, iter_raw
from dacsac_trainer.bags.types import NS_TOPICS, WEIGHTS_TYPE, split_topic, typestore
from dacsac_trainer.session import SessionSettings, SimSession

NS = NS_PER_S
OUTCOME_NAMES = {0: "running", 1: "collision", 2: "arrived", 3: "height_overrun", 4: "max_steps"}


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


class EpisodeReader:
    """Rebuild finished episodes from one or more bags; see the module docstring.

    ``episodes()`` yields ``(namespace, FinishedEpisode)`` as each episode completes, so a large bag
    never has to fit in memory; :attr:`report` and :attr:`stats` fill while it runs. ``command_state``:
    each state also gets the command flown in the step before (SimSession.command_state), for learners
    whose encoder state_layout is heading_command.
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
        command_state: bool = False,
    ) -> None:
        self.bags = [Path(b) for b in bags]
        self.low = np.asarray(DEFAULT_ACTION_LOW if action_low is None else action_low, np.float32)
        self.high = np.asarray(DEFAULT_ACTION_HIGH if action_high is None else action_high, np.float32)
        self.settings = SessionSettings(flush_s=flush_s, max_range_m=max_range_m)
        self.drone = drone
        self.force_drone = force_drone
        self.command_state = command_state
        self.report = BagReport()
        self.stats = ReadStats()

    def _session(self, ns: str, warnings: Counter) -> SimSession:
        return SimSession(ns, self.low, self.high, self.settings,
                          warn=lambda key, _text: warnings.update([key]), command_state=self.command_state)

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
        drones: dict[str, DroneStream] = {}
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
                drones[ns] = DroneStream(ns, self.drone, sessions[ns], notes)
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

    def _drone_piece(self, d: DroneStream, rel: str, raw: RawMessage, msg: Any, stamp: int) -> None:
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
