"""The machine defends its command path, asserted from the bag of the real stack.

One run meets every intrusion in turn while the default mission runs: a foreign mission, a
200 000-pose mission, commands stamped an hour ahead through the emulator, the emulator frozen
for 2 s, a 1 kHz e-stop toggle, and an out-of-workspace mission from a console. Another run
freezes the emulator under the automatic resume policy of the MANET presets; a third kills the
recorder six times while an observer watches the machine's pose stream.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from contextlib import contextmanager

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Path
from rclpy.serialization import serialize_message
from std_msgs.msg import Bool

from excavator_bags.analysis import read_messages
from excavator_common import codec, names, topics
from excavator_common.values import PathValue, VelocityCommand
from excavator_ros import qos
from excavator_ros.runtime import publisher_names
from stack import REPO, Stack

pytestmark = pytest.mark.integration
NS = 1_000_000_000
LIMIT_M_S = 0.3                    # the mission's speed limit (config/excavator.yaml)
# The base may pass the limit by the velocity loop's overshoot when it recovers from a machine-side
# stall (the wheel brake took over): at most 14 % in tests/test_sides.py, whatever the stall.
SPEED_BOUND_M_S = 1.2 * LIMIT_M_S


def publish_for(publisher, make, seconds: float, period_s: float) -> int:
    """Publish ``make(k)`` every ``period_s`` for ``seconds``, sleeping in between (a flooding console
    runs on the operator's station; here it shares the two cores with the stack, so it must not
    also spin a core)."""
    count, end, next_t = 0, time.monotonic() + seconds, time.monotonic()
    while time.monotonic() < end:
        publisher.publish(make(count))
        count += 1
        next_t += period_s
        time.sleep(max(0.0, next_t - time.monotonic()))
    return count


def wait_matched(node, publisher, count: int = 1, timeout_s: float = 20.0) -> None:
    import rclpy
    end = time.monotonic() + timeout_s
    while publisher.get_subscription_count() < count and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    rclpy.spin_once(node, timeout_sec=0.5)


def statuses(bag, topic):
    return [(t / NS, m.status[0].message, {kv.key: kv.value for kv in m.status[0].values})
            for _, t, m in read_messages(bag, {topic}) if m.status]


def log_times(bag, topic):
    return np.array([t / NS for _, t, _ in read_messages(bag, {topic})])


def sample_stamps(bag, topic):
    """The header stamps [s] of ``topic``'s messages, the future-stamped ones of an injector left out."""
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec / NS for _, _, m in read_messages(bag, {topic})])
    return stamps[stamps < time.time()]


def overlay(tmp_path, text: str):
    path = tmp_path / "overlay.yaml"
    path.write_text(text)
    return path


@contextmanager
def running(tmp_path, *params, **env):
    stack = Stack(tmp_path, *params)
    stack.env.update(env)
    try:
        stack.start()
        yield stack
    finally:
        stack.kill_everything()
        subprocess.run([str(REPO / ".venv" / "bin" / "fastdds"), "shm", "clean"], capture_output=True)


def freeze(stack: Stack, seconds: float) -> tuple[float, float]:
    """SIGSTOP the network emulator for ``seconds``, then SIGCONT: its queues hold a backlog."""
    pid = stack.node_pid("network_emulator")
    os.kill(pid, signal.SIGSTOP)
    stopped = time.time()
    time.sleep(seconds)
    os.kill(pid, signal.SIGCONT)
    return stopped, time.time()


