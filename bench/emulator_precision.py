"""Network emulator release precision: achieved minus scheduled release time, and lost messages.

    .venv/bin/python bench/emulator_precision.py [--seconds 10]

One probe process publishes streams on machine-side topics (by default 20 Hz, 100 Hz and 2000
messages/s together; ``--rates 20`` for one alone; ``sensor_msgs/JointState``) through an emulator
with a 5 ms +/- 2 ms netem channel and no loss, and counts what arrives on the remote side. The
emulator's own final statistics give the release lateness per stream (p50/p99/max; goal p99 under
1 ms on an idle machine) and what the model dropped; every message the model did not drop must
arrive.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", default="20,100,2000",
                        help="comma-separated message rates [1/s], run together (default 20,100,2000)")
    options = parser.parse_args()
    STREAMS = {f"bench_{float(r):g}hz": float(r) for r in options.rates.split(",")}
    os.environ.update(ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
                 FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"))
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from excavator_common import codec
    from excavator_common.values import TorqueCommand
    from excavator_ros import qos
    COMMAND_STREAM = qos.stream()
    topics = "[" + ", ".join(STREAMS) + "]"
    emulator = subprocess.Popen(
        [str(REPO / ".venv" / "bin" / "excavator-network-emulator"), "--ros-args",
         "-p", f"uplink.topics:={topics}", "-p", "downlink.topics:=[none]",
         "-p", "uplink.channel.model:=netem", "-p", "uplink.channel.delay_s:=0.005",
         "-p", "uplink.channel.jitter_s:=0.002", "-p", "uplink.channel.allow_reorder:=true",
         "-p", "statistics_period_s:=1.0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("precision_probe")
    pubs = {name: node.create_publisher(JointState, f"/machine/{name}", COMMAND_STREAM) for name in STREAMS}
    received = {name: 0 for name in STREAMS}
    for name in STREAMS:
        node.create_subscription(JointState, f"/remote/{name}",
                                 lambda _msg, n=name: received.__setitem__(n, received[n] + 1), COMMAND_STREAM)
    final: dict[str, dict[str, str]] = {}
    node.create_subscription(DiagnosticArray, "/network/statistics", lambda data: final.update(
        {name.removeprefix("link "): dict(values)
         for name, _, _, values in codec.decode("/network/statistics", data).entries}), COMMAND_STREAM, raw=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(node.count_subscribers(f"/machine/{n}") for n in STREAMS):
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # let the emulator discover the types and bind
    for _ in range(20):
        rclpy.spin_once(node, timeout_sec=0.05)
    sent = {name: 0 for name in STREAMS}
    start = time.monotonic()
    next_t = {name: start for name in STREAMS}
    while time.monotonic() - start < options.seconds:
        now = time.monotonic()
        for name, rate in STREAMS.items():
            while next_t[name] <= now:
                pubs[name].publish(codec.encode("/machine/wheel_torque_cmd", TorqueCommand(sent[name], (0.0, 0.0))))
                sent[name] += 1
                next_t[name] += 1.0 / rate
        rclpy.spin_once(node, timeout_sec=max(0.0, min(next_t.values()) - time.monotonic()))
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    emulator.send_signal(signal.SIGTERM)
    end = time.monotonic() + 5.0
    while emulator.poll() is None and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    for _ in range(20):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f"{options.seconds:.0f} s per stream through netem 5 +/- 2 ms, no loss configured; 2 cores shared")
    for name in STREAMS:
        f = final.get(name, {})
        print(f"{name:13s} sent {sent[name]:6d}  emulator got {f.get('sent', '?'):>6s}  dropped by model "
              f"{f.get('dropped', '?'):>3s}  arrived {received[name]:6d}  release late p50/p99/max "
              f"{f.get('release_late_p50_ms', '?')}/{f.get('release_late_p99_ms', '?')}/"
              f"{f.get('release_late_max_ms', '?')} ms")
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
