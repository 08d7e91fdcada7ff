"""CPU cost per received message: rclpy's SingleThreadedExecutor against its EventsExecutor.

    .venv/bin/python bench/executor_cost.py [--rate 1000] [--seconds 5]

One publisher process sends 3-joint ``sensor_msgs/JointState`` messages at ``--rate``; three
subscriber processes receive them at the same time as raw bytes (as every node of the stack does)
with a 0.5 s timer beside them, and report their own CPU time per message: the
SingleThreadedExecutor and the EventsExecutor, each spun one callback per call (``spin_once``),
and the EventsExecutor spun as the nodes spin it (``slice``: its C++ loop runs the callbacks for
up to 0.1 s per call, :data:`excavator_ros.runtime.SPIN_SLICE_S`). All see the same messages on
the same loaded machine, so the ratios are meaningful even when the absolute figures are not.
First, the floor: the CPU a bare Python loop spends per wake-up, sleeping at the same rate.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TOPIC = "/bench/joint_states"
LABELS = {"single": "SingleThreadedExecutor, spin_once", "events": "EventsExecutor, spin_once",
          "slice": "EventsExecutor, 0.1 s slices"}


def publisher_main(rate_hz: float, seconds: float) -> None:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = Node("bench_publisher")
    pub = node.create_publisher(JointState, TOPIC, 100)
    msg = JointState(name=["boom_joint", "stick_joint", "bucket_joint"], position=[0.1, 0.2, 0.3],
                     velocity=[0.0] * 3, effort=[0.0] * 3)
    while pub.get_subscription_count() < 3:
        time.sleep(0.05)
    time.sleep(1.0)
    start = next_t = time.monotonic()
    while time.monotonic() - start < seconds + 2.0:
        pub.publish(msg)
        next_t += 1.0 / rate_hz
        time.sleep(max(0.0, next_t - time.monotonic()))


def subscriber_main(kind: str, seconds: float) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from excavator_ros.runtime import SPIN_SLICE_S
    rclpy.init()
    node = Node(f"bench_{kind}")
    received = [0]

    def on_message(data: bytes) -> None:
        received[0] += 1
        node.get_clock().now()
        bytes(data)
    node.create_subscription(JointState, TOPIC, on_message, 100, raw=True)
    node.create_timer(0.5, lambda: None)
    executor = SingleThreadedExecutor() if kind == "single" else EventsExecutor()
    executor.add_node(node)
    never = Future()

    def spin() -> None:
        if kind == "slice":
            executor.spin_until_future_complete(never, timeout_sec=SPIN_SLICE_S)
        else:
            executor.spin_once(timeout_sec=0.1)
    while received[0] < 100:
        spin()
    cpu0, n0, end = time.process_time(), received[0], time.monotonic() + seconds
    while time.monotonic() < end:
        spin()
    n = received[0] - n0
    print(f"{kind} {n} {(time.process_time() - cpu0) / max(n, 1) * 1e6:.1f}", flush=True)


def wake_up_cost_us(rate_hz: float, seconds: float = 2.0) -> float:
    """CPU [us] per wake-up of a loop that only sleeps, ``rate_hz`` times a second."""
    cpu0, start, wakes = time.process_time(), time.monotonic(), 0
    while time.monotonic() - start < seconds:
        time.sleep(1.0 / rate_hz)
        wakes += 1
    return (time.process_time() - cpu0) / wakes * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="messages per second")
    parser.add_argument("--seconds", type=float, default=5.0, help="measurement window")
    options = parser.parse_args()
    print(f"a Python loop sleeping at {options.rate:g} Hz: {wake_up_cost_us(options.rate):.1f} us of CPU per wake-up")
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(201, 230)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"))
    me = [sys.executable, __file__]
    subs = [subprocess.Popen([*me, "--subscriber", kind, str(options.seconds)], env=env, stdout=subprocess.PIPE, text=True)
            for kind in ("single", "events", "slice")]
    pub = subprocess.Popen([*me, "--publisher", str(options.rate), str(options.seconds)], env=env)
    results = {}
    for sub in subs:
        out, _ = sub.communicate(timeout=120)
        kind, n, us = out.split()
        results[kind] = float(us)
        print(f"{LABELS[kind]}: {n} messages, {us} us of CPU per message")
    pub.wait(timeout=60)
    print(f"ratio SingleThreadedExecutor / EventsExecutor (spin_once): {results['single'] / results['events']:.2f}; "
          f"EventsExecutor spin_once / slice: {results['events'] / results['slice']:.2f}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--publisher":
        publisher_main(float(sys.argv[2]), float(sys.argv[3]))
    elif len(sys.argv) > 1 and sys.argv[1] == "--subscriber":
        subscriber_main(sys.argv[2], float(sys.argv[3]))
    else:
        raise SystemExit(main())
