"""The real stack, started through the launch scripts, checked from its bag."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from excavator_bags.analysis import read_messages, summarize_bag
from excavator_common import topics
from network_emulator import ns3_engine
from stack import REPO, Stack, alive

pytestmark = pytest.mark.integration

NS = 1_000_000_000


@pytest.fixture
def stack(tmp_path):
    s = Stack(tmp_path)
    yield s
    s.kill_everything()
    if shutil.which("fastdds"):
        subprocess.run(["fastdds", "shm", "clean"], capture_output=True)


def _stamps(bag, topic):
    return [(m.header.stamp.sec * NS + m.header.stamp.nanosec, t) for _, t, m in read_messages(bag, {topic})]


def thread_priorities(pid: int) -> set[tuple[int, int]]:
    """(scheduling policy, priority) of every thread of a process, as the kernel has them."""
    return {(os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority)
            for tid in os.listdir(f"/proc/{pid}/task")}


def test_mission_through_the_launch_scripts(stack):
    stack.start()
    # Every thread of the stack's nodes runs real-time where a process here may (the emulator's
    # release thread above the rest), each node at its place in the order of runtime.py.
    expected = {"plant": {45}, "velocity_controller": {44}, "position_controller": {40},
                "network_emulator": {40, 50}, "recorder": {20}, "camera": {25}}
    for node, priorities in expected.items():
        stack.wait_for_log(node, "scheduling: ", 10.0)
        threads = thread_priorities(stack.node_pid(node))
        if may_run_real_time():
            assert {policy for policy, _ in threads} == {os.SCHED_FIFO}, (node, threads)
            assert {priority for _, priority in threads} == priorities, (node, threads)
        else:
            assert threads == {(os.SCHED_OTHER, 0)}, (node, threads)
    result = stack.console("mission", str(REPO / "config" / "missions" / "short.yaml"), "--wait", "--timeout", "90")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "done" in result.stdout
    pids = stack.started_pids()
    stack.stop()
    assert len(pids) == 8 and not any(alive(p) for p in pids), "a node outlived its launch script"

    summary = summarize_bag(stack.bag)
    counts = summary["message_counts"]
    for topic in (*(topics.machine(t) for t in ("odom", "cmd_vel")), *(topics.remote(t) for t in ("odom", "cmd_vel")),
                  topics.WHEEL_STATES, topics.WHEEL_TORQUE_CMD, topics.BASE_STATUS, topics.MISSION,
                  topics.MISSION_STATUS, topics.BASE_REFERENCE, topics.PLANNED_PATH, topics.NETWORK_STATISTICS,
                  topics.TF, topics.TF_STATIC, topics.ROBOT_DESCRIPTION, topics.SCENE_MARKERS, topics.DIAGNOSTICS):
        assert counts.get(topic, 0) > 0, f"{topic} missing from the bag"

    # Clock-driven sampling: stamps exactly 0.05 s apart, sent (recorded) on time.
    odom = _stamps(stack.bag, topics.machine(topics.ODOM))
    stamp_steps = np.diff([s for s, _ in odom])
    assert set(stamp_steps.tolist()) == {50_000_000}
    # Receive times of the recorder also show its own lag: skip its first 2 s of catching up. The
    # recorder is the last of the stack's real-time threads: it receives a sample once the plant
    # and the emulator have done their work on it (median 4-5.3 ms here against 2.9-4 ms with
    # every thread ordinary, while the plant writes its samples sooner: bench/stack_realtime.py).
    latency_ms = np.array([(t - s) / 1e6 for s, t in odom if s >= odom[0][0] + 2 * NS])
    print(f"sample-to-record latency: median {np.median(latency_ms):.2f} ms, p99 {np.percentile(latency_ms, 99):.2f} ms")
    assert np.median(latency_ms) < 8.0 and np.percentile(latency_ms, 99) < 30.0

    err = summary["position_error_m"]
    print(f"distributed short mission: mean error {err['mean'] * 1000:.2f} mm, max {err['max'] * 1000:.2f} mm")
    assert summary["mission"]["state"] == "done"
    assert err["mean"] < 0.005 and err["max"] < 0.03

    # The emulator is the only place packets are lost: the bag's losses are exactly its drops.
    for name in ("odom", "cmd_vel"):
        link, reported = summary["links"][name], summary["emulator"][name]
        print(f"{name}: bag sent {link['sent']} lost {link['lost']}; emulator sent {reported['sent']} "
              f"dropped {reported['dropped']} in flight {reported['in_flight']}")
        assert link["unmatched_deliveries"] == 0 and link["before_first_delivery"] == 0
        assert link["sent"] == int(reported["sent"])
        assert link["lost"] == int(reported["dropped"])
        assert link["delivered"] == int(reported["delivered"])

    # The release thread says how it is scheduled: real time where a process here may have it.
    scheduling = summary["emulator"]["release thread"]["scheduling"]
    assert scheduling == ("SCHED_FIFO 50" if may_run_real_time() else "SCHED_OTHER (SCHED_FIFO not permitted)")

    # The report from this bag alone: every figure but the arm's (it only holds its pose under its
    # controller at the machine meanwhile), and its network section shows the same counts.
    from excavator_bags.report import FIGURES, write_report
    metrics = write_report([stack.bag], stack.tmp / "report")
    assert set(metrics["figures"]) == set(FIGURES) - {"arm_errors", "arm_torques"}
    report = (stack.tmp / "report" / "report.md").read_text()
    for name in ("odom", "cmd_vel"):
        reported = summary["emulator"][name]
        assert f"`{name}`: bag {reported['sent']} sent, {reported['dropped']} lost" in report


def may_run_real_time() -> bool:
    """Whether a thread of this process may take SCHED_FIFO (tried in a thread that then ends)."""
    result: list[bool] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            result.append(True)
        except OSError:
            result.append(False)
    thread = threading.Thread(target=attempt)
    thread.start()
    thread.join()
    return result[0]


def _children_of(pid: int) -> list[int]:
    """The processes ``pid`` has started, as the kernel lists them."""
    return [int(child) for children in Path(f"/proc/{pid}/task").glob("*/children")
            for child in children.read_text().split()]


@pytest.mark.skipif(not ns3_engine.available(), reason="ns-3 not installed: pip install '.[ns3]'")
def test_mission_over_ns3_in_real_time(tmp_path):
    overlay = tmp_path / "ns3.yaml"          # one 11 Mbps hop of 30 m, no fading: ns-3 delivers all
    overlay.write_text("network_emulator:\n  ros__parameters:\n" + "".join(
        f"    {d}:\n      channel:\n        model: ns3\n        scenario: fixed\n        fading: none\n"
        f"        payload_bytes: 0\n        seed: 1\n        machine_follows_base: true\n" for d in ("uplink", "downlink")))
    stack = Stack(tmp_path, overlay)
    try:
        stack.start()
        # ns-3 lagged the wall clock in its first second of real time (27-105 ms seen while its
        # process ran as ordinary load; 3-4 ms at the emulator's priority) and once held
        # the commands back long enough for the machine's watchdog (0.5 s): the machine then waits
        # for the operator's release, as it must, and the operator gives it before the mission.
        stack.wait_for_log("velocity_controller", "following remote commands", 30.0)
        # The ns-3 engine runs in a process of the emulator's own: its threads (the real-time
        # simulator's among them) run at the emulator's forwarding priority, not as ordinary load.
        emulator = stack.node_pid("network_emulator")
        engine_threads = {priority for child in _children_of(emulator) for priority in thread_priorities(child)}
        assert engine_threads == ({(os.SCHED_FIFO, 40)} if may_run_real_time() else {(os.SCHED_OTHER, 0)})
        time.sleep(2.0)
        if "no accepted control packet" in (stack.logs / "velocity_controller.log").read_text():
            print("the machine stopped during ns-3's start; released before the mission")
            assert stack.console("release").returncode == 0
        result = stack.console("mission", str(REPO / "config" / "missions" / "short.yaml"), "--wait", "--timeout", "90")
        assert result.returncode == 0 and "done" in result.stdout, result.stdout + result.stderr
        stack.stop()
    finally:
        stack.kill_everything()
    assert "ns-3 runs in real time" in (stack.logs / "network_emulator.log").read_text()
    engine = [dict((kv.key, kv.value) for kv in line.values) | {"level": line.level}
              for _, _, msg in read_messages(stack.bag, {topics.NETWORK_STATISTICS}) for line in msg.status
              if line.name == "ns3 engine"]
    assert len(engine) > 10 and all("lag_max_since_start_ms" in e for e in engine)
    # The machine's node follows the base from the fixed scenario's machine end, 30 m from the
    # remote side's: the mission's last way-point (2.5, 1.0) brings it to 27.5 m along and 1 m across.
    distances = [float(e["distance_m"]) for e in engine]
    print(f"end-node distance: first {distances[0]:.3f} m, last {distances[-1]:.3f} m")
    assert distances[0] == 30.0 and distances[-1] == pytest.approx(math.hypot(27.5, 1.0), abs=0.05)
    lags = [float(e["lag_p99_ms"]) for e in engine if "lag_p99_ms" in e]
    print(f"ns-3 lag behind the wall clock, p99 per second: median {np.median(lags):.2f} ms, worst {max(lags):.2f} ms")
    summary = summarize_bag(stack.bag)
    odom = summary["links"]["odom"]
    print(f"odom over ns-3: sent {odom['sent']} lost {odom['lost']}, delay {summary['emulator']['odom']}")
    assert summary["mission"]["state"] == "done"
    # The emulator counts what is still inside ns-3 when it stops as dropped; the bag's analysis may
    # leave those last samples out of its count. ns-3 also drops single packets of this one clean
    # hop (0-6 of about 330 with two busy loops beside the test, 10-25 of about 300 in full-suite
    # runs): its DSR hands a packet to the MAC only once the node's previous one for that next hop
    # has arrived (docs/network.md), and on a loaded machine an odometry message now and then goes
    # out right after a camera frame (7 KB, fragments for several ms of air at 11 Mbps). Every such
    # loss is counted by the emulator and seen as lost in the bag, never silently, and all but
    # three follow a camera frame within 10 ms (in a full-suite run: 15 of 15, within 6.2 ms, median 0.55).
    # How many do depends on the phase between the camera's timer and the odometry's, which a run
    # draws: 55 of 351 in one run, every one right after a frame. So the total is not bounded;
    # what is not explained by a frame is.
    dropped = int(summary["emulator"]["odom"]["dropped"])
    assert odom["sent"] > 200 and odom["lost"] <= dropped <= odom["lost"] + 3
    frames_at = sorted(t / 1e9 for _, t, _ in read_messages(stack.bag, {topics.machine(topics.CAMERA_IMAGE)}))
    delivered = {(m.header.stamp.sec, m.header.stamp.nanosec)
                 for _, _, m in read_messages(stack.bag, {topics.remote(topics.ODOM)})}
    samples = [(t / 1e9, (m.header.stamp.sec, m.header.stamp.nanosec))
               for _, t, m in read_messages(stack.bag, {topics.machine(topics.ODOM)})]
    # From a second after ns-3's first delivery: in its first second of real time ns-3 may still
    # lag (above) and lose what comes then (in one full-suite run 6 samples 0.05-0.30 s after it).
    through = [k for k, (_, stamp) in enumerate(samples) if stamp in delivered]
    settled = samples[through[0]][0] + 1.0
    lost_at = [t for t, stamp in samples[through[0]:through[-1] + 1] if stamp not in delivered and t >= settled]

    def after_a_frame(t: float) -> bool:
        before = [f for f in frames_at if f <= t]
        return bool(before) and t - before[-1] < 0.010
    unexplained = [t for t in lost_at if not after_a_frame(t)]
    print(f"odometry lost from a second after the first delivered to the last: {len(lost_at)}, "
          f"{len(unexplained)} not right after a camera frame")
    assert len(unexplained) <= 3, (unexplained, frames_at[:5])
    # Every drop but those of ns-3's first second and the last few still in it is one of those.
    assert dropped <= len(lost_at) + 10, (dropped, lost_at)
    # An Odometry message (about 750 bytes) needs its air time at 11 Mbps (>= 0.7 ms with preamble,
    # DIFS and backoff): what the emulator delivers went through ns-3's radio.
    assert float(summary["emulator"]["odom"]["delay_p50_ms"]) > 0.7


def _mission_in_background(stack: Stack) -> subprocess.Popen[str]:
    """The default mission from a console that waits for it, while the test acts on the stack."""
    return subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "mission",
                             str(REPO / "config" / "missions" / "default.yaml"), "--wait", "--timeout", "120"],
                            env=stack.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _dig(stack: Stack) -> Stack:
    """Start the stack, run the dig cycle from the console, stop in order."""
    try:
        stack.start()
        result = stack.console("dig", "--wait", "--timeout", "90")
        assert result.returncode == 0, result.stdout + result.stderr
        stack.stop()
    finally:
        stack.kill_everything()
    return stack


@pytest.mark.parametrize("network", ["ideal", "netem"])
def test_arm_dig_cycle_through_the_emulator(tmp_path, network):
    """The robust law at 100 Hz with its feedback through the emulator, for a full dig cycle."""
    params = [REPO / "config" / "network" / "ideal.yaml"] if network == "ideal" else []
    stack = _dig(Stack(tmp_path, *params, arm_controller_at="remote"))
    summary = summarize_bag(stack.bag)
    arm, link = summary["arm"], summary["links"]
    print(f"{network}: arm O3 error mean {arm['o3_error_m']['mean'] * 1e3:.2f} mm max "
          f"{arm['o3_error_m']['max'] * 1e3:.2f} mm, O4 mean {arm['o4_error_m']['mean'] * 1e3:.2f} mm; "
          f"{arm['periods_without_fresh_command']} of {arm['samples']} periods without a fresh command; "
          f"joint_states lost {link['joint_states']['lost']}, arm_torque_cmd lost {link['arm_torque_cmd']['lost']} "
          f"(+{link['arm_torque_cmd']['before_first_delivery']} before the first delivery)")
    assert arm["samples"] > 1500                        # the 16.5 s cycle at 100 Hz, plus start and stop
    if network == "ideal":
        assert arm["o3_error_m"]["mean"] < 0.01 and arm["o4_error_m"]["mean"] < 0.03
    else:
        # 5 +/- 2 ms each way plus the real local hops puts the paper's gains at the edge of their
        # delay margin (see bench/arm_delay.py): the loop must stay bounded, not batch-accurate.
        assert arm["o3_error_m"]["mean"] < 0.2 and arm["o3_error_m"]["max"] < 1.0
    for name in ("joint_states", "arm_torque_cmd"):
        assert link[name]["lost"] == int(summary["emulator"][name]["dropped"])
    if network == "ideal":
        assert link["joint_states"]["lost"] == 0


def test_arm_dig_cycle_with_the_controller_at_the_machine(tmp_path):
    """Only the goal and the status cross the (netem) network; the loop itself is local."""
    stack = _dig(Stack(tmp_path, arm_controller_at="machine"))
    summary = summarize_bag(stack.bag)
    arm, counts = summary["arm"], summary["message_counts"]
    assert "at the machine side" in (stack.logs / "arm_controller.log").read_text()
    assert counts.get(topics.remote(topics.ARM_TORQUE_CMD), 0) == 0, "the loop crossed the network"
    assert counts[topics.machine(topics.ARM_GOAL)] == 1 and counts[topics.remote(topics.ARM_STATUS)] > 0
    print(f"machine placement: arm O3 error mean {arm['o3_error_m']['mean'] * 1e3:.2f} mm max "
          f"{arm['o3_error_m']['max'] * 1e3:.2f} mm; {arm['periods_without_fresh_command']} of "
          f"{arm['samples']} periods without a fresh command")
    assert arm["o3_error_m"]["mean"] < 0.01


def test_estop_is_latched_until_released(stack):
    stack.start()
    console = _mission_in_background(stack)
    try:
        stack.wait_for_log("position_controller", "mission 1: running", 60.0)
        time.sleep(4.0)
        engaged = time.time()
        assert stack.console("estop").returncode == 0
        time.sleep(2.0)
        released = time.time()
        assert stack.console("release").returncode == 0
        time.sleep(1.5)
        out, _ = console.communicate(timeout=10)
    finally:
        if console.poll() is None:
            console.kill()
            console.wait()
    stack.stop()
    assert "aborted" in out, out       # the remote side aborts the mission on the operator's e-stop
    status = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, {kv.key: kv.value for kv in m.status[0].values})
              for _, _, m in read_messages(stack.bag, {topics.BASE_STATUS})]
    estop = [t for t, v in status if v["state"] == "estop"]
    assert estop, "the machine never entered the e-stop state"
    # The console repeats the e-stop for 1 s; the release comes from a second console at least 2 s
    # later. Latched: the machine stays stopped well after the last e-stop message, until released.
    engage_log = [t / NS for _, t, m in read_messages(stack.bag, {topics.remote(topics.ESTOP)}) if m.data]
    print(f"e-stop held {estop[-1] - estop[0]:.2f} s on the machine; last e-stop message "
          f"{estop[-1] - engage_log[-1]:.2f} s before the release took effect")
    assert engaged < engage_log[0] < released
    assert estop[-1] - estop[0] > 2.0 and estop[-1] > engage_log[-1] + 1.0
    assert all(float(v["v_ref_m_s"]) == 0.0 for t, v in status if estop[0] <= t <= estop[-1])
    assert any(v["state"] == "running" for t, v in status if t > estop[-1])
