"""Message types of dacsac bags: a rosbags typestore and the default topic table (ROS-free).

The typestore is rosbags' ROS 2 Jazzy store plus ``dacsac_interfaces`` (StepInfo, PolicyWeights),
registered from the package's own ``.msg`` files, so bags carry the same definitions and RIHS01 hashes
as ``ros2 bag record`` on a normal install would write.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

INTERFACES_PACKAGE = "dacsac_interfaces"
_MSG_DIR_CANDIDATES = (
    Path(__file__).resolve().parents[3] / INTERFACES_PACKAGE / "msg",  # source tree
)


@dataclass(frozen=True)
class TopicSpec:
    """A topic the recorder knows: relative name (per namespace) or absolute, type, QoS role."""

    name: str
    msgtype: str  # rosbags spelling: pkg/msg/Name
    qos: str = "reliable"  # reliable | latched | default


# Relative topics recorded in every namespace, and the absolute ones recorded once.
NS_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("depth/image", "sensor_msgs/msg/Image"),
    TopicSpec("depth/camera_info", "sensor_msgs/msg/CameraInfo"),
    TopicSpec("odom", "nav_msgs/msg/Odometry"),
    TopicSpec("goal", "geometry_msgs/msg/PoseStamped", "latched"),
    TopicSpec("cmd_vel", "geometry_msgs/msg/TwistStamped"),
    TopicSpec("step_info", "dacsac_interfaces/msg/StepInfo"),
    TopicSpec("policy/weights", "dacsac_interfaces/msg/PolicyWeights", "latched"),
)
GLOBAL_TOPICS: tuple[TopicSpec, ...] = (TopicSpec("/clock", "rosgraph_msgs/msg/Clock", "default"),)
# Topics (per namespace) whose publishers a recorder must have matched before a driver makes the simulator
# step: what is published before the match is not in the bag (discovery is slow on a busy host).
RECORDED_BEFORE_START = ("depth/image", "odom", "step_info", "goal", "cmd_vel")
# s between the recorder's (reader's) match and the first step: each publisher (writer) matches in the
# same discovery exchange a little later and sends to the recorder only from then on (a bag once missed
# the first 4 steps, about 40 ms)
WRITER_SETTLE_S = 1.0
WEIGHTS_TYPE = "dacsac_interfaces/msg/PolicyWeights"
WEIGHTS_MARKER_PREFIX = "omitted:"  # format of a recorded weights marker: payload left out


def ns_prefix(ns: str) -> str:
    ns = ns.strip("/")
    return f"/{ns}/" if ns else "/"


def unmatched(matched: dict[str, int], namespaces: list[str] | tuple[str, ...], extra: tuple[str, ...] = ()
              ) -> list[str]:
    """The RECORDED_BEFORE_START topics (and ``extra``) of these namespaces on which ``matched`` (a
    recorder's publisher count per absolute topic) shows no publisher yet."""
    need = [ns_prefix(ns) + t for ns in namespaces for t in (*RECORDED_BEFORE_START, *extra)]
    return [t for t in need if matched.get(t, 0) < 1]


def default_topics(namespaces: list[str] | tuple[str, ...]) -> list[TopicSpec]:
    """The absolute topics recorded for these simulator namespaces ("" = the root namespace)."""
    out = [
        TopicSpec(ns_prefix(ns) + t.name, t.msgtype, t.qos) for ns in (namespaces or [""]) for t in NS_TOPICS
    ]
    return out + list(GLOBAL_TOPICS)


def split_topic(topic: str) -> tuple[str, str]:
    """'/sim0/depth/image' -> ('sim0', 'depth/image'), '/odom' -> ('', 'odom'), by the known names."""
    name = topic.strip("/")
    for spec in NS_TOPICS:
        if name == spec.name:
            return "", spec.name
        if name.endswith("/" + spec.name):
            return name[: -len(spec.name) - 1], spec.name
    return "", name


def _msg_dirs() -> list[Path]:
    dirs = [d for d in _MSG_DIR_CANDIDATES if d.is_dir()]
    try:  # an installed workspace (or an apt install) has them under share/
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory(INTERFACES_PACKAGE)) / "msg")
    except Exception:  # not on the ament index: the source tree suffices
        pass
    return [d for d in dirs if d.is_dir()]


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """rosbags Typestore: ROS 2 Jazzy plus dacsac_interfaces/msg/* (from their .msg files)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    dirs = _msg_dirs()
    if not dirs:
        raise FileNotFoundError(f"{INTERFACES_PACKAGE}/msg/*.msg not found (source tree or ament index)")
    types: dict[str, Any] = {}
    for path in sorted(dirs[0].glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{INTERFACES_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def ros_type_name(msgtype: str) -> str:
    """'sensor_msgs/msg/Image' (rosbags and rosbag2 spelling) for any of pkg/msg/Name or pkg/Name."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else msgtype


def bag_qos(role: str) -> list[Any]:
    """offered_qos_profiles for a bag connection (what ``ros2 bag play`` publishes with): reliable,
    keep last 10; latched topics transient local, depth 1."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    latched = role == "latched"
    zero = QosTime(0, 0)
    return [
        Qos(
            QosHistory.KEEP_LAST,
            1 if latched else 10,
            QosReliability.RELIABLE,
            QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
            zero,
            zero,
            QosLiveliness.AUTOMATIC,
            zero,
            False,
        )
    ]


def role_of(topic: str) -> str:
    """QoS role of an absolute topic by its known relative name (unknown topics: reliable)."""
    _, rel = split_topic(topic)
    for spec in (*NS_TOPICS, *GLOBAL_TOPICS):
        if spec.name.strip("/") == rel:
            return spec.qos
    return "reliable"
