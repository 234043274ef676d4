"""Record dacsac topics into a rosbag2 (MCAP) bag: raw serialized messages, no decode, no re-encode.

``dacsac record --out BAG [--ns sim0 ...] [--topics ...] [--duration S]`` runs the recorder in this
process; ``bag_recorder`` is the same recorder as a ROS 2 node (``ros2 run dacsac_trainer bag_recorder
--ros-args -p out:=BAG -p namespaces:="[sim0]"``), which ``dacsac ros-train --record`` and ``dacsac
collect`` start next to the simulators.

Every subscription is ``raw=True``: the serialized CDR bytes DDS delivered are written as they are, with
the receive time (wall clock, ns) as the bag timestamp, as ``ros2 bag record`` does. The one exception
is ``policy/weights`` with ``weights="marker"`` (default): a push is recorded as the same message type
with its payload left out and ``format`` prefixed with ``omitted:`` (header, version and the original
format stay), about 100 bytes instead of the whole actor per push; ``weights="full"`` records the pushes
as they are. QoS: reliable with a 1000-deep queue, transient local for the latched topics (goal,
weights); a topic whose publishers are all best effort (a camera driver) gets a best-effort subscription,
checked again every second. Matched publishers: whenever the number of publishers a subscription has
matched changes, a ``matched`` event (every topic's count) goes out, so a driver (``dacsac collect``)
can wait until the recorder hears a simulator before making it step (discovery takes a while on a busy
host, and what is published before that is not in the bag). SIGINT / SIGTERM / ``--duration`` close
the bag cleanly (metadata.yaml); a SIGKILL loses at most the last ``chunk_interval`` seconds (``dacsac
bag reindex`` repairs the rest).
"""

from __future__ import annotations

import argparse
import importlib
import json
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dacsac_trainer.bags.types import (
    WEIGHTS_MARKER_PREFIX,
    WEIGHTS_TYPE,
    WRITER_SETTLE_S,
    TopicSpec,
    bag_qos,
    default_topics,
    ros_type_name,
    typestore,
    unmatched,
)
from dacsac_trainer.bags.writer import COMPRESSIONS, BagWriter

RECORDER_PREFIX = "DACSAC_RECORDER "
NODE_NAME = "bag_recorder"
WEIGHTS_MODES = ("marker", "full")


@dataclass
class RecordOptions:
    out: Path
    namespaces: list[str] = field(default_factory=lambda: [""])
    topics: list[str] = field(default_factory=list)  # extra absolute topics (type found on the graph)
    only_topics: bool = False  # record only ``topics`` (not the defaults)
    duration_s: float = 0.0  # 0 = until SIGINT / SIGTERM
    max_file_bytes: int = 0  # 0 = one file
    compression: str = "none"
    weights: str = "marker"
    # std_srvs/Trigger to call once every simulator topic (RECORDED_BEFORE_START) and policy/weights has a
    # matched publisher, WRITER_SETTLE_S later: ``ros-train --record`` holds its trainer (wait_for_start)
    # until then, so the bag has every episode from its first step
    start_service: str = ""
    chunk_interval_s: float = 1.0
    queue_depth: int = 1000


def weights_marker(data: bytes) -> bytes:
    """A PolicyWeights message with its payload left out (format prefixed ``omitted:``)."""
    import numpy as np

    store = typestore()
    msg = store.deserialize_cdr(bytes(data), WEIGHTS_TYPE)
    marker = store.types[WEIGHTS_TYPE](
        header=msg.header,
        version=msg.version,
        format=WEIGHTS_MARKER_PREFIX + msg.format,
        payload=np.zeros(0, dtype=np.uint8),
    )
    return bytes(store.serialize_cdr(marker, WEIGHTS_TYPE))


