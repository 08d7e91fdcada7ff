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
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from excavator_bags.format import BagError
from excavator_bags.reader import BagReader
from excavator_common import topics
from excavator_common.codec import stamp_ns, yaw
from excavator_common.stats import percentiles
from excavator_plant.arm_model import ArmModel, ArmParams

NS = 1_000_000_000


def read_messages(path: Path, wanted: set[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time [ns], decoded message) for every decodable message (see :class:`BagReader`)."""
    yield from BagReader(path).decoded(wanted)


def _stamp(msg: Any) -> int:
    return stamp_ns(msg.header.stamp)


STAMPED_LINKS = ((topics.ODOM, "uplink"), (topics.JOINT_STATES, "uplink"), (topics.CAMERA_IMAGE, "uplink"),
                 (topics.CMD_VEL, "downlink"), (topics.ARM_TORQUE_CMD, "downlink"))


@dataclass
class Run:
    """Everything the reports need from one bag, read in one pass (times are log times [ns])."""

    path: Path
    first_ns: int = 0
    last_ns: int = 0
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    sides: dict[str, dict[str, dict[int, int]]] = field(
        default_factory=lambda: defaultdict(lambda: {"machine": {}, "remote": {}}))
    odom: dict[int, tuple[float, float, float]] = field(default_factory=dict)        # stamp -> x, y, theta
    references: list[tuple[int, float, float]] = field(default_factory=list)       # stamp, x_ref, y_ref
    wheel_torques: list[tuple[int, float, float]] = field(default_factory=list)    # t, right, left [N m]
    joints: dict[int, tuple[float, ...]] = field(default_factory=dict)              # stamp -> q
    arm_refs: list[tuple[int, tuple[float, ...]]] = field(default_factory=list)
    arm_torques: list[tuple[int, tuple[float, ...]]] = field(default_factory=list)  # t at the machine, tau
    emulator: dict[str, dict[str, str]] = field(default_factory=dict)
    emulator_series: list[tuple[int, str, dict[str, str]]] = field(default_factory=list)
    mission: dict[str, str] = field(default_factory=dict)
    waypoints: list[tuple[float, float]] = field(default_factory=list)             # the last mission's
    status_changes: list[tuple[int, str]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def tracking_errors(self) -> list[tuple[int, float]]:
        """(sample stamp, position error [m]) where the reference and the machine pose of the same
        sample are both in the bag."""
        return [(stamp, math.hypot(x - self.odom[stamp][0], y - self.odom[stamp][1]))
                for stamp, x, y in self.references if stamp in self.odom]

    @property
    def arm_moved(self) -> bool:
        """Whether the arm's reference moved (a goal or a jog), not only held a pose."""
        if not self.arm_refs:
            return False
        q = np.asarray([ref for _, ref in self.arm_refs], dtype=float)
        return bool(q.size and np.ptp(q, axis=0).max() > 1e-6)

    def arm_errors(self) -> list[tuple[int, float, float]]:
        """(sample stamp, O3 error, O4 error [m]): the arm reference joined with the measured sample."""
        if not self.arm_refs:
            return []
        model = ArmModel(ArmParams())
        out = []
        for stamp, q_ref in self.arm_refs:
            if stamp in self.joints:
                p, p_ref = model.points(self.joints[stamp]), model.points(q_ref)
                out.append((stamp, float(np.linalg.norm(p["O3"] - p_ref["O3"])),
                            float(np.linalg.norm(p["O4"] - p_ref["O4"]))))
        return out

    @property
    def emulator_stopped_ns(self) -> int | None:
        """Log time of the emulator's last statistics (it publishes them once more as it stops)."""
        return self.emulator_series[-1][0] if self.emulator_series else None

    def carried(self, name: str, direction: str) -> dict[int, int]:
        """{stamp: sent log time} of the samples of a link topic the emulator could have carried: from
        the first one delivered (before it, the endpoints may still be matching) until the emulator
        stopped (the samples published after it are the shutdown tail, not network loss)."""
        src, dst = ("machine", "remote") if direction == "uplink" else ("remote", "machine")
        sent, got = self.sides[name][src], self.sides[name][dst]
        connected = min(got, default=None)
        stopped = self.emulator_stopped_ns
        return {s: t for s, t in sent.items() if connected is not None and s >= connected and
                (stopped is None or t <= stopped)}

    def link_packets(self, name: str, direction: str) -> tuple[list[tuple[int, float]], list[int]]:
        """([(sent, delay ms)], [sent times of lost packets]) of the carried samples of a link topic."""
        got = self.sides[name]["remote" if direction == "uplink" else "machine"]
        carried = self.carried(name, direction)
        delivered = [(t, (got[s] - t) / 1e6) for s, t in carried.items() if s in got]
        lost = [t for s, t in carried.items() if s not in got]
        return sorted(delivered), sorted(lost)


def _wheel_torque(run: Run, t_ns: int, msg: Any) -> None:
    if len(msg.effort) == 2:
        run.wheel_torques.append((t_ns, float(msg.effort[0]), float(msg.effort[1])))


def _arm_reference(run: Run, t_ns: int, msg: Any) -> None:
    run.arm_refs.append((_stamp(msg), tuple(msg.position)))


def _base_reference(run: Run, t_ns: int, msg: Any) -> None:
    p = msg.pose.pose.position
    run.references.append((_stamp(msg), p.x, p.y))


def _network_statistics(run: Run, t_ns: int, msg: Any) -> None:
    for status in msg.status:
        values = {kv.key: kv.value for kv in status.values}
        run.emulator[status.name.removeprefix("link ")] = values
        run.emulator_series.append((t_ns, status.name.removeprefix("link "), values))


def _mission(run: Run, t_ns: int, msg: Any) -> None:
    if msg.poses:
        run.waypoints = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]


