"""Bad input at the process level: a NaN torque never reaches the plant; a bad mission is never sent."""

from __future__ import annotations

import math
import signal
import subprocess
import time

import pytest
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from excavator_common import codec, topics
from excavator_common.values import JointSample, PoseSample, TorqueCommand
from excavator_ros import qos
from stack import REPO
from stack import spin as _spin

LATCHED_STATE = qos.LATCHED_STATE

pytestmark = pytest.mark.integration
BIN = REPO / ".venv" / "bin"


def _console_while_spinning(node: Node, env: dict[str, str], *args: str) -> tuple[int, str]:
    """Run the console to completion while the probe keeps receiving; (exit code, stderr)."""
    proc = subprocess.Popen([str(BIN / "excavator-console"), *args, "--ros-args",
                             "--params-file", str(REPO / "config" / "excavator.yaml")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while proc.poll() is None:
        _spin(node, 0.1)
    _spin(node, 1.0)
    return proc.returncode, proc.stderr.read()


def test_nan_torque_does_not_disturb_the_plant(ros, tmp_path):
    node, env = ros
    poses: list[tuple[float, float, float]] = []
    odom = topics.machine(topics.ODOM)
    node.create_subscription(Odometry, odom, lambda data: poses.append(_pose(codec.decode(odom, data))),
                             qos.stream(), raw=True)
    pub = node.create_publisher(JointState, topics.WHEEL_TORQUE_CMD, qos.stream())
    log = open(tmp_path / "plant.log", "wb")
    plant = subprocess.Popen([str(BIN / "excavator-plant"), "--ros-args", "-p", "plant.start_delay_s:=0.0",
                              "-p", "authority.wheel_torque_publishers:=[test_probe]"],
                             env=env, stdout=log, stderr=subprocess.STDOUT)

    def torque(*effort, names=topics.WHEEL_JOINTS, stamp=None):
        msg = JointState(name=list(names), effort=list(effort))
        t = time.time_ns() if stamp is None else stamp
        msg.header.stamp.sec, msg.header.stamp.nanosec = t // 1_000_000_000, t % 1_000_000_000
        return serialize_message(msg)
    try:
        _spin(node, 30.0, until=lambda: len(poses) > 5 and pub.get_subscription_count() > 0)
        assert poses, "the plant published no pose"
        huge = serialize_message(JointState(name=[f"j{i}" for i in range(100_000)]))
        started = time.monotonic()
        for _ in range(50):
            for data in (torque(math.nan, 0.1), torque(math.inf, math.inf), torque(0.5, names=["right_wheel_joint"]),
                         torque(0.5, 0.5, stamp=0), torque(0.5, 0.5, stamp=time.time_ns() + 3600 * 10**9),
                         b"\x00\x01garbage", huge):
                pub.publish(data)
            _spin(node, 0.01)
        bad_for_s = time.monotonic() - started
        _spin(node, 1.0)
        assert plant.poll() is None, "the plant died on a bad command"
        assert all(all(math.isfinite(v) for v in p) for p in poses)
        assert max(math.hypot(x, y) for x, y, _ in poses) == 0.0, "a bad command moved the base"
        pub.publish(torque(0.2, 0.2))
        _spin(node, 1.0)
        assert poses[-1][0] > 0.01, "a valid command after the bad ones was not applied"
    finally:
        plant.send_signal(signal.SIGTERM)
        plant.wait(timeout=10)
        log.close()
    lines = (tmp_path / "plant.log").read_text().splitlines()
    refusals = [line for line in lines if "refused excavator_plant" in line]
    for reason in ("malformed", "stale", "future", "oversized"):
        count = sum(f"({reason})" in line for line in refusals)
        assert 1 <= count <= math.ceil(bad_for_s) + 2, \
            f"expected at most one line per second for {reason} over {bad_for_s:.1f} s, got {count}"
    assert max(len(line) for line in lines) < 600, "a log line grew with the bad message"
    assert any("exceeds the 4096-byte limit" in line for line in refusals)


def _pose(sample: PoseSample) -> tuple[float, float, float]:
    return sample.x, sample.y, sample.theta


@pytest.mark.parametrize("body, message", [
    ("mission:\n  waypoints:\n    - [1, .nan]\n", "waypoint 1: y = nan is not finite"),
    ("mission:\n  waypoints:\n    - [1, 1]\n    - [50, 1]\n", "waypoint 2 (50.0, 1.0) is outside the workspace"),
    ("mission:\n  waypoints: []\n", "at least one waypoint"),
    ("mission:\n  waypoints: [[1, 2], oops]\n", "waypoint 2: expected [x, y]"),
])
def test_console_refuses_bad_missions_and_sends_nothing(ros, tmp_path, body, message):
    node, env = ros
    received: list[bytes] = []
    node.create_subscription(Path, topics.MISSION, received.append, LATCHED_STATE, raw=True)
    mission = tmp_path / "bad.yaml"
    mission.write_text(body)
    returncode, stderr = _console_while_spinning(node, env, "mission", str(mission))
    assert returncode == 2
    assert message in stderr and "nothing was sent" in stderr
    assert "Traceback" not in stderr
    assert received == []


def test_arm_controller_keeps_its_last_command_on_malformed_joint_states(ros, tmp_path):
    node, env = ros
    commands: list[TorqueCommand] = []
    cmd_topic, state_topic = topics.remote(topics.ARM_TORQUE_CMD), topics.remote(topics.JOINT_STATES)
    node.create_subscription(JointState, cmd_topic, lambda data: commands.append(codec.decode(cmd_topic, data)),
                             qos.stream(), raw=True)
    pub = node.create_publisher(JointState, state_topic, qos.stream())
    log = open(tmp_path / "arm.log", "wb")
    ctrl = subprocess.Popen([str(BIN / "excavator-arm-controller"), "--ros-args", "--params-file",
                             str(REPO / "config" / "excavator.yaml"),
                             "-p", "arm_controller:goals.sample_publishers:=[test_probe]"],
                            env=env, stdout=log, stderr=subprocess.STDOUT)

    def sample(names, q, dq):
        msg = JointState(name=list(names), position=list(q), velocity=list(dq))
        t = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = t // 1_000_000_000, t % 1_000_000_000
        return serialize_message(msg)
    good = codec.encode(state_topic, JointSample(time.time_ns(), (0.5, -1.2, -0.8), (0.0, 0.0, 0.0), ()))
    try:
        _spin(node, 30.0, until=lambda: pub.get_subscription_count() > 0 and node.count_publishers(
            topics.remote(topics.ARM_TORQUE_CMD)) > 0)
        _spin(node, 1.0)
        pub.publish(good)
        _spin(node, 5.0, until=lambda: len(commands) == 1)
        assert len(commands) == 1
        for _ in range(25):
            for data in (sample(topics.ARM_JOINTS, (math.nan, -1.2, -0.8), (0.0, 0.0, 0.0)),
                         sample(topics.ARM_JOINTS, (0.5, -1.2), (0.0, 0.0)),
                         sample(["boom_joint", "stick_joint", "wrist"], (0.5, -1.2, -0.8), (0.0, 0.0, 0.0)),
                         sample([], (), ())):
                pub.publish(data)
            _spin(node, 0.01)
        _spin(node, 1.0)
        assert ctrl.poll() is None, "the arm controller died on a malformed joint state"
        assert len(commands) == 1, "a malformed joint state produced a command"
        pub.publish(sample(topics.ARM_JOINTS, (0.5, -1.2, -0.8), (0.0, 0.0, 0.0)))
        _spin(node, 5.0, until=lambda: len(commands) == 2)
        assert len(commands) == 2 and all(math.isfinite(t) for t in commands[-1].torque)
    finally:
        ctrl.send_signal(signal.SIGTERM)
        ctrl.wait(timeout=10)
        log.close()
    text = (tmp_path / "arm.log").read_text()
    assert 1 <= text.count("refused arm_controller (malformed)") <= 3, text


@pytest.mark.parametrize("body, message", [
    ("arm_goal:\n  key_poses:\n    - {time_s: 3.0, q: [1.5, -1.2, -0.8]}\n",
     "boom_joint = 1.500 rad is outside its limits"),
    ("arm_goal:\n  key_poses:\n    - {time_s: 3.0, q: [0.5, .nan, -0.8]}\n", "stick = nan is not finite"),
    ("arm_goal:\n  key_poses:\n    - {time_s: 0.0, q: [0.5, -1.2, -0.8]}\n", "must be after the start"),
    ("arm_goal:\n  key_poses: []\n", "non-empty 'key_poses:'"),
])
def test_console_refuses_bad_arm_goals_and_sends_nothing(ros, tmp_path, body, message):
    node, env = ros
    from trajectory_msgs.msg import JointTrajectory
    received: list[bytes] = []
    node.create_subscription(JointTrajectory, topics.remote(topics.ARM_GOAL), received.append, LATCHED_STATE, raw=True)
    goal = tmp_path / "goal.yaml"
    goal.write_text(body)
    returncode, stderr = _console_while_spinning(node, env, "arm-goal", str(goal))
    assert returncode == 2 and message in stderr and "Traceback" not in stderr, stderr
    assert received == []


def test_live_link_reconfiguration_rejects_bad_values_and_applies_good_ones(ros, tmp_path):
    node, env = ros
    got: list[float] = []
    node.create_subscription(Odometry, topics.remote(topics.ODOM), lambda _m: got.append(time.monotonic()),
                             qos.stream(), raw=True)
    pub = node.create_publisher(Odometry, topics.machine(topics.ODOM), qos.stream())
    log = open(tmp_path / "emulator.log", "wb")
    emulator = subprocess.Popen([str(BIN / "excavator-network-emulator"), "--ros-args", "--params-file",
                                 str(REPO / "config" / "excavator.yaml"), "--params-file",
                                 str(REPO / "config" / "network" / "ideal.yaml"),
                                 "-p", "network_emulator:uplink.senders.odom:=[test_probe]"],
                                env=env, stdout=log, stderr=subprocess.STDOUT)
    sample = codec.encode(topics.machine(topics.ODOM), PoseSample(0, 0.0, 0.0, 0.0, 0.0, 0.0))

    def traffic(seconds: float) -> int:
        before, end = len(got), time.monotonic() + seconds
        while time.monotonic() < end:
            pub.publish(sample)
            _spin(node, 0.01)
        _spin(node, 0.3)
        return len(got) - before

    def link(*settings: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(BIN / "excavator-console"), "link", *settings], env=env,
                              capture_output=True, text=True, timeout=60)
    try:
        _spin(node, 30.0, until=lambda: pub.get_subscription_count() > 0 and node.count_publishers(
            topics.remote(topics.ODOM)) > 0)
        assert traffic(1.0) > 20
        bad = link("uplink.channel.model=netem", "uplink.channel.loss_probability=1.5")
        assert bad.returncode == 2 and "loss_probability must be in [0, 1]" in bad.stderr, bad.stderr
        assert traffic(1.0) > 20, "a refused change disturbed the running channel"
        frozen = link("statistics_period_s=2.0")
        assert frozen.returncode == 2 and "cannot change while running" in frozen.stderr
        good = link("uplink.channel.model=netem", "uplink.channel.loss_probability=1.0")
        assert good.returncode == 0, good.stderr
        assert traffic(1.0) == 0, "loss_probability 1.0 still delivered packets"
        wrong_rate = link("uplink.channel.model=manet", "uplink.channel.data_rate_mbps=3.0")
        assert wrong_rate.returncode == 2 and "data_rate_mbps must be one of" in wrong_rate.stderr
        one_way = link("uplink.channel.model=manet", "uplink.channel.scenario=fixed", "uplink.channel.data_rate_mbps=2.0")
        assert one_way.returncode == 2 and "one radio network for both directions" in one_way.stderr, one_way.stderr
        both = [f"{d}.channel.{k}" for d in ("uplink", "downlink") for k in
                ("model=manet", "scenario=fixed", "data_rate_mbps=2.0", "seed=1")]
        radio = link(*both)
        assert radio.returncode == 0, radio.stderr
        assert traffic(1.0) > 20, "one hop over the MANET model at 30 m should deliver"
        assert link("uplink.channel.model=ideal", "downlink.channel.model=ideal").returncode == 0
        assert traffic(1.0) > 20
        bad_class = link("uplink.classes.odom=urgent")
        assert bad_class.returncode == 2 and "uplink.classes.odom: 'urgent' is not a traffic class" in bad_class.stderr
        bad_limit = link("uplink.queue_limits.video=0")
        assert bad_limit.returncode == 2 and "queue_limits.video must be a whole number" in bad_limit.stderr
        foreign = link("uplink.classes.no_such_flow=video")
        assert foreign.returncode == 2 and "not among uplink.topics" in foreign.stderr
        assert traffic(1.0) > 20, "a refused queue change disturbed the running link"
        assert link("uplink.scheduling=fifo", "uplink.queue_limits.state=10").returncode == 0
        assert traffic(1.0) > 20
        live_ns3 = link("uplink.channel.model=ns3", "downlink.channel.model=ns3")
        assert live_ns3.returncode == 2 and "chosen, with its parameters, when the emulator starts" in live_ns3.stderr
        assert traffic(1.0) > 20
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.wait(timeout=10)
        log.close()
    assert "uplink channel reconfigured" in (tmp_path / "emulator.log").read_text()
    assert "uplink queueing reconfigured" in (tmp_path / "emulator.log").read_text()