def _rclpy_class(msgtype: str) -> Any:
    pkg, _, name = ros_type_name(msgtype).split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class Recorder:
    """Subscriptions (raw) of one rclpy node feeding one :class:`BagWriter`."""

    def __init__(self, node: Any, opts: RecordOptions, log: Any = print, on_event: Any = None) -> None:
        from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

        self._qos_types = (QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy)
        self.node = node
        self.opts = opts
        self.log = log
        self.on_event = on_event  # called with each event dict (``matched``)
        if opts.compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}")
        if opts.weights not in WEIGHTS_MODES:
            raise ValueError(f"weights must be one of {WEIGHTS_MODES}")
        self.store = typestore()
        self.writer = BagWriter(
            opts.out,
            max_file_bytes=opts.max_file_bytes,
            compression=opts.compression,
            chunk_interval_s=opts.chunk_interval_s,
        )
        self.writer.set_custom_data("dacsac.weights", opts.weights)
        self.writer.set_custom_data("dacsac.namespaces", json.dumps(opts.namespaces))
        self.writer.open()
        self.specs: dict[str, TopicSpec] = {}
        if not opts.only_topics:
            self.specs = {t.name: t for t in default_topics(opts.namespaces)}
        self.extra = [t if t.startswith("/") else "/" + t for t in opts.topics]
        self.subs: dict[str, tuple[Any, bool]] = {}  # topic -> (subscription, best_effort)
        self.connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.errors: dict[str, str] = {}
        self.matched: dict[str, int] = {}  # topic -> publishers matched, as last reported
        self.closed = False
        # start_service: its client, since when everything is matched, the call in flight, and done
        self._start_client: Any = None
        self._matched_since: float | None = None
        self._start_future: Any = None
        self._start_done = not opts.start_service
        if opts.start_service:
            from std_srvs.srv import Trigger

            self._start_client = node.create_client(Trigger, opts.start_service)
        for name, spec in self.specs.items():
            self._subscribe(name, spec)
        self.timer = node.create_timer(1.0, self._tick)
        self.match_timer = node.create_timer(0.1, self._report_matched)
        self._tick()
        self._report_matched()

    # ---------------------------------------------------------------------------- subscriptions
    def _qos(self, spec: TopicSpec, best_effort: bool) -> Any:
        durability_t, profile_t, reliability_t = self._qos_types
        return profile_t(
            depth=self.opts.queue_depth,
            reliability=reliability_t.BEST_EFFORT if best_effort else reliability_t.RELIABLE,
            durability=durability_t.TRANSIENT_LOCAL if spec.qos == "latched" else durability_t.VOLATILE,
        )

    def _subscribe(self, topic: str, spec: TopicSpec, best_effort: bool = False) -> None:
        try:
            cls = _rclpy_class(spec.msgtype)
            if topic not in self.connections:
                self.connections[topic] = self.writer.add_connection(
                    topic, spec.msgtype, typestore=self.store, offered_qos_profiles=bag_qos(spec.qos)
                )
                self.counts[topic] = 0
        except Exception as exc:  # unknown type (no rclpy class or no definition): say which topic
            self.errors[topic] = f"{spec.msgtype}: {exc}"
            self.log(f"bag_recorder: not recording {topic}: {spec.msgtype} unknown ({exc})")
            return
        old = self.subs.pop(topic, None)
        if old is not None:
            self.node.destroy_subscription(old[0])
        sub = self.node.create_subscription(
            cls,
            topic,
            lambda data, t=topic: self._on_message(t, data),
            self._qos(spec, best_effort),
            raw=True,
        )
        self.subs[topic] = (sub, best_effort)

    def _tick(self) -> None:
        """Subscribe extra topics once they appear; follow best-effort-only publishers."""
        self.writer.maybe_flush()
        graph = dict(self.node.get_topic_names_and_types())
        for topic in self.extra:
            if topic not in self.subs and topic not in self.errors and graph.get(topic):
                spec = TopicSpec(topic, ros_type_name(graph[topic][0]), "reliable")
                self.specs[topic] = spec
                self._subscribe(topic, spec, self._all_best_effort(topic))
        for topic, (_sub, best_effort) in list(self.subs.items()):
            if not best_effort and self._all_best_effort(topic):
                self.log(f"bag_recorder: {topic} has only best-effort publishers; subscribing best effort")
                self._subscribe(topic, self.specs[topic], best_effort=True)

    def _report_matched(self) -> None:
        """A ``matched`` event when a subscription's matched publisher count changed."""
        matched = {topic: int(sub.get_publisher_count()) for topic, (sub, _) in self.subs.items()}
        if matched != self.matched:
            self.matched = matched
            if self.on_event is not None:
                self.on_event({"event": "matched", "publishers": dict(matched)})
        if not self._start_done:
            self._call_start(matched)

    def _call_start(self, matched: dict[str, int]) -> None:
        """Call ``start_service`` WRITER_SETTLE_S after every simulator topic and policy/weights has a
        matched publisher; log its answer."""
        if self._start_future is None:
            now = time.monotonic()
            if unmatched(matched, self.opts.namespaces, ("policy/weights",)):
                self._matched_since = None
            elif self._matched_since is None:
                self._matched_since = now
            elif now - self._matched_since >= WRITER_SETTLE_S and self._start_client.service_is_ready():
                self._start_future = self._start_client.call_async(self._start_client.srv_type.Request())
        elif self._start_future.done():
            self._start_done = True
            try:
                answer = self._start_future.result()
                text = f"success={answer.success} {answer.message}"
            except Exception as exc:  # the service went away mid-call
                text = f"failed: {exc}"
            self.log(f"bag_recorder: every simulator topic matched; called {self.opts.start_service}: {text}")

    def _all_best_effort(self, topic: str) -> bool:
        _, _, reliability_t = self._qos_types
        pubs = self.node.get_publishers_info_by_topic(topic)
        return bool(pubs) and all(p.qos_profile.reliability == reliability_t.BEST_EFFORT for p in pubs)

    # -------------------------------------------------------------------------------- messages
    def _on_message(self, topic: str, data: bytes) -> None:
        if self.closed:
            return
        if self.opts.weights == "marker" and self.specs[topic].msgtype == WEIGHTS_TYPE:
            try:
                data = weights_marker(data)
            except Exception as exc:  # not decodable: keep the raw message rather than lose it
                self.errors[topic] = f"weights marker failed, recorded raw: {exc}"
        self.writer.write(self.connections[topic], time.time_ns(), data)
        self.counts[topic] += 1

    def ready(self) -> dict[str, Any]:
        return {"event": "ready", "out": str(self.opts.out), "topics": sorted(self.subs)}

    def close(self) -> dict[str, Any]:
        """Stop recording and close the bag (metadata.yaml); returns the counts."""
        if self.closed:
            return {}
        self.closed = True
        for sub, _ in self.subs.values():
            self.node.destroy_subscription(sub)
        self.subs.clear()
        self.writer.close()
        return {
            "event": "closed",
            "out": str(self.opts.out),
            "counts": dict(self.counts),
            "files": [f["path"] for f in self.writer.files if f["count"] or len(self.writer.files) == 1],
            "errors": dict(self.errors),
        }