def _mission_status(run: Run, t_ns: int, msg: Any) -> None:
    if msg.status:
        run.mission = {kv.key: kv.value for kv in msg.status[0].values}
        run.mission["message"] = msg.status[0].message


def _base_status(run: Run, t_ns: int, msg: Any) -> None:
    if msg.status:
        state = {kv.key: kv.value for kv in msg.status[0].values}.get("state", "")
        if not run.status_changes or run.status_changes[-1][1] != state:
            run.status_changes.append((_stamp(msg), state))


# What load_run reads besides the link topics, and how; every other topic is only counted.
_READERS: dict[str, Callable[[Run, int, Any], None]] = {
    topics.WHEEL_TORQUE_CMD: _wheel_torque, topics.remote(topics.ARM_REFERENCE): _arm_reference,
    topics.machine(topics.ARM_REFERENCE): _arm_reference, topics.BASE_REFERENCE: _base_reference,
    topics.NETWORK_STATISTICS: _network_statistics, topics.MISSION: _mission, topics.MISSION_STATUS: _mission_status,
    topics.BASE_STATUS: _base_status}


def load_run(path: Path | str) -> Run:
    """Read a run's bag once into a :class:`Run`."""
    run = Run(Path(path))
    reader = BagReader(run.path)
    link_topic = {topics.machine(n): (n, "machine") for n, _ in STAMPED_LINKS}
    link_topic.update({topics.remote(n): (n, "remote") for n, _ in STAMPED_LINKS})
    first = True
    for topic, t_ns, msg in reader.decoded(decode_only=link_topic.keys() | _READERS.keys()):
        run.counts[topic] += 1
        if first:
            run.first_ns, first = t_ns, False
        run.last_ns = t_ns
        if msg is None:                       # a topic only counted (the 3D scene, diagnostics, ...)
            continue
        if topic in link_topic:
            name, side = link_topic[topic]
            run.sides[name][side][_stamp(msg)] = t_ns
            if topic == topics.machine(topics.ODOM):
                p = msg.pose.pose
                run.odom[_stamp(msg)] = (p.position.x, p.position.y, yaw(p.orientation))
            elif topic == topics.machine(topics.JOINT_STATES):
                run.joints[_stamp(msg)] = tuple(msg.position)
            elif topic == topics.machine(topics.ARM_TORQUE_CMD):
                run.arm_torques.append((t_ns, tuple(msg.effort)))
        else:
            _READERS[topic](run, t_ns, msg)
    run.problems = reader.problems
    if not run.counts:
        raise BagError(f"bag {run.path} holds no readable messages" +
                       (f" ({'; '.join(reader.problems)})" if reader.problems else ""))
    return run


