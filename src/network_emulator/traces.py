"""Per-packet network traces: read, replay as a channel, and record from any channel model.

The format is the reference packet-level simulator's CSV, which the project also writes::

    seq,state_send,state_recv,ctrl_send,ctrl_recv,dist_m
    0,1.000000000,1.053627433,1.053627433,1.068725567,132.186

Times in seconds, -1 for a packet that was lost (or, for ``ctrl_send``, never sent because its
state packet was lost); ``dist_m`` is the machine-controller distance, ``nan`` when unknown. The
state flow is the uplink (machine to remote), the control flow the downlink: in the reference
scenario the controller answers each arriving state packet at once.
"""

from __future__ import annotations

import csv
import gzip
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from excavator_common.stats import percentiles
from network_emulator.channels import ChannelConfigError, ChannelModel
from network_emulator.manet import ManetChannel

COLUMNS = ("seq", "state_send", "state_recv", "ctrl_send", "ctrl_recv", "dist_m")
Flow = Literal["state", "control"]


class TraceError(ChannelConfigError):
    """A trace file is missing, malformed or inconsistent; the message names the file and line."""


class TraceRecord(NamedTuple):
    """One state packet of the reference protocol and its answer: times [s], None where lost
    (a named tuple: traces of 100 000 records are built and read in campaigns)."""

    seq: int
    state_send: float
    state_recv: float | None
    ctrl_send: float | None
    ctrl_recv: float | None
    dist_m: float


@dataclass(frozen=True)
class PacketTrace:
    """A whole trace; :meth:`delays` gives one flow's per-packet delays (None = lost)."""

    records: tuple[TraceRecord, ...]

    def delays(self, flow: Flow) -> list[float | None]:
        if flow == "state":
            return [None if r.state_recv is None else r.state_recv - r.state_send for r in self.records]
        return [None if r.ctrl_recv is None else r.ctrl_recv - r.ctrl_send
                for r in self.records if r.ctrl_send is not None]


def _time(text: str, where: str, column: str) -> float | None:
    try:
        value = float(text)
    except ValueError as exc:
        raise TraceError(f"{where}: {column} = {text!r} is not a number") from exc
    if value == -1.0:
        return None
    if not math.isfinite(value) or value < 0.0:
        raise TraceError(f"{where}: {column} = {text!r} must be a time >= 0 s or -1 (lost)")
    return value


def read_trace_text(path: Path | str) -> str:
    """A trace file's text; ``.gz`` files are decompressed (traces compress about 5x)."""
    path = Path(path)
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt") as handle:
                return handle.read()
        return path.read_text()
    except OSError as exc:
        raise TraceError(f"cannot read trace {path}: {exc.strerror or exc}") from exc


def load_trace(path: Path | str) -> PacketTrace:
    """Read and check a trace CSV (or a gzip-compressed one, ``.csv.gz``)."""
    path = Path(path)
    lines = read_trace_text(path).splitlines()
    reader = csv.reader(lines)
    header = next(reader, None)
    if header is None or tuple(h.strip() for h in header[:5]) != COLUMNS[:5]:
        raise TraceError(f"{path}: expected a header starting {','.join(COLUMNS[:5])}, got {header!r}")
    records: list[TraceRecord] = []
    for number, row in enumerate(reader, start=2):
        where = f"{path}:{number}"
        if len(row) < 5:
            raise TraceError(f"{where}: expected at least 5 columns, got {len(row)}")
        try:
            seq = int(row[0])
        except ValueError as exc:
            raise TraceError(f"{where}: seq = {row[0]!r} is not an integer") from exc
        state_send = _time(row[1], where, "state_send")
        if state_send is None:
            raise TraceError(f"{where}: state_send must be a time, every state packet is sent")
        state_recv, ctrl_send, ctrl_recv = (_time(row[i], where, COLUMNS[i]) for i in (2, 3, 4))
        if state_recv is not None and state_recv < state_send:
            raise TraceError(f"{where}: state_recv {state_recv} is before state_send {state_send}")
        if ctrl_send is None and ctrl_recv is not None:
            raise TraceError(f"{where}: ctrl_recv given for a control packet that was never sent")
        if ctrl_send is not None and ctrl_recv is not None and ctrl_recv < ctrl_send:
            raise TraceError(f"{where}: ctrl_recv {ctrl_recv} is before ctrl_send {ctrl_send}")
        if records and seq <= records[-1].seq:
            raise TraceError(f"{where}: seq {seq} does not follow {records[-1].seq}")
        dist = float(row[5]) if len(row) > 5 and row[5].strip() else math.nan
        records.append(TraceRecord(seq, state_send, state_recv, ctrl_send, ctrl_recv, dist))
    if not records:
        raise TraceError(f"{path}: the trace has no packets")
    return PacketTrace(tuple(records))


class TraceChannel:
    """Replays one flow of a trace: the n-th packet sent gets the n-th recorded outcome."""

    needs_size = False

    def __init__(self, delays: Sequence[float | None], loop: bool = True) -> None:
        if not delays:
            raise TraceError("the trace has no packets for this flow")
        self._delays = list(delays)
        self._loop = loop
        self._next = 0

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        if self._next >= len(self._delays):
            if not self._loop:
                return None
            self._next = 0
        delay = self._delays[self._next]
        self._next += 1
        return None if delay is None else send_time_s + delay

    def free_after(self, start_s: float) -> float:
        """A replay carries each packet's recorded fate whatever else is sent: no queue of its own."""
        return start_s


