"""Recorder throughput without loss, and report generation time for a 10-minute bag.

    .venv/bin/python bench/bag_throughput.py [--seconds 3] [--skip-report]

Throughput: the probe publishes ``std_msgs/UInt8MultiArray`` messages of 100 bytes and of 10 kB
at stepped rates, reliable, for ``--seconds`` per step. The recorder (``excavator-bag record``) and
a bare counting rclpy subscriber listen side by side in processes of their own; the figure is
what each received and their ratio (recorder / bare), plus what the bag holds. The highest step
with nothing lost is the recorder's lossless throughput here.

Report: a 10-minute base mission in batch (the default loop repeated), then ``excavator-bag
report`` on it, timed against a plain decoding pass over the same bag.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = REPO / ".venv" / "bin"
STEPS = {100: [1000, 2000, 4000, 8000], 10_000: [200, 500, 1000, 2000]}


def counter_main(topic: str, out: str) -> None:
    """The bare subscriber: count messages until SIGTERM, write the count to ``out``."""
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import UInt8MultiArray

    from excavator_ros.recorder import RECORDER_QUEUE
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node("bare_counter")
    count = [0]
    node.create_subscription(UInt8MultiArray, topic, lambda _d: count.__setitem__(0, count[0] + 1), RECORDER_QUEUE,
                             raw=True)
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    while not stop[0]:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 2.0            # drain what is queued
    while time.monotonic() < end:
        before = count[0]
        rclpy.spin_once(node, timeout_sec=0.2)
        if count[0] == before:
            break
    Path(out).write_text(str(count[0]))


def throughput(seconds: float) -> None:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import UInt8MultiArray

    from excavator_bags.info import bag_info
    from excavator_bags.reader import BagReader
    from excavator_ros import qos
    SENSOR_STREAM = qos.stream()
    rclpy.init()
    node = Node("throughput_probe")
    print(f"recorder vs bare subscriber, {seconds:g} s per step, reliable, 2 cores shared by all three processes")
    for size, rates in STEPS.items():
        for rate in rates:
            with tempfile.TemporaryDirectory() as tmp:
                topic = f"/bench/bytes_{size}_{rate}"
                pub = node.create_publisher(UInt8MultiArray, topic, SENSOR_STREAM)
                recorder = subprocess.Popen([str(BIN / "excavator-bag"), "record", "-o", f"{tmp}/bag", "--topics", topic],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                counter = subprocess.Popen([sys.executable, __file__, "--counter", topic, f"{tmp}/count"])
                end = time.monotonic() + 30.0
                while pub.get_subscription_count() < 2 and time.monotonic() < end:
                    rclpy.spin_once(node, timeout_sec=0.05)
                time.sleep(1.0)
                msg = UInt8MultiArray(data=bytes(size))
                sent, started = 0, time.monotonic()
                while (elapsed := time.monotonic() - started) < seconds:
                    due = int(elapsed * rate)
                    while sent < due:
                        pub.publish(msg)
                        sent += 1
                    time.sleep(0.0005)
                achieved = sent / (time.monotonic() - started)
                time.sleep(0.5)
                for proc in (recorder, counter):
                    proc.send_signal(signal.SIGTERM)
                for proc in (recorder, counter):
                    proc.wait(timeout=60)
                bare = int(Path(f"{tmp}/count").read_text())
                recorded = bag_info(BagReader(f"{tmp}/bag")).message_count
                node.destroy_publisher(pub)
                lost = sent - recorded
                print(f"  {size:6d} B at {rate:5d}/s (achieved {achieved:7.0f}/s): sent {sent:6d}, bare got {bare:6d}, "
                      f"recorder got {recorded:6d} (ratio {recorded / max(bare, 1):.3f}), "
                      f"{'no loss' if lost <= 0 else f'LOST {lost}'}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


def report_time() -> None:
    import yaml

    from excavator_bags.info import bag_info
    from excavator_bags.reader import BagReader
    from excavator_bags.report import write_report
    from excavator_batch.config import DEFAULT_PARAMS, load_stack_config
    from excavator_batch.runner import BatchRun
    loop = yaml.safe_load((REPO / "config" / "missions" / "default.yaml").read_text())["mission"]["waypoints"]
    waypoints = [tuple(p) for p in loop] + [(0.0, 0.0)]
    waypoints = (waypoints * 13)[:-1]                   # about 600 s of driving
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "long"
        started = time.perf_counter()
        result = BatchRun(load_stack_config([DEFAULT_PARAMS]), waypoints=waypoints, bag_path=bag,
                          max_duration_s=900.0).run()
        print(f"10-minute bag: {result.simulated_s:.0f} s simulated, {bag_info(BagReader(bag)).message_count} messages, "
              f"written in {time.perf_counter() - started:.1f} s")
        started = time.perf_counter()
        decoded = sum(1 for _ in BagReader(bag).decoded())
        plain = time.perf_counter() - started
        started = time.perf_counter()
        write_report([bag], Path(tmp) / "report")
        report = time.perf_counter() - started
        print(f"  plain decoding pass: {plain:.2f} s ({decoded} messages); report with figures: {report:.2f} s "
              f"(ratio {report / plain:.2f}; {result.simulated_s / report:.0f}x faster than the run lasted)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--skip-report", action="store_true")
    parser.add_argument("--counter", nargs=2, help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.counter:
        counter_main(*options.counter)
        return
    os.environ.update(ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
                 FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"))
    throughput(options.seconds)
    if not options.skip_report:
        report_time()


if __name__ == "__main__":
    main()
