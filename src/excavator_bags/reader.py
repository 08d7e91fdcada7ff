"""Reading bags: any bag folder, or a bare ``.mcap`` written by another tool, damage-tolerant::

    reader = BagReader(Path("bags/run1"))
    for topic, t_ns, msg in reader.decoded({"/machine/odom"}):
        ...
    reader.problems   # what could not be read, one line each; what could be read was

Nothing here raises on damage inside the data: a truncated or corrupt file yields every message
before the damage; a missing or unreadable ``metadata.yaml`` falls back to the files; types
unknown to the typestore are registered from the files' own schemas.
"""

from __future__ import annotations

import heapq
from collections.abc import Container, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_msg

from excavator_bags.format import METADATA, BagError, typestore
from excavator_common.codec import deserialize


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



def _register_schema(name: str, text: str) -> None:
    """Add a ``ros2msg`` schema (main definition plus ``MSG:`` dependencies) to the typestore."""
    store = typestore()
    if name in store.types:
        return
    types: dict[str, Any] = {}
    current, body = name, list[str]()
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


def log_time_ordered(stream: IO[bytes], summary: Summary,
                     topics: set[str] | None = None) -> Iterator[tuple[Channel, Message]]:
    """The messages of an indexed MCAP file (of ``topics``, or all) in log-time order, ties in file
    order: the order of mcap's ``iter_messages(log_time_order=True)``, chunk by chunk as it reads
    them, with a heap of plain tuples (mcap orders by Python-level comparisons, which took about
    40 % of reading a bag; the order is the same, tested against it)."""
    channels = summary.channels
    # (log time, chunk offset, index in the chunk or -1 for the chunk itself, record): a chunk is
    # opened when its first message is due; (offset, index) is unique, so records never compare.
    heap: list[tuple[int, int, int, Any]] = [
        (ci.message_start_time, ci.chunk_start_offset, -1, ci) for ci in summary.chunk_indexes
        if topics is None or not ci.message_index_offsets or
        any(channels[c].topic in topics for c in ci.message_index_offsets)]
    heapq.heapify(heap)
    while heap:
        _, offset, index, item = heapq.heappop(heap)
        if index >= 0:
            yield channels[item.channel_id], item
            continue
        stream.seek(offset + 1 + 8)            # past the chunk record's opcode and length
        for i, record in enumerate(breakup_chunk(Chunk.read(ReadDataStream(stream)), validate_crc=False)):
            if isinstance(record, Message) and (topics is None or channels[record.channel_id].topic in topics):
                heapq.heappush(heap, (record.log_time, offset, i, record))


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
                # CRCs checked: a chunk the writer did not finish is damage, not data
                yield from StreamReader(stream, skip_magic=False, validate_crcs=True).records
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
                schema_names = {i: schema.name for i, schema in summary.schemas.items()}
                ordered = log_time_ordered(stream, summary, topics) if summary.chunk_indexes else (
                    (channel, message) for _, channel, message in     # not chunked: mcap sorts it
                    reader.iter_messages(topics=None if topics is None else list(topics), log_time_order=True))
                try:
                    for channel, message in ordered:
                        yield RawMessage(channel.topic, schema_names.get(channel.schema_id, ""), message.log_time,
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
                found = channels.get(record.channel_id)
                if found is None or (topics is not None and found.topic not in topics):
                    continue
                channel = found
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

    def decoded(self, topics: set[str] | None = None, *,
                decode_only: Container[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time [ns], message) for every message whose type can be decoded. With
        ``decode_only``, a message of any other topic comes with ``None``, read but not decoded
        (for a reader that only counts those: decoding is most of the reading)."""
        store = typestore()
        undecodable: dict[str, int] = {}
        registered = False
        for raw in self.messages(topics):
            if decode_only is not None and raw.topic not in decode_only:
                yield raw.topic, raw.log_time_ns, None
                continue
            if raw.msgtype not in store.types and not registered:
                self.schemas()
                registered = True
            try:
                msg = deserialize(raw.data, raw.msgtype)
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

def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}{': ' + text if text else ''} (the file is truncated or damaged)"