class _Stop:
    """SIGINT / SIGTERM -> a flag the spin loop checks (the bag is closed by the loop, never mid-write)."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum: int, _frame: Any) -> None:
        self.signum = signum


def run(make_options: Any, ros_args: list[str] | None = None, log_to_ros: bool = False) -> dict[str, Any]:
    """Init rclpy, build the node, the options (``make_options(node)``) and the recorder, spin until
    SIGINT / SIGTERM / the duration, close the bag; returns the closing counts ({} if it never opened)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = _Stop()
    stop.install()
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(NODE_NAME)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = None
    result: dict[str, Any] = {}
    try:
        opts = make_options(node)
        log = (
            (lambda text: node.get_logger().warning(text))
            if log_to_ros
            else (lambda text: print(text, file=sys.stderr, flush=True))
        )
        recorder = Recorder(
            node, opts, log=log, on_event=lambda ev: print(RECORDER_PREFIX + json.dumps(ev), flush=True)
        )
        print(RECORDER_PREFIX + json.dumps(recorder.ready()), flush=True)
        started = time.monotonic()
        while stop.signum is None and rclpy.ok():
            if opts.duration_s and time.monotonic() - started >= opts.duration_s:
                break
            executor.spin_once(timeout_sec=0.1)
    finally:
        if recorder is not None:
            result = recorder.close()
            print(RECORDER_PREFIX + json.dumps(result), flush=True)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return result


def record(opts: RecordOptions) -> dict[str, Any]:
    """Record with ``opts`` in this process (``dacsac record``)."""
    return run(lambda _node: opts)


