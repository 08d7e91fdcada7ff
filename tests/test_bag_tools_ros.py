"""Recorder and player as real processes: timing, loop, offset, remap, /clock, foreign bags, QoS,
topic selection, splitting and a recorder killed mid-run."""

from __future__ import annotations

import re
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from excavator_bags.format import typestore
from excavator_bags.recover import recover
from excavator_bags.writer import BagWriter
from excavator_ros import qos
from stack import REPO, spin
from test_bags import joint_state

SENSOR_STREAM = qos.stream()

pytestmark = pytest.mark.integration
BIN = REPO / ".venv" / "bin"
MS = 1_000_000
# Gaps alternate 10, 40 and 25 ms: 120 messages over 3 s of bag time.
GAPS_MS = [10, 40, 25] * 40


def timing_bag(path):
    t = 0
    with BagWriter(path) as bag:
        for i, gap in enumerate(GAPS_MS):
            t += gap * MS
            bag.write("/play/joints", "sensor_msgs/msg/JointState", t, joint_state(t, ["a"], [float(i)], [0.0], [0.0]))
            bag.write("/play/other", "sensor_msgs/msg/JointState", t, joint_state(t, ["b"], [0.0], [0.0], [0.0]))
    return path


def play(node, env, bag, *args, topic="/play/joints", seconds=30.0, stop_when=None):
    """Run the player while the probe records (publish time [s], message) on ``topic``.

    The publish time is the sample's source timestamp, taken by the player's middleware when it
    wrote the sample: it measures the player's timing, not the probe's own scheduling.

    ``stop_when(got)`` returning true interrupts the player (SIGINT), as an operator would.
    """
    got: list[tuple[float, JointState]] = []
    sub = node.create_subscription(JointState, topic,
                                   lambda msg, info: got.append((info["source_timestamp"] / 1e9, msg)), 100)
    proc = subprocess.Popen([str(BIN / "excavator-bag"), "play", str(bag), "--wait-for-subscribers", "1", *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    started = time.monotonic()
    while proc.poll() is None and time.monotonic() - started < seconds:
        spin(node, 0.05)
        if stop_when is not None and stop_when(got):
            proc.send_signal(signal.SIGINT)
            stop_when = None
    spin(node, 0.3)
    _, err = proc.communicate(timeout=10)
    node.destroy_subscription(sub)
    assert proc.returncode == 0, err
    return got, err


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_playback_keeps_the_recorded_gaps(ros, tmp_path, rate):
    node, env = ros
    got, err = play(node, env, timing_bag(tmp_path / "bag"), "--rate", str(rate), "--topics", "/play/joints")
    assert len(got) == len(GAPS_MS), err
    assert [int(msg.position[0]) for _, msg in got] == list(range(len(GAPS_MS)))
    # Each message against its due time (the bag's schedule / rate), on the median offset: one late
    # message counts once (its two gaps would count it twice: one long, the next short).
    due_s = np.cumsum(GAPS_MS) / 1e3 / rate
    offset_s = np.array([t for t, _ in got]) - due_s
    error = np.abs(offset_s - np.median(offset_s)) * 1e3
    p90, worst = float(np.percentile(error, 90)), float(error.max())
    print(f"rate {rate}: publish time error median {np.median(error):.3f} ms, p90 {p90:.3f} ms, max {worst:.3f} ms")
    # Stated tolerance: 90 % of messages within 3 ms of their due time, none off by more than 15 ms.
    # Typically p90 is under 1 ms; on a virtual machine short of CPU (35 % steal time seen here) up
    # to 8 % of the player's wake-ups came 2-10 ms late.
    assert p90 < 3.0 and worst < 15.0, f"publish time error p90 {p90:.2f} ms, max {worst:.2f} ms"
    # The player's own account of its timing, in its summary line, tells the same story.
    reported = re.search(r"published late by p50 ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms", err)
    assert reported, err
    late_p50, late_p99, late_max = map(float, reported.groups())
    assert 0.0 <= late_p50 < 0.5 and late_p50 <= late_p99 <= late_max < 15.0, err
    total = got[-1][0] - got[0][0]
    assert total == pytest.approx(sum(GAPS_MS[1:]) / 1e3 / rate, rel=0.03)


def test_offset_duration_remap_and_clock(ros, tmp_path):
    node, env = ros
    bag = timing_bag(tmp_path / "bag")
    clocks: list[int] = []
    node.create_subscription(Clock, "/clock", lambda c: clocks.append(c.clock.sec * 10**9 + c.clock.nanosec),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    got, _ = play(node, env, bag, "--start-offset", "1.0", "--duration", "1.0", "--remap", "/play/joints:=/replayed",
                  "--clock", "50", "--topics", "/play/joints", topic="/replayed")
    stamps = [msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec for _, msg in got]
    first = GAPS_MS[0] * MS
    expected = [t for t in np.cumsum(GAPS_MS) * MS if first + 1000 * MS <= t <= first + 2000 * MS]
    assert stamps == [int(t) for t in expected]
    assert len(clocks) > 30 and clocks == sorted(clocks)
    assert first + 900 * MS <= clocks[0] <= first + 1200 * MS and clocks[-1] <= first + 2100 * MS


def test_loop_repeats_until_interrupted(ros, tmp_path):
    node, env = ros
    first_loop = sum(1 for t in np.cumsum(GAPS_MS) if t - GAPS_MS[0] <= 500)
    # Interrupted once the fifth loop has begun, however long discovery took.
    got, err = play(node, env, timing_bag(tmp_path / "bag"), "--duration", "0.5", "--loop", "--exclude", "other",
                    stop_when=lambda got: sum(int(msg.position[0]) == 0 for _, msg in got) >= 5)
    values = [int(msg.position[0]) for _, msg in got]
    assert values[:4 * first_loop] == list(range(first_loop)) * 4, err
    assert set(values) == set(range(first_loop)) and "stopped" in err


def test_a_bag_written_by_another_tool_plays(ros, tmp_path):
    from mcap_ros2.writer import Writer as McapRos2Writer
    node, env = ros
    path = tmp_path / "foreign.mcap"
    definition = ("std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
                  "================================================================================\n"
                  "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
                  "================================================================================\n"
                  "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")
    with path.open("wb") as stream:
        writer = McapRos2Writer(stream)
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", definition)
        for i in range(20):
            writer.write_message("/play/joints", schema, {"header": {"stamp": {"sec": 0, "nanosec": i * 50 * MS},
                                                                     "frame_id": ""},
                                                          "name": ["x"], "position": [i * 1.0], "velocity": [],
                                                          "effort": []}, log_time=i * 50 * MS)
        writer.finish()
    got, _ = play(node, env, path)
    assert [msg.position[0] for _, msg in got] == [float(i) for i in range(20)]


def record(env, bag, *args):
    return subprocess.Popen([str(BIN / "excavator-bag"), "record", "-o", str(bag), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


def publish_for(node, publishers, seconds, period_s=0.01):
    """Publish JointState samples numbered from 0 on every publisher; returns (count, last send time)."""
    count, end = 0, time.monotonic() + seconds
    while time.monotonic() < end:
        for pub in publishers:
            pub.publish(joint_state(count * 10 * MS, ["a"], [float(count)], [0.0], [0.0]))
        count += 1
        spin(node, period_s)
    return count, time.monotonic()


def test_recorder_stores_publisher_qos_selects_topics_and_splits(ros, tmp_path):
    node, env = ros
    best_effort = QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT)
    pubs = [node.create_publisher(JointState, "/sel/fast", best_effort),
            node.create_publisher(JointState, "/sel/slow", SENSOR_STREAM),
            node.create_publisher(JointState, "/other", SENSOR_STREAM)]
    bag = tmp_path / "bag"
    proc = record(env, bag, "--regex", "^/sel/", "--max-file-duration", "1.0", "--compression", "zstd")
    spin(node, 30.0, until=lambda: all(p.get_subscription_count() for p in pubs[:2]))
    count, _ = publish_for(node, pubs, 3.5)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == {"/sel/fast", "/sel/slow"}            # /other not selected
    fast_qos = topics["/sel/fast"]["topic_metadata"]["offered_qos_profiles"][0]
    assert fast_qos["reliability"] == "best_effort" and fast_qos["durability"] == "volatile"
    assert topics["/sel/slow"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert topics["/sel/slow"]["message_count"] >= count - 2
    assert len(info["relative_file_paths"]) >= 3
    with Reader(bag) as reader:
        assert sum(1 for _ in reader.messages()) == info["message_count"]
    assert "missed 0" in out


def test_recorder_killed_mid_run_loses_at_most_about_a_second(ros, tmp_path):
    node, env = ros
    pub = node.create_publisher(JointState, "/crash/joints", SENSOR_STREAM)
    bag = tmp_path / "bag"
    proc = record(env, bag, "--topics", "/crash/joints")
    spin(node, 30.0, until=lambda: pub.get_subscription_count() > 0)
    count, _ = publish_for(node, [pub], 4.0)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=10)
    result = recover(bag)
    with Reader(bag) as reader:
        values = [int(typestore().deserialize_cdr(raw, "sensor_msgs/msg/JointState").position[0])
                  for _, _, raw in reader.messages()]
    assert values == list(range(len(values)))                     # a gap-free prefix of what was sent
    lost_s = (count - len(values)) * 4.0 / count                  # at the rate actually published
    print(f"sent {count}, recovered {result.messages}: lost the last {count - len(values)} (~{lost_s:.2f} s)")
    assert len(values) > 100 and lost_s <= 1.2


def test_recorder_reads_a_known_topic_best_effort_once_a_best_effort_writer_appears(ros, tmp_path):
    from excavator_common import topics as names
    node, env = ros
    watched = [names.machine(names.JOINT_STATES), names.remote(names.JOINT_STATES)]   # read reliable at start
    reliable = [node.create_publisher(JointState, topic, SENSOR_STREAM) for topic in watched]
    bag = tmp_path / "bag"
    proc = record(env, bag, "--topics", *watched)
    spin(node, 30.0, until=lambda: all(p.get_subscription_count() for p in reliable))
    before, _ = publish_for(node, reliable, 1.0)
    # Best-effort writers join (as the two-host set-up's wireless link QoS does); the recorder must
    # switch each topic to a best-effort reader while it spins, and go on recording both writers.
    late = [node.create_publisher(JointState, topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
            for topic in watched]
    count = before
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        for pub in reliable:
            pub.publish(joint_state(count * 10 * MS, ["a"], [float(count)], [0.0], [0.0]))
        for pub in late:
            pub.publish(joint_state(count * 10 * MS, ["b"], [float(count)], [0.0], [0.0]))
        count += 1
        spin(node, 0.01)
    spin(node, 0.5)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    assert out.count("recording it best-effort") == len(watched), out
    with Reader(bag) as reader:
        by_writer: dict[tuple[str, str], list[int]] = {}
        for connection, _, raw in reader.messages([c for c in reader.connections if c.topic in watched]):
            msg = typestore().deserialize_cdr(raw, connection.msgtype)
            by_writer.setdefault((connection.topic, msg.name[0]), []).append(int(msg.position[0]))
    for topic in watched:
        first, second = by_writer[(topic, "a")], by_writer.get((topic, "b"), [])
        print(f"{topic}: reliable writer {len(first)} of {count} recorded, best-effort writer {len(second)} of "
              f"{count - before}")
        assert first == sorted(set(first)), "a sample recorded twice or out of order"
        assert first[:before] == list(range(before))                   # nothing lost before the switch
        assert len(first) >= count - 50 and len(second) >= (count - before) - 50   # at most 0.5 s at the switch
