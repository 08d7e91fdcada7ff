"""Writing bags: serialized messages into a new rosbag2 folder of MCAP files, split by size or
duration, with chunks closed at least every :attr:`BagWriter.flush_period_s`::

    with BagWriter(Path("bags/run1"), compression="zstd", max_file_duration_s=60.0) as bag:
        bag.write("/machine/odom", "nav_msgs/msg/Odometry", t_ns, cdr_bytes)

MCAP is written with the ``mcap`` library; :meth:`BagWriter.flush` closes the pending chunk and
pushes it to the operating system, so a writer killed without warning loses at most that much
and ``excavator-bag recover`` makes the rest readable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos

from excavator_bags.format import COMPRESSIONS, BagError, dump_qos_text, metadata, qos, typestore, write_metadata
from excavator_bags.scene import Scene
from excavator_common import topics

CHUNK_BYTES = 1 << 20


@dataclass
class _FileStats:
    path: str
    start_ns: int = 2**63 - 1
    end_ns: int = 0
    count: int = 0

    def add(self, t_ns: int) -> None:
        self.start_ns = min(self.start_ns, t_ns)
        self.end_ns = max(self.end_ns, t_ns)
        self.count += 1


@dataclass
class _Topic:
    name: str
    msgtype: str
    offered_qos: list[Qos]
    digest: str = ""
    count: int = 0
    schema_id: int = 0
    file_counts: dict[int, int] = field(default_factory=dict)


class BagWriter:
    """Writes serialized (CDR) messages to a new rosbag2 folder, split by size or duration.

    ``compression``: ``none`` or ``zstd`` (MCAP chunk compression, which every MCAP reader
    decodes). ``max_file_bytes`` / ``max_file_duration_s`` > 0 start a new file once the current
    one reaches that size [bytes] or span [s] (as ``ros2 bag record --max-bag-size/-duration``).
    ``scene``: also write the 3D scene derived from the messages (:mod:`excavator_bags.scene`).
    """

    flush_period_s = 0.5

    def __init__(self, path: Path, *, compression: str = "none", max_file_bytes: int = 0,
                 max_file_duration_s: float = 0.0, name: str | None = None, scene: Scene | None = None) -> None:
        self.path = Path(path)
        self.name = name or self.path.name          # files are <name>_<i>.mcap
        if self.path.exists():
            raise BagError(f"bag {self.path} already exists; choose another name or remove it")
        if compression not in COMPRESSIONS:
            raise BagError(f"unknown compression {compression!r}; choose one of {list(COMPRESSIONS)}")
        if max_file_bytes < 0 or not (math.isfinite(max_file_duration_s) and max_file_duration_s >= 0.0):
            raise BagError("split limits must be >= 0 (0 = no split)")
        self.compression = compression
        self.max_file_bytes = max_file_bytes
        self.max_file_duration_ns = round(max_file_duration_s * 1e9)
        self._topics: dict[str, _Topic] = {}
        self._files: list[_FileStats] = []
        self._stream: IO[bytes] | None = None
        self._mcap: Writer | None = None
        self._channels: dict[str, int] = {}
        self._bytes = 0
        self.scene = scene

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {name: t.count for name, t in self._topics.items()}

    def has_topic(self, name: str) -> bool:
        """Whether ``name`` has a channel in the bag (it has been added or written to)."""
        return name in self._topics

    @property
    def files(self) -> list[Path]:
        """The bag's MCAP files so far (the last one is still being written)."""
        return [self.path / f.path for f in self._files]

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc.strerror}") from exc
        self._start_file()

    def _start_file(self) -> None:
        name = f"{self.name}_{len(self._files)}.mcap"
        self._stream = (self.path / name).open("xb")
        self._mcap = Writer(self._stream, chunk_size=CHUNK_BYTES,
                            compression=CompressionType.ZSTD if self.compression == "zstd" else CompressionType.NONE)
        self._mcap.start(profile="ros2", library="excavator-teleop")
        self._files.append(_FileStats(name))
        self._channels = {}
        self._bytes = 0
        for topic in self._topics.values():
            self._connect(topic)

    def _connect(self, topic: _Topic) -> None:
        assert self._mcap is not None
        text, _ = typestore().generate_msgdef(topic.msgtype, ros_version=2)
        topic.digest = typestore().hash_rihs01(topic.msgtype)
        topic.schema_id = self._mcap.register_schema(topic.msgtype, "ros2msg", text.encode())
        self._channels[topic.name] = self._mcap.register_channel(
            topic.name, "cdr", topic.schema_id, {"offered_qos_profiles": dump_qos_text(topic.offered_qos)})

    def _finish_file(self) -> None:
        """Close the current file: its summary, and the per-file metadata record rosbag2 writes."""
        assert self._mcap is not None and self._stream is not None
        index = len(self._files) - 1
        current = self._files[index]
        topics = [_Topic(t.name, t.msgtype, t.offered_qos, t.digest, t.file_counts.get(index, 0))
                  for t in self._topics.values()]
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(metadata(
            [(current.path, current.start_ns, current.end_ns, current.count)], topics, self.compression),
            sort_keys=False)})
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._stream.close()
        self._mcap = self._stream = None

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Declare a topic (done implicitly by :meth:`write` with a default QoS)."""
        if topic in self._topics:
            return
        if msgtype not in typestore().types:
            raise BagError(f"message type {msgtype} of {topic} has no known definition; it cannot be recorded")
        entry = _Topic(topic, msgtype, list(offered_qos) or [qos()])
        self._topics[topic] = entry
        self._connect(entry)

    def write(self, topic: str, msgtype: str, t_ns: int, data: bytes, value: Any = None) -> None:
        """Write one serialized message received (or produced) at ``t_ns`` (and what the scene
        derives from it; ``value``: the message's decoded value when the caller has it, which
        saves the scene decoding it again)."""
        self._write(topic, msgtype, t_ns, data)
        if self.scene is not None:
            for derived, derived_type, derived_t_ns, derived_data in self.scene.derive(topic, t_ns, data, value):
                if derived not in self._topics:
                    self.add_topic(derived, derived_type, [qos(transient_local=derived in topics.LATCHED_TOPICS)])
                self._write(derived, derived_type, derived_t_ns, derived_data)

    def _write(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        if topic not in self._topics:
            self.add_topic(topic, msgtype)
        current = self._files[-1]
        if current.count and ((self.max_file_bytes and self._bytes >= self.max_file_bytes) or
                              (self.max_file_duration_ns and t_ns - current.start_ns >= self.max_file_duration_ns)):
            self._finish_file()
            self._start_file()
            current = self._files[-1]
        assert self._mcap is not None
        entry = self._topics[topic]
        self._mcap.add_message(self._channels[topic], log_time=t_ns, data=data, publish_time=t_ns,
                               sequence=entry.count)
        entry.count += 1
        index = len(self._files) - 1
        entry.file_counts[index] = entry.file_counts.get(index, 0) + 1
        current.add(t_ns)
        self._bytes += len(data) + 31           # MCAP message record overhead

    def flush(self) -> None:
        """Close the pending chunk and push it to the operating system (crash tolerance)."""
        if self._mcap is not None:
            self._mcap.flush()  # type: ignore[no-untyped-call]

    def close(self) -> None:
        """Finish the last file and write ``metadata.yaml``."""
        if self._mcap is None:
            return
        self._finish_file()
        write_metadata(self.path, [(f.path, f.start_ns, f.end_ns, f.count) for f in self._files],
                       list(self._topics.values()), self.compression)
