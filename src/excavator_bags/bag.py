"""rosbag2 bags (MCAP storage, metadata version 9): writing, reading and salvage.

A bag is a folder with ``metadata.yaml`` and one or more MCAP files ``<name>_<i>.mcap``, the
layout ``ros2 bag record`` produces, so rosbag2, Foxglove, PlotJuggler and the ``mcap`` and
``rosbags`` libraries open it. Writing::

    with BagWriter(Path("bags/run1"), compression="zstd", max_file_duration_s=60.0) as bag:
        bag.write("/machine/odom", "nav_msgs/msg/Odometry", t_ns, cdr_bytes)

Reading (any bag folder, or a bare ``.mcap`` written by another tool)::

    reader = BagReader(Path("bags/run1"))
    for topic, t_ns, msg in reader.decoded({"/machine/odom"}):
        ...
    reader.problems   # what could not be read, one line each; what could be read was

MCAP files are written in chunks closed at least every :attr:`BagWriter.flush_period_s`
(by :meth:`BagWriter.flush`), so a writer killed without warning loses at most that much;
:func:`recover` rebuilds valid files and ``metadata.yaml`` from whatever was written.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Iterable, Iterator, Sequence

import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

_TYPESTORE: Typestore | None = None
COMPRESSIONS = ("none", "zstd")
METADATA = "metadata.yaml"


def typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions (plus any registered from bags) for schemas and decoding."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


class BagError(RuntimeError):
    """A bag cannot be created, written or read; the message names the bag and the cause."""


_NEVER = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)


def qos(*, reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """A rosbag2 ``offered_qos_profiles`` entry."""
    return Qos(history=QosHistory.KEEP_LAST, depth=depth,
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               deadline=_NEVER, lifespan=_NEVER, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=_NEVER, avoid_ros_namespace_conventions=False)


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


class BagWriter:
    """Writes serialized (CDR) messages to a new rosbag2 folder, split by size or duration.

    ``compression``: ``none`` or ``zstd`` (MCAP chunk compression, which every MCAP reader
    decodes). ``max_file_bytes`` / ``max_file_duration_s`` > 0 start a new file once the current
    one reaches that size [bytes] or span [s] (as ``ros2 bag record --max-bag-size/-duration``).
    """

    flush_period_s = 0.5

    def __init__(self, path: Path, *, compression: str = "none", max_file_bytes: int = 0,
                 max_file_duration_s: float = 0.0, name: str | None = None) -> None:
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
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._bytes = 0

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {name: t.count for name, t in self._topics.items()}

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
        stem = f"{self.name}_{len(self._files)}"
        self._writer = Writer(self.path / stem, version=9, storage_plugin=StoragePlugin.MCAP)
        if self.compression == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._files.append(_FileStats(f"{stem}.mcap"))
        self._connections = {}
        self._bytes = 0
        for topic in self._topics.values():
            self._connect(topic)

    def _connect(self, topic: _Topic) -> None:
        assert self._writer is not None
        connection = self._writer.add_connection(topic.name, topic.msgtype, typestore=typestore(),
                                                 offered_qos_profiles=topic.offered_qos)
        topic.digest = connection.digest
        self._connections[topic.name] = connection

    def _finish_file(self) -> None:
        """Close the current file and move it from its writing folder into the bag folder."""
        assert self._writer is not None
        self._writer.close()
        self._writer = None
        stem = self._files[-1].path.removesuffix(".mcap")
        (self.path / stem / f"{stem}.mcap").replace(self.path / f"{stem}.mcap")
        shutil.rmtree(self.path / stem)

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Declare a topic (done implicitly by :meth:`write` with a default QoS)."""
        if topic in self._topics:
            return
        if msgtype not in typestore().types:
            raise BagError(f"message type {msgtype} of {topic} has no known definition; it cannot be recorded")
        entry = _Topic(topic, msgtype, list(offered_qos) or [qos()])
        self._topics[topic] = entry
        self._connect(entry)

    def write(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Write one serialized message received (or produced) at ``t_ns``."""
        if topic not in self._topics:
            self.add_topic(topic, msgtype)
        current = self._files[-1]
        if current.count and ((self.max_file_bytes and self._bytes >= self.max_file_bytes) or
                              (self.max_file_duration_ns and t_ns - current.start_ns >= self.max_file_duration_ns)):
            self._finish_file()
            self._start_file()
            current = self._files[-1]
        assert self._writer is not None
        self._writer.write(self._connections[topic], t_ns, data)
        self._topics[topic].count += 1
        current.add(t_ns)
        self._bytes += len(data) + 31           # MCAP message record overhead

    def flush(self) -> None:
        """Close the pending chunk and push it to the operating system (crash tolerance)."""
        if self._writer is not None and self._writer.storage is not None:
            storage = self._writer.storage
            if storage.chunk.bio.tell():     # type: ignore[attr-defined]
                storage.close_chunk()        # type: ignore[attr-defined]
            storage.bio.flush()              # type: ignore[attr-defined]

    def close(self) -> None:
        """Finish the last file and write ``metadata.yaml``."""
        if self._writer is None:
            return
        self._finish_file()
        write_metadata(self.path, [(f.path, f.start_ns, f.end_ns, f.count) for f in self._files],
                       list(self._topics.values()), self.compression)


def write_metadata(path: Path, files: Sequence[tuple[str, int, int, int]], topics: Iterable[Any],
                   compression: str = "none") -> None:
    """``metadata.yaml`` (rosbag2 version 9) for files (name, start, end, count) and topics
    (objects with ``name``, ``msgtype``, ``offered_qos``, ``digest``, ``count``)."""
    used = [f for f in files if f[3]]
    start = min((f[1] for f in used), default=0)
    end = max((f[2] for f in used), default=0)
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [f[0] for f in files],
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f[3] for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": dump_qos_v9(list(t.offered_qos)),
                                "type_description_hash": t.digest},
             "message_count": t.count} for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": s if n else 0},
                   "duration": {"nanoseconds": max(0, e - s) if n else 0}, "message_count": n}
                  for name, s, e, n in files],
        "custom_data": {"storage_compression": compression},
        "ros_distro": "jazzy",
    }
    tmp = path / f"{METADATA}.tmp"
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    tmp.replace(path / METADATA)


# -- reading -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RawMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int = 0
    offered_qos: list[Qos] = field(default_factory=list)
    digest: str = ""


@dataclass
class BagInfo:
    """What ``ros2 bag info`` shows, from ``metadata.yaml`` or, without one, from the files."""

    path: Path
    files: list[Path]
    start_ns: int
    end_ns: int
    message_count: int
    topics: list[TopicInfo]
    storage_compression: str
    from_metadata: bool

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def format(self) -> str:
        def stamp(t_ns: int) -> str:
            return time.strftime("%b %d %Y %H:%M:%S", time.localtime(t_ns / 1e9)) + f".{t_ns % 10**9:09d} ({t_ns / 1e9:.9f})"
        size = sum(f.stat().st_size for f in self.files if f.exists())
        lines = [f"Files:             {', '.join(f.name for f in self.files)}",
                 f"Bag size:          {size / 2**20:.1f} MiB",
                 "Storage id:        mcap" + (f" ({self.storage_compression} chunks)"
                                                 if self.storage_compression not in ("", "none") else ""),
                 f"Duration:          {self.duration_s:.3f} s",
                 f"Start:             {stamp(self.start_ns)}",
                 f"End:               {stamp(self.end_ns)}",
                 f"Messages:          {self.message_count}"]
        width = max((len(t.name) for t in self.topics), default=0)
        for i, t in enumerate(sorted(self.topics, key=lambda t: t.name)):
            rate = t.count / self.duration_s if self.duration_s > 0 else 0.0
            lines.append(f"{'Topic information: ' if i == 0 else ' ' * 19}Topic: {t.name:{width}s} | "
                         f"Type: {t.msgtype} | Count: {t.count} | Rate: {rate:.2f} Hz | Serialization: cdr")
        if not self.from_metadata:
            lines.append("(no usable metadata.yaml: figures read from the MCAP files)")
        return "\n".join(lines)


def _register_schema(name: str, text: str) -> None:
    """Add a ``ros2msg`` schema (main definition plus ``MSG:`` dependencies) to the typestore."""
    store = typestore()
    if name in store.types:
        return
    types: dict[str, Any] = {}
    current, body = name, []
    for line in text.splitlines() + ["=" * 80]:
        if line.startswith("=" * 10):
            types.update(get_types_from_msg("\n".join(body), current))
            body = []
        elif line.startswith("MSG: "):
            current = line[5:].strip()
            if "/msg/" not in current:
                current = current.replace("/", "/msg/", 1)
        else:
            body.append(line)
    store.register({k: v for k, v in types.items() if k not in store.types})


class BagReader:
    """Reads a bag folder (or a bare ``.mcap`` file) with the ``mcap`` library, file by file.

    Nothing here raises on damage inside the data: a truncated or corrupt file yields every
    message before the damage and adds a line to :attr:`problems`; a missing or unreadable
    ``metadata.yaml`` falls back to the files themselves (also noted in :attr:`problems`).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.problems: list[str] = []
        self.metadata: dict[str, Any] | None = None
        if not self.path.exists():
            raise BagError(f"bag {self.path} does not exist")
        if self.path.is_file():
            if self.path.suffix != ".mcap":
                raise BagError(f"{self.path} is neither a bag folder nor an .mcap file")
            self.files = [self.path]
            return
        meta = self.path / METADATA
        if meta.exists():
            try:
                loaded = yaml.safe_load(meta.read_text())
                self.metadata = loaded["rosbag2_bagfile_information"]
                self.files = [self.path / name for name in self.metadata["relative_file_paths"]]
            except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError) as exc:
                self.problems.append(f"{meta} is corrupt ({type(exc).__name__}); reading the MCAP files directly "
                                     f"(run `excavator-bag recover {self.path}` to rewrite it)")
                self.metadata = None
        else:
            self.problems.append(f"{meta} is missing; reading the MCAP files directly "
                                 f"(run `excavator-bag recover {self.path}` to rebuild it)")
        if self.metadata is None:             # finished files, then one still in its writing folder
            self.files = sorted(self.path.glob("*.mcap")) + sorted(
                f for f in self.path.glob("*/*.mcap") if not f.parent.name.startswith("damaged-"))
        missing = [f for f in self.files if not f.exists()]
        if missing:
            self.problems.append(f"{', '.join(map(str, missing))} listed in {meta} but missing")
            self.files = [f for f in self.files if f.exists()]
        if not self.files:
            raise BagError(f"bag {self.path} has no MCAP files")

    def _records(self, file: Path) -> Iterator[Any]:
        """Every record of a file in file order, up to the first damage."""
        try:
            with file.open("rb") as stream:
                yield from StreamReader(stream, skip_magic=False).records
        except Exception as exc:  # noqa: BLE001 - any damage ends the file, not the reading
            self.problems.append(f"{file}: {_describe(exc)}; the messages before it were read")

    def _file_messages(self, file: Path, topics: set[str] | None) -> Iterator[RawMessage]:
        with file.open("rb") as stream:
            try:
                reader = make_reader(stream)
                summary = reader.get_summary()
            except Exception:  # noqa: BLE001 - no usable summary: read the records in order
                summary = None
            if summary is not None:           # complete file: indexed, in log-time order
                try:
                    for schema, channel, message in reader.iter_messages(
                            topics=None if topics is None else list(topics), log_time_order=True):
                        yield RawMessage(channel.topic, schema.name if schema else "", message.log_time,
                                         bytes(message.data))
                except Exception as exc:  # noqa: BLE001 - damage inside a chunk
                    self.problems.append(f"{file}: {_describe(exc)}; the messages before it were read")
                return
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for record in self._records(file):       # unfinished file: as written
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None or (topics is not None and channel.topic not in topics):
                    continue
                schema = schemas.get(channel.schema_id)
                yield RawMessage(channel.topic, schema.name if schema else "", record.log_time, bytes(record.data))

    def messages(self, topics: set[str] | None = None) -> Iterator[RawMessage]:
        """Every readable message, file by file (log-time order within a complete file)."""
        for file in self.files:
            yield from self._file_messages(file, topics)

    def schemas(self) -> dict[str, tuple[str, list[Qos]]]:
        """Per topic: (type, offered QoS) from the files' channel records."""
        out: dict[str, tuple[str, list[Qos]]] = {}
        for file in self.files:
            schemas: dict[int, Schema] = {}
            for record in self._records(file):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                    try:
                        _register_schema(record.name, record.data.decode())
                    except Exception as exc:  # noqa: BLE001 - a schema we cannot parse
                        self.problems.append(f"{file}: schema {record.name} cannot be parsed ({_describe(exc)})")
                elif isinstance(record, Channel) and record.topic not in out:
                    schema = schemas.get(record.schema_id)
                    offered = record.metadata.get("offered_qos_profiles", "")
                    try:
                        profiles = parse_qos(yaml.safe_load(offered) or []) if offered else []
                    except Exception:  # noqa: BLE001 - a foreign QoS format: keep the topic
                        profiles = []
                    out[record.topic] = (schema.name if schema else "", profiles)
                elif isinstance(record, Message):
                    continue
        return out

    def decoded(self, topics: set[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time [ns], message) for every message whose type can be decoded."""
        store = typestore()
        undecodable: dict[str, int] = {}
        registered = False
        for raw in self.messages(topics):
            if raw.msgtype not in store.types and not registered:
                self.schemas()
                registered = True
            try:
                msg = store.deserialize_cdr(raw.data, raw.msgtype)
            except Exception:  # noqa: BLE001 - unknown type or bad bytes: count, keep going
                undecodable[raw.topic] = undecodable.get(raw.topic, 0) + 1
                continue
            yield raw.topic, raw.log_time_ns, msg
        for topic, n in undecodable.items():
            self.problems.append(f"{topic}: {n} message(s) could not be decoded (unknown type or malformed data)")

    def check_files(self) -> None:
        """Note every file without a readable MCAP summary (cut short, or its writer died)."""
        for file in self.files:
            try:
                with file.open("rb") as stream:
                    complete = make_reader(stream).get_summary() is not None
            except Exception:  # noqa: BLE001 - any damage at the end of the file
                complete = False
            if not complete:
                self.problems.append(f"{file} is truncated or unfinished (no MCAP summary): its messages up to "
                                     f"the damage are readable; `excavator-bag recover {self.path}` rebuilds it")

    def info(self) -> BagInfo:
        """Bag figures from ``metadata.yaml`` or, without a usable one, by reading the files."""
        self.check_files()
        if self.metadata is not None:
            m = self.metadata
            start = int(m["starting_time"]["nanoseconds_since_epoch"])
            topics = [TopicInfo(t["topic_metadata"]["name"], t["topic_metadata"]["type"], int(t["message_count"]),
                                parse_qos(t["topic_metadata"].get("offered_qos_profiles") or []),
                                t["topic_metadata"].get("type_description_hash", ""))
                      for t in m.get("topics_with_message_count", [])]
            compression = (m.get("custom_data") or {}).get("storage_compression", "none")
            return BagInfo(self.path, self.files, start, start + int(m["duration"]["nanoseconds"]),
                           int(m["message_count"]), topics, compression, True)
        found = self.schemas()
        counts: dict[str, int] = {}
        start, end = 2**63 - 1, 0
        for raw in self.messages():
            counts[raw.topic] = counts.get(raw.topic, 0) + 1
            start, end = min(start, raw.log_time_ns), max(end, raw.log_time_ns)
        topics = [TopicInfo(name, msgtype, counts.get(name, 0), profiles) for name, (msgtype, profiles) in found.items()]
        return BagInfo(self.path, self.files, start if counts else 0, end, sum(counts.values()), topics, "?", False)


def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}{': ' + text if text else ''} (the file is truncated or damaged)"


@dataclass(frozen=True)
class RecoverReport:
    messages: int
    topics: dict[str, int]
    kept_originals: Path | None
    problems: list[str]


def recover(path: Path | str) -> RecoverReport:
    """Rebuild a bag whose writer died: salvage every readable message of every MCAP file into
    new, complete files and write ``metadata.yaml``. The damaged originals are kept in
    ``<bag>/damaged-<time>/``; nothing readable is dropped."""
    path = Path(path)
    reader = BagReader(path)
    if path.is_file():
        raise BagError(f"{path} is a file; recover works on bag folders")
    reader.check_files()
    if reader.metadata is not None and not reader.problems:
        info = reader.info()
        return RecoverReport(info.message_count, {t.name: t.count for t in info.topics}, None,
                             ["the bag is complete: nothing was changed"])
    reader.problems.clear()
    found = reader.schemas()
    messages = list(reader.messages())
    if not messages:
        raise BagError(f"nothing readable in {path}: {'; '.join(reader.problems) or 'no messages'}")
    keep = path / time.strftime("damaged-%Y%m%d-%H%M%S")
    keep.mkdir()
    for file in reader.files:
        file.replace(keep / file.name)
    for leftover in [p for p in path.iterdir() if p.is_dir() and p != keep and not any(p.iterdir())]:
        leftover.rmdir()
    if (path / METADATA).exists():
        (path / METADATA).replace(keep / METADATA)
    rebuilt = path / "recovering"
    writer = BagWriter(rebuilt, name=path.name)
    writer.open()
    try:
        for topic, (msgtype, profiles) in found.items():
            if msgtype in typestore().types:
                writer.add_topic(topic, msgtype, profiles)
        skipped: dict[str, int] = {}
        for m in sorted(messages, key=lambda m: m.log_time_ns):
            if m.topic in writer.counts:
                writer.write(m.topic, m.msgtype, m.log_time_ns, m.data)
            else:
                skipped[m.topic] = skipped.get(m.topic, 0) + 1
    finally:
        writer.close()
    reader.problems += [f"{topic}: {n} message(s) of an unknown type left in {keep}" for topic, n in skipped.items()]
    for file in sorted(rebuilt.iterdir()):
        file.replace(path / file.name)
    rebuilt.rmdir()
    return RecoverReport(sum(writer.counts.values()), writer.counts, keep, reader.problems)
