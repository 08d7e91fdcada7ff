"""Stack round trip against a bare two-process rclpy ping-pong, measured side by side.

    .venv/bin/python bench/round_trip.py [--samples 600] [--rate 20]

The probe process plays the machine: it publishes ``nav_msgs/Odometry`` samples and waits for
the answer. Baseline: a second process echoes each sample straight back (two hops). Stack: the
sample goes through the network emulator (``ideal`` channel) to the remote position controller,
whose command comes back through the emulator (four hops and a controller), i.e. machine-side
sample to machine-side command. Both runs use the same probe, message type and rate, in ROS
domains of their own. Prints median and p99 of each and the ratio of the medians.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BIN = REPO / ".venv" / "bin"
NS = 1_000_000_000


def echo_main() -> None:
    """The baseline's second process: echo /ping back on /pong, as raw bytes."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from excavator_ros import qos
    rclpy.init()
    node = Node("echo")
    pub = node.create_publisher(Odometry, "/pong", qos.stream())
    node.create_subscription(Odometry, "/ping", pub.publish, qos.stream(), raw=True)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    try:
        rclpy.spin(node)
    except Exception:  # noqa: BLE001 - shutdown by signal ends the spin one way or another
        pass


def probe(out_topic: str, in_topic: str, in_type: str, peers: int, samples: int, rate_hz: float) -> np.ndarray:
    """Publish ``samples`` stamped odometry messages; return round-trip times [ms] by stamp."""
    import rclpy
    from rclpy.node import Node

    from excavator_common import codec, names
    from excavator_common.values import PoseSample
    from excavator_ros import qos
    from excavator_ros.runtime import message_class
    rclpy.init()
    node = Node(names.PLANT)       # the probe plays the machine's plant, the only sender of its pose samples
    sent: dict[int, int] = {}
    rtt: list[float] = []

    def on_answer(data: bytes) -> None:
        t = time.monotonic_ns()
        stamp = codec.stamp_ns(codec.deserialize(data, in_type).header.stamp)
        if stamp in sent:
            rtt.append((t - sent.pop(stamp)) / 1e6)

    pub = node.create_publisher(message_class("nav_msgs/msg/Odometry"), out_topic, qos.stream())
    node.create_subscription(message_class(in_type), in_topic, on_answer, qos.stream(), raw=True)
    deadline = time.monotonic() + 30
    while (pub.get_subscription_count() < peers or node.count_publishers(in_topic) < 1) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    warmup_end = time.monotonic() + 1.0
    period = 1.0 / rate_hz
    next_t = time.monotonic()
    count = 0
    while count < samples:
        now = time.monotonic()
        if now >= next_t:
            stamp = node.get_clock().now().nanoseconds
            if now > warmup_end:
                sent[stamp] = time.monotonic_ns()
                count += 1
            pub.publish(codec.encode("/machine/odom", PoseSample(stamp, 0.0, 0.0, 0.0, 0.0, 0.0)))
            next_t += period
        rclpy.spin_once(node, timeout_sec=max(0.0, next_t - time.monotonic()))
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    lost = len(sent)
    if lost:
        print(f"  ({lost} samples got no answer)", file=sys.stderr)
    return np.asarray(rtt)


def _run(env: dict[str, str], helpers: list[list[str]], args: list[str]) -> np.ndarray:
    procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for cmd in helpers]
    try:
        out = subprocess.run([sys.executable, __file__, "--probe", *args], env=env, capture_output=True,
                             text=True, timeout=600)
        if out.returncode != 0:
            raise RuntimeError(out.stderr)
        return np.asarray([float(x) for x in out.stdout.split()])
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=600)
    parser.add_argument("--rate", type=float, default=20.0, help="samples per second (the paper's 0.05 s)")
    parser.add_argument("--probe", nargs=4, metavar=("OUT", "IN", "TYPE", "PEERS"), help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.probe:
        out_topic, in_topic, in_type, peers = options.probe
        print(" ".join(f"{x:.4f}" for x in probe(out_topic, in_topic, in_type, int(peers), options.samples, options.rate)))
        return

    def env() -> dict[str, str]:
        e = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)),
                 ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
                 FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"), PYTHONPATH=str(REPO / "src"))
        return e

    common = ["--samples", str(options.samples), "--rate", str(options.rate)]
    params = ["--ros-args", "--params-file", str(REPO / "config" / "excavator.yaml"),
              "--params-file", str(REPO / "config" / "network" / "ideal.yaml")]
    print(f"{options.samples} samples at {options.rate} Hz each; 2 cores shared by all processes")
    bare = _run(env(), [[sys.executable, __file__, "--echo"]],
                ["/ping", "/pong", "nav_msgs/msg/Odometry", "1", *common])
    stack = _run(env(), [[str(BIN / "excavator-network-emulator"), *params],
                         [str(BIN / "excavator-position-controller"), *params]],
                 ["/machine/odom", "/machine/cmd_vel", "geometry_msgs/msg/TwistStamped", "1", *common])
    for name, rtt in (("bare rclpy ping-pong (2 hops)", bare), ("stack via ideal emulator (4 hops + controller)", stack)):
        print(f"{name:48s} n={len(rtt):4d}  median {np.median(rtt):6.3f} ms  p99 {np.percentile(rtt, 99):6.3f} ms")
    print(f"ratio of medians (stack / bare): {np.median(stack) / np.median(bare):.2f}   "
          f"ratio of p99: {np.percentile(stack, 99) / np.percentile(bare, 99):.2f}")


if __name__ == "__main__":
    if "--echo" in sys.argv:
        echo_main()
    else:
        main()
