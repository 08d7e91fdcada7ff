"""Metrics of a run computed from its bag alone.

Link topics are recorded on both sides of the network emulator; matching the machine-side and
remote-side copies of each sample by header stamp gives per-packet loss and one-way delay
(recorder receive time on each side). The base tracking error joins the reference the remote
controller used (``/remote/base_reference``, stamped with the sample it was compared with) with
the machine-side pose of that same sample.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from excavator_bags.bag import BagError, typestore
from excavator_common import topics
from excavator_plant.arm_model import ArmModel, ArmParams

NS = 1_000_000_000


def read_messages(path: Path, wanted: set[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time [ns], decoded message) for every message, in log-time order."""
    try:
        reader = Reader(path)
        reader.open()
    except ReaderError as exc:
        raise BagError(f"cannot open bag {path}: {exc}") from exc
    try:
        store = typestore()
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for connection, t_ns, raw in reader.messages(connections=connections):
            yield connection.topic, t_ns, store.deserialize_cdr(raw, connection.msgtype)
    finally:
        reader.close()


def _stamp(msg: Any) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    a = np.asarray(values)
    p50, p95, p99 = np.percentile(a, [50, 95, 99])
    return {"p50": float(p50), "p95": float(p95), "p99": float(p99), "max": float(a.max())}


def summarize_bag(path: Path | str) -> dict[str, Any]:
    """Metrics of a base-mission run as a JSON-serializable dict."""
    path = Path(path)
    stamped_links = [(topics.ODOM, "uplink"), (topics.JOINT_STATES, "uplink"),
                     (topics.CMD_VEL, "downlink"), (topics.ARM_TORQUE_CMD, "downlink")]
    sides: dict[str, dict[str, dict[int, int]]] = defaultdict(lambda: {"machine": {}, "remote": {}})
    odom: dict[int, tuple[float, float, float]] = {}
    errors: list[float] = []
    references: list[tuple[int, float, float]] = []
    counts: dict[str, int] = defaultdict(int)
    emulator: dict[str, dict[str, str]] = {}
    mission: dict[str, str] = {}
    status_changes: list[tuple[float, str]] = []
    joints: dict[int, tuple[float, ...]] = {}
    arm_refs: list[tuple[int, tuple[float, ...]]] = []
    arm_commands_ns: list[int] = []
    first_ns = last_ns = None
    link_topic = {topics.machine(n): (n, "machine") for n, _ in stamped_links}
    link_topic.update({topics.remote(n): (n, "remote") for n, _ in stamped_links})
    for topic, t_ns, msg in read_messages(path):
        counts[topic] += 1
        first_ns = t_ns if first_ns is None else first_ns
        last_ns = t_ns
        if topic in link_topic:
            name, side = link_topic[topic]
            sides[name][side][_stamp(msg)] = t_ns
            if topic == topics.machine(topics.ODOM):
                p = msg.pose.pose
                odom[_stamp(msg)] = (p.position.x, p.position.y, _yaw(p.orientation))
            elif topic == topics.machine(topics.JOINT_STATES):
                joints[_stamp(msg)] = tuple(msg.position)
            elif topic == topics.machine(topics.ARM_TORQUE_CMD):
                arm_commands_ns.append(t_ns)
        elif topic in (topics.remote(topics.ARM_REFERENCE), topics.machine(topics.ARM_REFERENCE)):
            arm_refs.append((_stamp(msg), tuple(msg.position)))
        elif topic == topics.BASE_REFERENCE:
            p = msg.pose.pose.position
            references.append((_stamp(msg), p.x, p.y))
        elif topic == topics.NETWORK_STATISTICS:
            for status in msg.status:
                emulator[status.name.removeprefix("link ")] = {kv.key: kv.value for kv in status.values}
        elif topic == topics.MISSION_STATUS and msg.status:
            mission = {kv.key: kv.value for kv in msg.status[0].values}
            mission["message"] = msg.status[0].message
        elif topic == topics.BASE_STATUS and msg.status:
            state = {kv.key: kv.value for kv in msg.status[0].values}.get("state", "")
            if not status_changes or status_changes[-1][1] != state:
                status_changes.append((_stamp(msg), state))
    for stamp, x, y in references:
        if stamp in odom:
            errors.append(math.hypot(x - odom[stamp][0], y - odom[stamp][1]))
    links: dict[str, Any] = {}
    for name, direction in stamped_links:
        src, dst = ("machine", "remote") if direction == "uplink" else ("remote", "machine")
        sent, got = sides[name][src], sides[name][dst]
        if not sent:
            continue  # not carried over the link in this run (e.g. the arm loop ran at the machine)
        delays_ms = [(got[s] - sent[s]) / 1e6 for s in sent if s in got]
        # Before the first delivery the receiving endpoints may still be matching (DDS discovery):
        # those samples are start-up losses, not network losses.
        connected = min(got, default=None)
        links[name] = {"direction": direction, "sent": len(sent), "delivered": len(got),
                       "lost": sum(1 for s in sent if s not in got and connected is not None and s >= connected),
                       "before_first_delivery": sum(1 for s in sent if connected is None or s < connected),
                       "unmatched_deliveries": sum(1 for s in got if s not in sent),
                       "recorded_delay_ms": _percentiles(delays_ms)}
    return {
        "arm": _arm_summary(joints, arm_refs, arm_commands_ns),
        "bag": str(path),
        "duration_s": ((last_ns or 0) - (first_ns or 0)) / NS,
        "message_counts": dict(sorted(counts.items())),
        "position_error_m": {"mean": float(np.mean(errors)) if errors else math.nan,
                             "max": max(errors, default=math.nan),
                             "final": errors[-1] if errors else math.nan, "samples": len(errors)},
        "links": links,
        "emulator": emulator,
        "mission": mission,
        "base_status_changes": [((t - (first_ns or 0)) / NS, state) for t, state in status_changes],
    }


