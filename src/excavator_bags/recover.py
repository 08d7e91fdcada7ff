"""``excavator-bag recover``: make a bag readable again after its writer died."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from excavator_bags.format import METADATA, BagError, typestore
from excavator_bags.reader import BagReader
from excavator_bags.writer import BagWriter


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
        counts = {t["topic_metadata"]["name"]: int(t["message_count"])
                  for t in reader.metadata.get("topics_with_message_count", [])}
        return RecoverReport(sum(counts.values()), counts, None,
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
    skipped: dict[str, int] = {}
    with BagWriter(rebuilt, name=path.name) as writer:
        for topic, (msgtype, profiles) in found.items():
            if msgtype in typestore().types:
                writer.add_topic(topic, msgtype, profiles)
        for m in sorted(messages, key=lambda m: m.log_time_ns):
            if writer.has_topic(m.topic):
                writer.write(m.topic, m.msgtype, m.log_time_ns, m.data)
            else:
                skipped[m.topic] = skipped.get(m.topic, 0) + 1
    reader.problems += [f"{topic}: {n} message(s) of an unknown type left in {keep}" for topic, n in skipped.items()]
    for file in sorted(rebuilt.iterdir()):
        file.replace(path / file.name)
    rebuilt.rmdir()
    return RecoverReport(sum(writer.counts.values()), writer.counts, keep, reader.problems)