def test_every_intrusion_is_refused_and_nothing_disturbs_control(tmp_path):
    # The command injector may send on /remote/cmd_vel past the emulator, so that its commands
    # stamped an hour ahead meet the machine's own check. The links lose nothing of their own (the
    # default 2 % on each would leave three samples in a row unanswered in about 1 run of 100 by
    # chance): a sample unanswered here is one the intrusions cost.
    extra = overlay(tmp_path, "network_emulator:\n  ros__parameters:\n"
                              "    uplink:\n      channel: {loss_probability: 0.0}\n"
                              "    downlink:\n      channel: {loss_probability: 0.0}\n      senders:\n"
                              "        cmd_vel: [position_controller, cmd_injector]\n")
    with running(tmp_path, extra) as stack:
        console = stack.start_mission()
        stack.wait_for_log("position_controller", "mission 1: running", 60.0)
        time.sleep(3.0)
        marks = {}
        with stack.probe("intruder") as node:
            pub = node.create_publisher(Path, topics.MISSION, qos.LATCHED_STATE)
            wait_matched(node, pub, 2)
            pub.publish(codec.encode(topics.MISSION, PathValue(time.time_ns(), ((50.0, 0.0, 0.0),))))
            time.sleep(1.0)
            marks["oversized"] = time.time()
            pub.publish(serialize_message(Path(poses=[PoseStamped() for _ in range(200_000)])))
            time.sleep(2.0)
        marks["intruder_left"] = time.time()
        with stack.probe("cmd_injector") as node:
            pub = node.create_publisher(TwistStamped, topics.remote(topics.CMD_VEL), qos.stream())
            wait_matched(node, pub, 2)
            marks["future"] = time.time()
            future = publish_for(pub, lambda k: codec.encode(topics.remote(topics.CMD_VEL), VelocityCommand(
                time.time_ns() + 3600 * NS, 1.0, 0.0)), 2.0, 0.05)
        marks["freeze"], marks["thaw"] = freeze(stack, 2.0)
        out, _ = console.communicate(timeout=60)
        assert "aborted" in out, out                    # the remote side aborted on the machine's stop
        time.sleep(1.5)
        assert stack.console("release").returncode == 0
        time.sleep(1.0)
        with stack.probe(names.OPERATOR_CONSOLE) as node:   # a misbehaving console
            pub = node.create_publisher(Bool, topics.remote(topics.ESTOP), qos.stream())
            wait_matched(node, pub, 2)
            marks["flood"] = time.time()
            publish_for(pub, lambda k: serialize_message(Bool(data=k % 2 == 0)), 2.0, 0.001)
            marks["flood_end"] = time.time()
            time.sleep(2.0)
            missions = node.create_publisher(Path, topics.MISSION, qos.LATCHED_STATE)
            wait_matched(node, missions, 2)
            missions.publish(codec.encode(topics.MISSION, PathValue(time.time_ns(), ((3.0, 0.0, 0.0), (30.0, 0.0, 0.0)))))
            time.sleep(1.5)
        stack.stop()

    bag = stack.bag
    base = statuses(bag, topics.BASE_STATUS)
    speeds = [abs(float(v["v_m_s"])) for _, _, v in base]
    peak_t = base[int(np.argmax(speeds))][0]
    print(f"peak base speed {max(speeds):.3f} m/s ("
          + ", ".join(f"{peak_t - t:+.2f} s from {name}" for name, t in marks.items())
          + f"); peak setpoint {max(float(v['v_ref_m_s']) for _, _, v in base):.3f}")
    assert max(speeds) <= SPEED_BOUND_M_S
    assert max(float(v["v_ref_m_s"]) for _, _, v in base) <= LIMIT_M_S     # no refused command was tracked
    final = base[-1][2]
    assert int(final["refused_future"]) >= future - 2, final

    mission = statuses(bag, topics.MISSION_STATUS)
    refusals = [v.get("last_refusal", "") for _, _, v in mission]
    assert any("['intruder'] not allowed" in r for r in refusals)
    assert any("200000 poses" in r for r in refusals)
    # Control went on: the machine received an answer to (nearly) every sample, by the samples the
    # commands answer (their stamps), while the 11 MB mission was in the network.
    answered = np.sort(sample_stamps(bag, topics.machine(topics.CMD_VEL)))
    window = answered[(answered > marks["oversized"] - 1.0) & (answered < marks["intruder_left"] + 1.0)]
    print(f"longest gap between the samples answered at the machine around the 200 000-pose mission: "
          f"{np.diff(window).max() * 1e3:.0f} ms")
    # The gaps are whole odometry periods (50 ms): at most three samples in a row unanswered while
    # the 11 MB mission's fragments fill the readers' socket buffers. Eight runs of this test here,
    # four with the nodes spinning one callback per spin_once and four in 0.1 s slices, gave 50-200
    # ms either way; the bound is on the samples, half a period clear of float rounding.
    assert np.diff(window).max() < 4.5 * 0.05, "the oversized mission disturbed control"

    states = [(t, v["state"]) for t, _, v in base]
    assert any(s == "comm_lost" for t, s in states if marks["freeze"] < t < marks["thaw"] + 1.0)
    assert any(s == "awaiting_enable" for t, s in states if marks["thaw"] < t)
    after_flood = [s for t, s in states if marks["flood_end"] + 0.2 < t < marks["flood_end"] + 1.9]
    assert after_flood and set(after_flood) == {"estop"}, "a flood of toggles must leave the e-stop latched"

    # The plant's sampling clock never faltered (header stamps), and the recorder got every sample
    # in time, through the 200 000-pose mission (11 MB) and the flood.
    odom = np.array([(t / NS, m.header.stamp.sec + m.header.stamp.nanosec / NS)
                     for _, t, m in read_messages(bag, {topics.machine(topics.ODOM)})])
    stamp_gaps, received_gaps = np.diff(odom[:, 1]), np.diff(odom[:, 0])
    flood = odom[(odom[:, 0] > marks["flood"] - 0.5) & (odom[:, 0] < marks["flood_end"] + 0.5), 0]
    # The 11 MB mission is in the network until the intruder leaves: its writer resends the fragments
    # that overflow the readers' 4 MB socket buffers, and a reliable sample of another topic lost
    # among them waits for its writer's next heartbeat (100 ms, config/fastdds.xml). So the
    # recorder's receive of odometry may lag then (the recorder, not the machine: the stamps above
    # stay steady).
    big = (odom[1:, 0] > marks["oversized"] - 0.5) & (odom[1:, 0] < marks["intruder_left"] + 0.5)
    # At the thaw the emulator releases its 2 s backlog at once and every node answers it; the
    # recorder, an ordinary process, may lag then too (up to 288 ms seen on a loaded machine).
    burst = big | ((odom[1:, 0] > marks["thaw"]) & (odom[1:, 0] < marks["thaw"] + 1.0))
    print(f"/machine/odom: sample interval {stamp_gaps.min() * 1e3:.1f}-{stamp_gaps.max() * 1e3:.1f} ms, "
          f"recorder delay up to {(odom[:, 0] - odom[:, 1]).max() * 1e3:.0f} ms, longest gap as recorded "
          f"{received_gaps[~burst].max() * 1e3:.0f} ms ({np.diff(flood).max() * 1e3:.0f} ms around the e-stop "
          f"flood, {received_gaps[burst].max() * 1e3:.0f} ms while the 11 MB mission was in the network or the "
          f"backlog left at the thaw)")
    worst = odom[1:, 0][~burst][np.argmax(received_gaps[~burst])]
    print("the longest gap ended " + ", ".join(f"{worst - t:+.2f} s from {name}" for name, t in marks.items()))
    assert stamp_gaps.max() < 0.075 and stamp_gaps.min() > 0.025
    # The recorder runs below every other node (SCHED_FIFO 20): its receive waits for theirs. On this
    # 2-core virtual machine (up to 35 % of the CPU taken by the hypervisor) the longest gap as
    # recorded was 65-172 ms in ten runs, and up to 140 ms in a quiet stack without intrusions.
    assert received_gaps[~burst].max() < 0.3 and np.diff(flood).max() < 0.3
    assert received_gaps[burst].max() < 1.0
    assert any("outside the workspace" in msg for _, msg, _ in mission[-3:])