def _arm_summary(joints: dict[int, tuple[float, ...]], refs: list[tuple[int, tuple[float, ...]]],
                 commands_ns: list[int]) -> dict[str, Any]:
    """Arm O3/O4 tracking error (reference joined with the measured sample by stamp) and the
    number of sample periods in which no fresh torque command reached the machine."""
    if not joints:
        return {}
    model = ArmModel(ArmParams())
    o3, o4 = [], []
    for stamp, q_ref in refs:
        if stamp in joints:
            p, p_ref = model.points(joints[stamp]), model.points(q_ref)
            o3.append(float(np.linalg.norm(p["O3"] - p_ref["O3"])))
            o4.append(float(np.linalg.norm(p["O4"] - p_ref["O4"])))
    samples = sorted(joints)
    counts = np.histogram(commands_ns, bins=samples)[0] if len(samples) > 1 else np.zeros(0)
    first = np.argmax(counts > 0) if counts.any() else len(counts)
    return {"samples": len(samples), "commands": len(commands_ns),
            "periods_without_fresh_command": int((counts[first:] == 0).sum()),
            "o3_error_m": {"mean": float(np.mean(o3)) if o3 else math.nan, "max": max(o3, default=math.nan)},
            "o4_error_m": {"mean": float(np.mean(o4)) if o4 else math.nan, "max": max(o4, default=math.nan)}}


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a short human-readable text."""
    err = summary["position_error_m"]
    lines = [f"bag: {summary['bag']}  ({summary['duration_s']:.1f} s, "
             f"{sum(summary['message_counts'].values())} messages)"]
    if summary["mission"]:
        mission = summary["mission"]
        lines.append(f"mission {mission.get('mission_id', '?')}: {mission.get('state', '?')} "
                     f"({mission.get('message', '')})")
    lines.append(f"position tracking error: mean {err['mean'] * 1000:.2f} mm, max {err['max'] * 1000:.2f} mm, "
                 f"final {err['final'] * 1000:.2f} mm over {err['samples']} samples")
    for name, link in summary["links"].items():
        delay = link["recorded_delay_ms"]
        delay_text = f", delay p50 {delay['p50']:.2f} ms p95 {delay['p95']:.2f} ms" if delay else ""
        lines.append(f"{link['direction']:8s} {name:8s} sent {link['sent']:5d}  delivered "
                     f"{link['delivered']:5d}  lost {link['lost']:4d}{delay_text}")
        reported = summary["emulator"].get(name)
        if reported:
            lines.append(f"{'':8s} {'':8s} emulator reports sent {reported.get('sent')} delivered "
                         f"{reported.get('delivered')} dropped {reported.get('dropped')} "
                         f"in flight {reported.get('in_flight')}")
    arm = summary.get("arm") or {}
    if arm.get("samples"):
        lines.append(f"arm: {arm['samples']} joint samples, {arm['commands']} commands at the machine, "
                     f"{arm['periods_without_fresh_command']} periods without a fresh command; O3 error mean "
                     f"{arm['o3_error_m']['mean'] * 1000:.2f} mm max {arm['o3_error_m']['max'] * 1000:.2f} mm, "
                     f"O4 mean {arm['o4_error_m']['mean'] * 1000:.2f} mm max {arm['o4_error_m']['max'] * 1000:.2f} mm")
    if summary["base_status_changes"]:
        lines.append("machine supervision: " + ", ".join(
            f"{state} at {t:.2f} s" for t, state in summary["base_status_changes"]))
    return "\n".join(lines)
