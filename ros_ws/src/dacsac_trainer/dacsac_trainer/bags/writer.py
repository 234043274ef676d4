"""rosbag2 writer with MCAP storage: rosbags' ``Writer`` plus size splits and crash-safe chunking.

:class:`BagWriter` is ``rosbags.rosbag2.Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)``
with three additions, none of which touches the file format (rosbags writes every record):

- **splits**: when the current file passes ``max_file_bytes`` it is closed (summary, index, footer) and
  the next one opened in the same folder: ``<bag>_0.mcap``, ``<bag>_1.mcap``, ... as ``ros2 bag record
  --max-bag-size`` names them; ``metadata.yaml`` lists every file with its own start, duration and count;
- **compression**: ``compression="zstd"`` compresses every MCAP chunk (storage-level, the rosbag2 MCAP
  plugin's ``zstd`` preset; ``metadata.yaml`` then says no file or message compression, as ros2 does);
- **chunks on time**: a chunk is written and the file flushed every ``chunk_interval_s`` (and at 1 MiB),
  so a recorder killed with SIGKILL leaves files readable up to their last chunk
  (``dacsac bag reindex`` rebuilds the summary and ``metadata.yaml``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from ruamel.yaml import YAML

COMPRESSIONS = ("none", "zstd")


class BagWriter(Writer):
    """A rosbag2 bag (folder) of MCAP files; use as a context manager or ``open()`` / ``close()``."""

    def __init__(
        self,
        path: str | Path,
        *,
        max_file_bytes: int = 0,
        compression: str = "none",
        chunk_interval_s: float = 1.0,
    ) -> None:
        super().__init__(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if compression == "zstd":
            self.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.max_file_bytes = int(max_file_bytes)
        self.chunk_interval_s = float(chunk_interval_s)
        self.files: list[dict[str, Any]] = []  # closed and current files: path, start, end, count
        self._last_chunk = time.monotonic()

    # ------------------------------------------------------------------------------------ files
    def _name(self, index: int) -> str:
        return f"{self.path.name}_{index}.mcap"

    def _adopt_storage(self) -> None:
        """rosbags names its file <bag>/<bag>.mcap; rename it (open, so writing goes on) to <bag>_N.mcap."""
        assert self.storage is not None
        target = self.path / self._name(len(self.files))
        os.replace(self.storage.path, target)
        self.storage.path = target
        self.files.append({"path": target.name, "start": 2**63 - 1, "end": 0, "count": 0})

    def open(self) -> None:
        super().open()
        self._adopt_storage()

    def _split(self) -> None:
        """Close the current file (complete MCAP with summary) and continue in a new one."""
        assert self.storage is not None
        old = self.storage
        old.close(self.version, f"split file {len(self.files) - 1} of bag {self.path.name}")
        self.storage = self.STORAGE_PLUGINS[self.storage_plugin](self.path, self.compression_mode)
        for msgtype in sorted(self.added_types):  # every file carries its own schemas and channels
            conn = next(c for c in self.connections if c.msgtype == msgtype)
            self.storage.add_msgtype(conn)
        for conn in self.connections:
            self.storage.add_connection(conn, _qos_text(self, conn))
        self._adopt_storage()

    # ------------------------------------------------------------------------------------ write
    def write(self, connection: Any, timestamp: int, data: bytes | memoryview) -> None:
        super().write(connection, timestamp, data)
        f = self.files[-1]
        f["start"], f["end"] = min(f["start"], timestamp), max(f["end"], timestamp)
        f["count"] += 1
        self.maybe_flush()
        if self.max_file_bytes and self.storage is not None and self._file_bytes() >= self.max_file_bytes:
            self._split()

    def _file_bytes(self) -> int:
        s = self.storage
        return int(s.bio.tell()) + int(s.chunk.bio.tell())

    def maybe_flush(self, force: bool = False) -> bool:
        """Write the pending chunk and flush the file when ``chunk_interval_s`` has passed (or ``force``)."""
        s = self.storage
        if s is None or not s.chunk.bio.tell():
            return False
        if not force and time.monotonic() - self._last_chunk < self.chunk_interval_s:
            return False
        s.close_chunk()
        s.bio.flush()
        self._last_chunk = time.monotonic()
        return True

    def close(self) -> None:
        """Close the last file and write metadata.yaml listing every file of the bag."""
        super().close()
        yaml = YAML(typ="safe")
        yaml.default_flow_style = False
        meta = yaml.load(self.metapath.read_text())
        info = meta["rosbag2_bagfile_information"]
        files = [f for f in self.files if f["count"] or len(self.files) == 1]
        info["relative_file_paths"] = [f["path"] for f in files]
        info["files"] = [
            {
                "path": f["path"],
                "starting_time": {"nanoseconds_since_epoch": f["start"] if f["count"] else 0},
                "duration": {"nanoseconds": max(0, f["end"] - f["start"]) if f["count"] else 0},
                "message_count": f["count"],
            }
            for f in files
        ]
        for f in self.files:
            if f not in files:  # an empty file opened by the last split
                (self.path / f["path"]).unlink(missing_ok=True)
        tmp = self.metapath.with_suffix(".yaml.tmp")
        with tmp.open("w") as fh:
            yaml.dump(meta, fh)
        tmp.replace(self.metapath)


def _qos_text(writer: Writer, conn: Any) -> str:
    """The connection's offered QoS profiles as rosbags serialises them into MCAP channel metadata."""
    from io import StringIO

    from rosbags.rosbag2.metadata import dump_qos_v9

    dumped = dump_qos_v9(list(conn.ext.offered_qos_profiles))
    if isinstance(dumped, str):
        return dumped
    stream = StringIO()
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    yaml.dump(dumped, stream)
    return stream.getvalue().strip()