def test_a_frozen_emulator_under_automatic_resume_never_makes_the_base_sprint(tmp_path):
    manet_policy = overlay(tmp_path, "velocity_controller:\n  ros__parameters:\n    loop: {resume_policy: automatic}\n"
                                     "position_controller:\n  ros__parameters:\n    mission: {comm_loss_abort_s: 0.0}\n")
    with running(tmp_path, manet_policy) as stack:
        console = stack.start_mission("short")
        stack.wait_for_log("position_controller", "mission 1: running", 60.0)
        time.sleep(5.0)                  # under way at cruising speed (the short mission lasts about 15 s)
        freeze(stack, 2.0)
        out, _ = console.communicate(timeout=120)
        stack.stop()
    assert "done" in out, out
    assert "re-planned from the machine's pose" in (stack.logs / "position_controller.log").read_text()
    speeds = [abs(float(v["v_m_s"])) for _, _, v in statuses(stack.bag, topics.BASE_STATUS)]
    print(f"automatic resume: peak base speed {max(speeds):.3f} m/s (mission limit {LIMIT_M_S} m/s)")
    assert max(speeds) <= SPEED_BOUND_M_S


def spin_until(executor, done) -> None:
    while not done.is_set():
        executor.spin_once(timeout_sec=0.05)


def test_killing_the_recorder_never_stalls_the_machine(tmp_path):
    """A reader killed mid-stream must not stall the writers it was matched with: the plant's
    odometry writer keeps writing on time, by the source timestamps (taken by the plant's
    middleware as it writes each sample) an observer receives."""
    import threading

    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    with running(tmp_path, EXCAVATOR_MAX_RESTARTS="20") as stack, stack.probe("odom_observer") as node:
        samples: list[tuple[float, float]] = []        # (written, received) [s]
        node.create_subscription(Odometry, topics.machine(topics.ODOM), lambda _, info: samples.append(
            (info["source_timestamp"] / NS, info["received_timestamp"] / NS)), qos.stream())
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        done = threading.Event()
        spinner = threading.Thread(target=spin_until, args=(executor, done))
        spinner.start()
        try:
            time.sleep(3.0)
            kills = []
            for i in range(6):
                os.kill(stack.node_pid("recorder"), signal.SIGKILL)
                kills.append(time.time())
                stack.wait_for_log("record", f"restart {i + 1} of", 20.0)
                time.sleep(2.0)
            time.sleep(1.0)
        finally:
            done.set()
            spinner.join()
            executor.shutdown()
        stack.stop()
    written, received = (np.array(column) for column in zip(*samples))
    gaps, received_gaps = np.diff(written), np.diff(received)
    around = [gaps[(written[1:] > k - 0.5) & (written[1:] < k + 2.0)].max() for k in kills]
    print(f"{len(kills)} recorder kills: longest /machine/odom write gap around each "
          f"{[round(g * 1e3) for g in around]} ms, {gaps.max() * 1e3:.0f} ms overall; the observer's longest "
          f"receive gap {received_gaps.max() * 1e3:.0f} ms")
    assert written[0] < kills[0] - 1.0 and written[-1] > kills[-1] + 2.0
    assert max(around) <= 0.1 and gaps.max() <= 0.1


