"""Raw reading of dacsac bags (rosbag2 folders of MCAP files), tolerant file by file.

A bag folder with or without ``metadata.yaml`` (then every ``*.mcap`` in it, in split order), or one
``.mcap`` file. Records are read sequentially with the ``mcap`` library's stream reader, so a file
without its summary (a killed recorder) is read up to its last whole chunk. Messages are decoded with
rosbags' typestore; a type the store does not know is registered from the definition the file carries.
Every problem (a truncated, corrupt or empty file, an undecodable message, an unknown type, stamps that
go backwards) is counted in :class:`BagReport` with the file and the topic it concerns; whatever is
readable is still used. Episodes are rebuilt from these messages by bags/reader.py.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dacsac_ros.stamps import NS_PER_S

from dacsac_trainer.bags.types import typestore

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
        return max(0, self.last_time - self.first_time) / NS_PER_S if self.counts else 0.0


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