def trace_channel(trace_file: str, flow: str = "state", loop: bool = True) -> TraceChannel:
    """The channel of one flow of a trace file (the ``trace`` model of :func:`make_channel`)."""
    if flow not in ("state", "control"):
        raise TraceError(f"trace flow must be 'state' (uplink) or 'control' (downlink), got {flow!r}")
    return TraceChannel(load_trace(trace_file).delays(flow), loop)  # type: ignore[arg-type]


def record_trace(uplink: ChannelModel, downlink: ChannelModel, *, packets: int, period_s: float = 0.05,
                 start_s: float = 1.0, size_bytes: int = 98, in_core: bool = True) -> PacketTrace:
    """Run the reference protocol through two channel models: a state packet every ``period_s``
    from ``start_s``, answered by a control packet the moment it arrives. Through the two
    directions of one MANET model the whole protocol runs in its compiled core (``in_core``: the
    same packets as sent one by one through ``transmit``, in about half the time)."""
    if in_core and isinstance(uplink, ManetChannel) and isinstance(downlink, ManetChannel) and \
            uplink.network is downlink.network and \
            (uplink.source, uplink.destination) == (downlink.destination, downlink.source):
        rows = uplink.network.reference_protocol(uplink.source, uplink.destination, packets, period_s, start_s,
                                                 size_bytes)
        times = rows[:, :2].astype(object)
        times[np.isnan(rows[:, :2])] = None                  # NaN in the core: lost
        arrived, answered = times.T.tolist()
        sent = (start_s + np.arange(packets) * period_s).tolist()
        return PacketTrace(tuple(map(TraceRecord, range(packets), sent, arrived, arrived, answered,
                                     rows[:, 2].tolist())))
    network = getattr(uplink, "network", None)       # a manet channel knows the machine-controller distance
    records = []
    for seq in range(packets):
        sent = start_s + seq * period_s
        arrived = uplink.transmit(sent, size_bytes)
        answered = None if arrived is None else downlink.transmit(arrived, size_bytes)
        distance = network.distance(0, 1, sent) if network is not None else math.nan
        records.append(TraceRecord(seq, sent, arrived, arrived, answered, distance))
    return PacketTrace(tuple(records))


def write_trace(trace: PacketTrace, path: Path | str) -> None:
    """Write a trace in the reference CSV format (gzip-compressed when ``path`` ends in ``.gz``)."""
    def cell(value: float | None) -> str:
        return "-1.000000000" if value is None else f"{value:.9f}"

    rows: Iterable[str] = (f"{r.seq},{cell(r.state_send)},{cell(r.state_recv)},{cell(r.ctrl_send)},"
                           f"{cell(r.ctrl_recv)},{'nan' if math.isnan(r.dist_m) else f'{r.dist_m:.3f}'}"
                           for r in trace.records)
    text = ",".join(COLUMNS) + "\n" + "\n".join(rows) + "\n"
    path = Path(path)
    if path.suffix == ".gz":                 # compressed as load_trace reads it, the same bytes every time
        with gzip.GzipFile(path, "wb", mtime=0) as handle:
            handle.write(text.encode())
    else:
        path.write_text(text)


@dataclass(frozen=True)
class TraceFigures:
    """The reference table's figures for one or more pooled traces (delays in ms, loss in %).

    ``state_ms`` and ``round_trip_ms`` are (min, median, p95, p99, max); state loss is per state
    packet sent, control loss per control packet sent (one per delivered state packet), round-trip
    loss per state packet whose control answer never arrived.
    """

    packets: int
    state_ms: tuple[float, ...]
    round_trip_ms: tuple[float, ...]
    state_loss_pct: float
    control_loss_pct: float
    round_trip_loss_pct: float

    def row(self) -> str:
        def five(values: tuple[float, ...]) -> str:
            return "/".join(f"{v:.3g}" for v in values) if values else "-"
        return (f"{five(self.state_ms)} | {self.state_loss_pct:.1f}/{self.control_loss_pct:.1f}/"
                f"{self.round_trip_loss_pct:.1f} | {five(self.round_trip_ms)}")


def _five(values: list[float]) -> tuple[float, ...]:
    """(min, median, p95, p99, max) [ms] of delays [s]."""
    p = percentiles(np.asarray(values) * 1e3)
    return tuple(p[k] for k in ("min", "p50", "p95", "p99", "max")) if p else ()


def trace_figures(traces: Iterable[PacketTrace]) -> TraceFigures:
    """Pool traces (e.g. the seeds of one scenario) into the reference table's figures."""
    state: list[float] = []
    round_trip: list[float] = []
    sent = state_lost = ctrl_sent = ctrl_lost = 0
    for trace in traces:
        for r in trace.records:
            sent += 1
            if r.state_recv is None:
                state_lost += 1
                continue
            state.append(r.state_recv - r.state_send)
            if r.ctrl_send is None:
                continue
            ctrl_sent += 1
            if r.ctrl_recv is None:
                ctrl_lost += 1
            else:
                round_trip.append(r.ctrl_recv - r.state_send)
    return TraceFigures(sent, _five(state), _five(round_trip), 100.0 * state_lost / max(sent, 1),
                        100.0 * ctrl_lost / max(ctrl_sent, 1), 100.0 * (sent - len(round_trip)) / max(sent, 1))