# ------------------------------------------------------------------------------ the ROS 2 node
def _parameters() -> Any:
    """The recorder's ROS parameters (dacsac_ros.params table: name -> default, description, descriptor
    extras, read-only), all read-only: the bag is opened with them."""
    from dacsac_ros.params import float_range, int_range

    return {
        "out": ("", "bag folder to create (must not exist)", {}, True),
        "namespaces": ([""], "simulator namespaces whose default topics are recorded", {}, True),
        "topics": ([""], "extra absolute topics (type taken from the graph)", {}, True),
        "duration": (0.0, "stop after this many seconds (0 = until SIGINT / SIGTERM)",
                     float_range(0.0, 10.0**9), True),
        "max_file_bytes": (0, "split files at this size (0 = one file)", int_range(0, 2**62), True),
        "compression": ("none", "none | zstd (MCAP chunk compression)", {}, True),
        "weights": ("marker", "marker (policy/weights without payload) | full", {}, True),
        "chunk_interval": (1.0, "write a chunk and flush at least this often (s)",
                           float_range(0.01, 3600.0), True),
        "start_service": ("", "std_srvs/Trigger to call once every simulator topic has a matched publisher "
                          "(a trainer_node with wait_for_start; empty = none)", {}, True),
    }


def options_from_node(node: Any) -> RecordOptions:
    from dacsac_ros.params import declare_parameters

    p = declare_parameters(node, _parameters())
    if not p["out"]:
        raise ValueError("parameter out (the bag folder) is required")
    return RecordOptions(
        out=Path(p["out"]),
        namespaces=[str(n) for n in p["namespaces"]] or [""],
        topics=[t for t in p["topics"] if t],
        duration_s=float(p["duration"]),
        max_file_bytes=int(p["max_file_bytes"]),
        compression=str(p["compression"]),
        weights=str(p["weights"]),
        chunk_interval_s=float(p["chunk_interval"]),
        start_service=str(p["start_service"]),
    )


def node_main(args: list[str] | None = None) -> int:
    """``bag_recorder`` executable: the recorder with its options as ROS parameters (exit 2 if invalid)."""
    from rclpy.exceptions import ParameterException

    try:
        result = run(options_from_node, args if args is not None else sys.argv, log_to_ros=True)
    except (ValueError, OSError, ParameterException) as exc:
        print(f"bag_recorder: {exc}", file=sys.stderr)
        return 2
    return 0 if result else 1


# ------------------------------------------------------------------------------ dacsac record
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, help="bag folder to create (must not exist)")
    parser.add_argument("--ns", nargs="+", default=[""], help="simulator namespaces (default: the root)")
    parser.add_argument("--topics", nargs="+", default=[], help="extra absolute topics to record")
    parser.add_argument("--only-topics", action="store_true", help="record only --topics, not the defaults")
    parser.add_argument("--duration", type=float, default=0.0, help="seconds (default: until Ctrl-C)")
    parser.add_argument("--max-file-mb", type=float, default=0.0, help="split files at this size (MB)")
    parser.add_argument("--compression", choices=COMPRESSIONS, default="none", help="MCAP chunk compression")
    parser.add_argument(
        "--weights",
        choices=WEIGHTS_MODES,
        default="marker",
        help="policy/weights: marker (version, no payload; default) or full",
    )
    parser.add_argument(
        "--chunk-interval",
        type=float,
        default=1.0,
        help="write a chunk at least this often (s): what a SIGKILL may lose",
    )


def main(args: argparse.Namespace) -> int:
    opts = RecordOptions(
        out=args.out,
        namespaces=list(args.ns),
        topics=list(args.topics),
        only_topics=bool(args.only_topics),
        duration_s=float(args.duration),
        max_file_bytes=int(args.max_file_mb * 1e6),
        compression=args.compression,
        weights=args.weights,
        chunk_interval_s=float(args.chunk_interval),
    )
    if opts.out.exists():
        print(f"record: {opts.out} exists already; not overwriting", file=sys.stderr)
        return 2
    result = record(opts)
    counts = result.get("counts", {})
    print(
        f"record: {sum(counts.values())} messages on {sum(1 for c in counts.values() if c)} topics "
        f"into {opts.out}",
        file=sys.stderr,
    )
    return 0 if result else 1
