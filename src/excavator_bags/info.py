"""``excavator-bag info``: what ``ros2 bag info`` shows, with each topic's rate from its own
message intervals (a 20 Hz stream that starts late in the bag reads 20 Hz, not count / duration)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2.metadata import parse_qos

from excavator_bags.reader import BagReader, TopicInfo


@dataclass
class BagInfo:
    """Figures of a bag, from ``metadata.yaml`` or, without one, from the files."""

    path: Path
    files: list[Path]
    start_ns: int
    end_ns: int
    message_count: int
    topics: list[TopicInfo]
    storage_compression: str
    from_metadata: bool
    rates_hz: dict[str, float]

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
            rate = self.rates_hz.get(t.name)
            rate_text = f"{rate:.2f} Hz" if rate is not None else "-"
            lines.append(f"{'Topic information: ' if i == 0 else ' ' * 19}Topic: {t.name:{width}s} | "
                         f"Type: {t.msgtype} | Count: {t.count} | Rate: {rate_text} | Serialization: cdr")
        if not self.from_metadata:
            lines.append("(no usable metadata.yaml: figures read from the MCAP files)")
        return "\n".join(lines)


def bag_info(reader: BagReader) -> BagInfo:
    """Figures of the bag ``reader`` opened; rates are (count - 1) / (last - first) per topic."""
    reader.check_files()
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    counts: dict[str, int] = {}
    for raw in reader.messages():
        first.setdefault(raw.topic, raw.log_time_ns)
        last[raw.topic] = max(last.get(raw.topic, raw.log_time_ns), raw.log_time_ns)
        first[raw.topic] = min(first[raw.topic], raw.log_time_ns)
        counts[raw.topic] = counts.get(raw.topic, 0) + 1
    rates = {t: (counts[t] - 1) / ((last[t] - first[t]) / 1e9) for t in counts if counts[t] > 1 and last[t] > first[t]}
    if reader.metadata is not None:
        m = reader.metadata
        start = int(m["starting_time"]["nanoseconds_since_epoch"])
        topics = [TopicInfo(t["topic_metadata"]["name"], t["topic_metadata"]["type"], int(t["message_count"]),
                            parse_qos(t["topic_metadata"].get("offered_qos_profiles") or []),
                            t["topic_metadata"].get("type_description_hash", ""))
                  for t in m.get("topics_with_message_count", [])]
        compression = (m.get("custom_data") or {}).get("storage_compression", "none")
        return BagInfo(reader.path, reader.files, start, start + int(m["duration"]["nanoseconds"]),
                       int(m["message_count"]), topics, compression, True, rates)
    found = reader.schemas()
    topics = [TopicInfo(name, msgtype, counts.get(name, 0), profiles) for name, (msgtype, profiles) in found.items()]
    return BagInfo(reader.path, reader.files, min(first.values(), default=0), max(last.values(), default=0),
                   sum(counts.values()), topics, "?", False, rates)
