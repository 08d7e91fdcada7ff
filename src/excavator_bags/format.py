"""The rosbag2 bag format as this project writes it: a folder with ``metadata.yaml`` (version 9)
and MCAP files ``<name>_<i>.mcap`` (profile ``ros2``, ``ros2msg`` schemas, CDR messages, each
channel carrying its ``offered_qos_profiles``): the layout ``ros2 bag record`` produces, so
rosbag2, Foxglove, PlotJuggler and the ``mcap`` and ``rosbags`` libraries open it."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore

from excavator_common.codec import STORE

COMPRESSIONS = ("none", "zstd")
METADATA = "metadata.yaml"
_NEVER = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)


class BagError(RuntimeError):
    """A bag cannot be created, written or read; the message names the bag and the cause."""


def typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions (plus any registered from bags): the codec's own store."""
    return STORE


def qos(*, reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """A rosbag2 ``offered_qos_profiles`` entry."""
    return Qos(history=QosHistory.KEEP_LAST, depth=depth,
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               deadline=_NEVER, lifespan=_NEVER, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=_NEVER, avoid_ros_namespace_conventions=False)


def dump_qos(profiles: Sequence[Qos]) -> list[Any]:
    """QoS profiles as rosbag2 version 9 stores them in ``metadata.yaml``."""
    return list(dump_qos_v9(list(profiles)))


def dump_qos_text(profiles: Sequence[Qos]) -> str:
    """QoS profiles as YAML text, as rosbag2 stores them in each MCAP channel's metadata."""
    return yaml.safe_dump(dump_qos(profiles), default_flow_style=False).strip()


def metadata(files: Sequence[tuple[str, int, int, int]], topics: Iterable[Any],
             compression: str = "none") -> dict[str, Any]:
    """``rosbag2_bagfile_information`` (version 9) for files (name, start, end, count) and topics
    (objects with ``name``, ``msgtype``, ``offered_qos``, ``digest``, ``count``)."""
    used = [f for f in files if f[3]]
    start = min((f[1] for f in used), default=0)
    end = max((f[2] for f in used), default=0)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [f[0] for f in files],
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f[3] for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": dump_qos(t.offered_qos),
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


def write_metadata(path: Path, files: Sequence[tuple[str, int, int, int]], topics: Iterable[Any],
                   compression: str = "none") -> None:
    """Write ``metadata.yaml`` atomically (a reader never sees half of it)."""
    tmp = path / f"{METADATA}.tmp"
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": metadata(files, topics, compression)},
                                  sort_keys=False))
    tmp.replace(path / METADATA)