def summarize(run: Run) -> dict[str, Any]:
    """Metrics of a run as a JSON-serializable dict."""
    errors = [e for _, e in run.tracking_errors()]
    links: dict[str, Any] = {}
    for name, direction in STAMPED_LINKS:
        src, dst = ("machine", "remote") if direction == "uplink" else ("remote", "machine")
        sent, got = run.sides[name][src], run.sides[name][dst]
        if not sent:
            continue  # not carried over the link in this run (e.g. the arm loop ran at the machine)
        delivered, lost = run.link_packets(name, direction)
        # Before the first delivery the receiving endpoints may still be matching (DDS discovery):
        # those samples are start-up losses, not network losses.
        connected = min(got, default=None)
        carried = run.carried(name, direction)
        links[name] = {"direction": direction, "sent": len(carried), "delivered": len(delivered), "lost": len(lost),
                       "before_first_delivery": sum(1 for s in sent if connected is None or s < connected),
                       "after_emulator_stopped": len(sent) - len(carried)
                       - sum(1 for s in sent if connected is None or s < connected),
                       "unmatched_deliveries": sum(1 for s in got if s not in sent),
                       "recorded_delay_ms": percentiles([d for _, d in delivered])}
    wheel = np.asarray([(right, left) for _, right, left in run.wheel_torques]) if run.wheel_torques \
        else np.zeros((0, 2))
    return {
        "arm": _arm_summary(run),
        "bag": str(run.path),
        "duration_s": (run.last_ns - run.first_ns) / NS,
        "message_counts": dict(sorted(run.counts.items())),
        "position_error_m": {"mean": float(np.mean(errors)) if errors else math.nan,
                             "max": max(errors, default=math.nan),
                             "final": errors[-1] if errors else math.nan, "samples": len(errors)},
        "wheel_torque_nm": {"rms_right_left": [float(v) for v in np.sqrt(np.mean(wheel ** 2, axis=0))]
                            if len(wheel) else [], "peak_abs": float(np.abs(wheel).max()) if len(wheel) else math.nan},
        "links": links,
        "emulator": run.emulator,
        "mission": run.mission,
        "base_status_changes": [((t - run.first_ns) / NS, state) for t, state in run.status_changes],
        "problems": run.problems,
    }


def summarize_bag(path: Path | str) -> dict[str, Any]:
    """Metrics of a run's bag as a JSON-serializable dict."""
    return summarize(load_run(path))


def _arm_summary(run: Run) -> dict[str, Any]:
    """Arm O3/O4 tracking error (reference joined with the measured sample by stamp) and the
    number of sample periods in which no fresh torque command reached the machine."""
    if not run.joints:
        return {}
    errors = run.arm_errors()
    o3, o4 = [e[1] for e in errors], [e[2] for e in errors]
    commands_ns = [t for t, _ in run.arm_torques]
    samples = sorted(run.joints)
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
    if err["samples"]:
        lines.append(f"position tracking error: mean {err['mean'] * 1000:.2f} mm, max {err['max'] * 1000:.2f} mm, "
                     f"final {err['final'] * 1000:.2f} mm over {err['samples']} samples")
    else:
        lines.append("position tracking error: none (no base reference with its machine pose in this bag: "
                     "no base mission ran)")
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