def test_the_sender_query_names_every_publisher_of_the_resolved_topic(ros):
    # The authority check asks the graph who publishes on the topic a subscription actually reads
    # (remapped here), as rclpy's own query does, without its per-endpoint objects.
    from rclpy.node import Node
    probe, _ = ros
    reader = Node("reader", cli_args=["--ros-args", "-r", "/alias:=/machine/cmd_vel"])
    allowed, intruder = Node("position_controller"), Node("intruder")
    try:
        sub = reader.create_subscription(TwistStamped, "/alias", lambda _: None, qos.stream())
        assert sub.topic_name == "/machine/cmd_vel"
        allowed.create_publisher(TwistStamped, "/machine/cmd_vel", qos.stream())
        allowed.create_publisher(TwistStamped, "/alias", qos.stream())          # another topic

        def settle(count: int) -> list[str]:
            end = time.monotonic() + 10.0
            while sub.get_publisher_count() < count and time.monotonic() < end:
                time.sleep(0.05)
            return publisher_names(reader, sub)

        assert settle(1) == ["position_controller"]
        intruder.create_publisher(TwistStamped, "/machine/cmd_vel", qos.stream())
        names_now = settle(2)
        assert sorted(names_now) == ["intruder", "position_controller"]
        assert sorted(names_now) == sorted(i.node_name for i in reader.get_publishers_info_by_topic("/alias"))
    finally:
        for node in (reader, allowed, intruder):
            node.destroy_node()
