"""Soak and load: the full stack for a long run with every process's memory sampled, and the
emulator and recorder at five times the normal message rate.

    .venv/bin/python bench/soak.py [--minutes 30] [--stress-seconds 60] [--skip-soak] [--skip-stress]

Soak: the launch scripts start recorder, emulator (netem 5 +/- 2 ms, 2 % loss), remote and
machine sides; the console sends the default mission again and again until ``--minutes`` have
passed. The resident memory (VmRSS) of every node is sampled every 10 s; the figure is its
growth from the end of warm-up (2 minutes, or a tenth of the run) to the end (goal: under 10 %).
From the closed bag: the machine's pose samples are gap-free (the recorder lost nothing) and
the recorder's own statistics report nothing missed.

Stress: one probe process publishes the machine's uplink topics at five times their normal
rate (pose at 100 Hz, joint and wheel states at 500 Hz) and the downlink command at 100 Hz,
through an emulator with an ideal channel, with the recorder running; everything sent must be
in the bag on both sides of the emulator.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = REPO / ".venv" / "bin"
NS = 1_000_000_000


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def node_pids(logs: Path) -> dict[str, int]:
    pids = {}
    for log in logs.glob("*.log"):
        for name, pid in re.findall(r"started (\w+) \(pid (\d+)", log.read_text()):
            pids[name] = int(pid)
    return {n: p for n, p in pids.items() if n not in ("record", "network", "remote", "machine")}


def soak(minutes: float) -> None:
    from excavator_bags.analysis import read_messages
    from excavator_bags.info import bag_info
    from excavator_bags.reader import BagReader
    from excavator_common import topics
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
                 FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"),
               EXCAVATOR_LOG_ROOT=str(tmp / "logs"), EXCAVATOR_RUN_ID="soak", PYTHONUNBUFFERED="1")
    logs = tmp / "logs" / "soak"
    logs.mkdir(parents=True)
    bag = tmp / "bag"
    params = ["--params-file", str(REPO / "config" / "stack.yaml")]
    procs = []
    for side in ("record", "network", "remote", "machine"):
        extra = ["-o", str(bag)] if side == "record" else []
        with open(logs / f"{side}.log", "wb") as log:
            procs.append(subprocess.Popen([str(REPO / "scripts" / side), *extra, *params], env=env, stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True))
        time.sleep(2.0 if side == "record" else 0.5)
    time.sleep(15.0)
    warm_up_s = min(120.0, minutes * 6.0)
    started = time.monotonic()
    samples: list[tuple[float, dict[str, int]]] = []
    missions = done = 0
    print(f"soak: {minutes:g} min in {tmp}; memory sampled every 10 s", flush=True)
    try:
        while time.monotonic() - started < minutes * 60.0:
            console = subprocess.Popen([str(BIN / "excavator-console"), "mission",
                                        str(REPO / "config" / "missions" / "default.yaml"), "--wait", "--timeout", "300"],
                                       env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            missions += 1
            while console.poll() is None:
                time.sleep(10.0)
                now = time.monotonic() - started
                samples.append((now, {n: r for n, p in node_pids(logs).items() if (r := rss_kib(p)) is not None}))
                print(f"  {now / 60:5.1f} min: " + ", ".join(f"{n} {r / 1024:.0f} MiB" for n, r in
                                                           sorted(samples[-1][1].items())), flush=True)
            out = console.communicate()[0]
            done += " done" in out
    finally:
        for proc in reversed(procs):
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=60)
    print(f"missions: {missions} sent, {done} done")
    baseline = next((s for t, s in samples if t >= warm_up_s), samples[0][1])
    final = samples[-1][1]
    print(f"memory growth from {warm_up_s / 60:.1f} min to the end (goal < 10 %):")
    for name in sorted(final):
        if name in baseline:
            growth = 100.0 * (final[name] - baseline[name]) / baseline[name]
            print(f"  {name:22s} {baseline[name] / 1024:7.1f} -> {final[name] / 1024:7.1f} MiB  ({growth:+.1f} %)")
    info = bag_info(BagReader(bag))
    stamps = [m.header.stamp.sec * NS + m.header.stamp.nanosec
              for _, _, m in read_messages(bag, {topics.machine(topics.ODOM)})]
    gaps = sum(1 for a, b in zip(stamps, stamps[1:]) if b - a != 50_000_000)
    missed = re.findall(r"missed (\d+)", (logs / "recorder.log").read_text())
    print(f"bag: {info.message_count} messages over {info.duration_s / 60:.1f} min; /machine/odom {len(stamps)} samples, "
          f"{gaps} gaps; recorder reports missed {missed[-1] if missed else '?'}")


def stress(seconds: float) -> None:
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from excavator_bags.info import bag_info
    from excavator_bags.reader import BagReader
    from excavator_common import codec, topics
    from excavator_common.values import JointSample, PoseSample, VelocityCommand
    from excavator_ros import qos
    SENSOR_STREAM = COMMAND_STREAM = qos.stream()
    os.environ.update(ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
                 FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"))
    tmp = Path(tempfile.mkdtemp(prefix="stress-"))
    emulator = subprocess.Popen([str(BIN / "excavator-network-emulator"), "--ros-args", "--params-file",
                                 str(REPO / "config" / "excavator.yaml"), "--params-file",
                                 str(REPO / "config" / "network" / "ideal.yaml"),
                                 "-p", "network_emulator:uplink.senders.odom:=[stress_probe]",
                                 "-p", "network_emulator:uplink.senders.joint_states:=[stress_probe]",
                                 "-p", "network_emulator:downlink.senders.cmd_vel:=[stress_probe]"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    recorder = subprocess.Popen([str(BIN / "excavator-bag"), "record", "-o", str(tmp / "bag"), "--regex",
                                 "^/(machine|remote)/(odom|joint_states|wheel_states|cmd_vel)$"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("stress_probe")
    streams = [(node.create_publisher(Odometry, topics.machine(topics.ODOM), SENSOR_STREAM), 100,
                lambda t: codec.encode(topics.machine(topics.ODOM), PoseSample(t, 0.0, 0.0, 0.0, 0.0, 0.0))),
               (node.create_publisher(JointState, topics.machine(topics.JOINT_STATES), SENSOR_STREAM), 500,
                lambda t: codec.encode(topics.machine(topics.JOINT_STATES),
                                       JointSample(t, (0.9, -2.1, 0.0), (0.0, 0.0, 0.0), ()))),
               (node.create_publisher(JointState, topics.WHEEL_STATES, SENSOR_STREAM), 500,
                lambda t: codec.encode(topics.WHEEL_STATES, JointSample(t, (0.0, 0.0), (0.0, 0.0), ()))),
               (node.create_publisher(TwistStamped, topics.remote(topics.CMD_VEL), COMMAND_STREAM), 100,
                lambda t: codec.encode(topics.remote(topics.CMD_VEL), VelocityCommand(t, 0.0, 0.0)))]
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not all(p.get_subscription_count() >= 2 for p, _, _ in streams
                                                  if p.topic_name != topics.WHEEL_STATES):
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(2.0)
    sent = {p.topic_name: 0 for p, _, _ in streams}
    begin = time.monotonic()
    while (elapsed := time.monotonic() - begin) < seconds:
        for pub, rate, make in streams:
            while sent[pub.topic_name] < int(elapsed * rate):
                pub.publish(make(time.time_ns()))
                sent[pub.topic_name] += 1
        time.sleep(0.001)
    time.sleep(2.0)
    for proc in (emulator, recorder):
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    counts = {t.name: t.count for t in bag_info(BagReader(tmp / "bag")).topics}
    total = sum(sent.values()) / seconds
    print(f"stress: 5x the normal rates for {seconds:g} s ({total:.0f} msg/s offered, "
          f"{2 * total - sent[topics.WHEEL_STATES] / seconds:.0f} msg/s recorded on both sides)")
    for name, n in sent.items():
        far = {topics.machine(topics.ODOM): topics.remote(topics.ODOM),
               topics.machine(topics.JOINT_STATES): topics.remote(topics.JOINT_STATES),
               topics.remote(topics.CMD_VEL): topics.machine(topics.CMD_VEL)}.get(name)
        line = f"  {name:26s} sent {n:6d}, recorded {counts.get(name, 0):6d}"
        if far:
            line += f"; after the emulator {far} recorded {counts.get(far, 0):6d}"
        print(line)
    node.destroy_node()
    rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--stress-seconds", type=float, default=60.0)
    parser.add_argument("--skip-soak", action="store_true")
    parser.add_argument("--skip-stress", action="store_true")
    options = parser.parse_args()
    if not options.skip_stress:
        stress(options.stress_seconds)
    if not options.skip_soak:
        soak(options.minutes)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
