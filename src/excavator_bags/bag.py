"""rosbag2-layout bag writing (MCAP storage, metadata version 9) behind a small typed facade."""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Sequence

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

_TYPESTORE: Typestore | None = None


def typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions used for schemas and for reading bags."""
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


class BagWriter:
    """Writes serialized (CDR) messages to a new rosbag2 folder::

        with BagWriter(Path("bags/run1")) as bag:
            bag.write("/machine/odom", "nav_msgs/msg/Odometry", t_ns, cdr_bytes)
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"bag {self.path} already exists; choose another name or remove it")
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer.open()

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Declare a topic (done implicitly by :meth:`write` with a default QoS)."""
        if topic in self._connections:
            return
        if msgtype not in typestore().types:
            raise BagError(f"message type {msgtype} of {topic} has no known definition; "
                           "it cannot be recorded")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=list(offered_qos) or [qos()])
        self.counts[topic] = 0

    def write(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Write one serialized message received (or produced) at ``t_ns``."""
        if topic not in self._connections:
            self.add_topic(topic, msgtype)
        self._writer.write(self._connections[topic], t_ns, data)  # type: ignore[arg-type]
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the MCAP summary and write ``metadata.yaml``."""
        self._writer.close()
