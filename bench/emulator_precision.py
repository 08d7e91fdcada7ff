"""Network emulator release precision: achieved minus scheduled release time, and lost messages.

    .venv/bin/python bench/emulator_precision.py [--seconds 10] [--rates 20] [--with-stack [--camera off]]
    EXCAVATOR_REALTIME=off .venv/bin/python bench/emulator_precision.py ...   # every thread ordinary

One probe process publishes streams on machine-side topics (by default 20 Hz, 100 Hz and 2000
messages/s together; ``--rates 20`` for one alone; ``sensor_msgs/JointState``) through an emulator
with a 5 ms +/- 2 ms netem channel and no loss, and counts what arrives on the remote side. With
``--with-stack`` the streams share the emulator with the whole stack's traffic instead: the
launch scripts start the recorder, the emulator (the default channel, netem 5 +/- 2 ms with 2 %
loss, carrying the stack's flows and the probe's), the remote and the machine side, and the
default mission runs while the probe publishes (``--camera off``: without the camera and its
receiver, ``CAMERA=off``, for the side-by-side figure). The emulator's own final statistics give the
release lateness per stream (p50/p99/max over the last 10 000 packets; goals p99 < 1 ms and max
< 3 ms), what the model dropped and what the emulator released; every message the model did not
drop must arrive ("released" counts what the emulator published; "arrived" what the probe's own
reader got). The probe runs rclpy's EventsExecutor and counts what arrives without decoding it
(with the default executor, beside the stack, it published late and read a fraction of what
arrived). Beside the real-time stack at 2000 messages/s the two cores are full, and the probe, an
ordinary process, still gets no CPU for a few hundred milliseconds at times: its reader then loses
what the emulator's 500-deep history no longer holds ("released" minus "arrived").
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def start_stack(tmp: Path, streams: list[str], camera: str = "on") -> list[subprocess.Popen[bytes]]:
    """Recorder, emulator (also carrying ``streams`` on the uplink), remote and machine side through
    the launch scripts, once the plant samples; in that order. The recorder records the stack's
    topics, not the probe's streams (4000 more messages a second on two cores)."""
    from excavator_common import topics
    overlay = tmp / "precision.yaml"
    overlay.write_text("network_emulator:\n  ros__parameters:\n    uplink:\n"
                       f"      topics: [{', '.join([*topics.UPLINK, *streams])}]\n")
    env = dict(os.environ, EXCAVATOR_LOG_ROOT=str(tmp / "logs"), EXCAVATOR_RUN_ID="precision", PYTHONUNBUFFERED="1",
               CAMERA=camera)
    params = ["--params-file", str(REPO / "config" / "stack.yaml")]
    procs = []
    for side in ("record", "network", "remote", "machine"):
        extra = ["-o", str(tmp / "bag"), "--exclude", "^/parameter_events$|/bench_"] if side == "record" else \
            ["--params-file", str(overlay)] if side == "network" else []
        procs.append(subprocess.Popen([str(REPO / "scripts" / side), *extra, *params], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, start_new_session=True))
        time.sleep(2.0 if side == "record" else 0.5)
    log = tmp / "logs" / "precision" / "plant.log"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and not (log.exists() and "ready" in log.read_text()):
        time.sleep(0.5)
    return procs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", default="20,100,2000",
                        help="comma-separated message rates [1/s], run together (default 20,100,2000)")
    parser.add_argument("--with-stack", action="store_true",
                        help="run the whole stack and its default mission through the same emulator")
    parser.add_argument("--camera", choices=("on", "off"), default="on",
                        help="with --with-stack: the camera and its receiver on (default) or off")
    options = parser.parse_args()
    STREAMS = {f"bench_{float(r):g}hz": float(r) for r in options.rates.split(",")}
    os.environ.update(ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
                      FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"))
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from excavator_common import codec
    from excavator_common.values import TorqueCommand
    from excavator_ros import qos
    COMMAND_STREAM = qos.stream()
    tmp = Path(tempfile.mkdtemp(prefix="precision-"))
    if options.with_stack:
        stack = start_stack(tmp, list(STREAMS), options.camera)
        emulator = stack[1]
    else:
        stack = []
        emulator = subprocess.Popen(
            [str(REPO / ".venv" / "bin" / "excavator-network-emulator"), "--ros-args",
             "-p", f"uplink.topics:=[{', '.join(STREAMS)}]", "-p", "downlink.topics:=[none]",
             "-p", "uplink.channel.model:=netem", "-p", "uplink.channel.delay_s:=0.005",
             "-p", "uplink.channel.jitter_s:=0.002", "-p", "uplink.channel.allow_reorder:=true",
             "-p", "statistics_period_s:=1.0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("precision_probe")
    executor = EventsExecutor()      # about 100 us a message against 420 for the default executor
    executor.add_node(node)
    pubs = {name: node.create_publisher(JointState, f"/machine/{name}", COMMAND_STREAM) for name in STREAMS}
    received = {name: 0 for name in STREAMS}
    for name in STREAMS:                # counted, not decoded
        node.create_subscription(JointState, f"/remote/{name}",
                                 lambda _data, n=name: received.__setitem__(n, received[n] + 1), COMMAND_STREAM,
                                 raw=True)
    final: dict[str, dict[str, str]] = {}
    node.create_subscription(DiagnosticArray, "/network/statistics", lambda data: final.update(
        {name.removeprefix("link "): dict(values)
         for name, _, _, values in codec.decode("/network/statistics", data).entries}), COMMAND_STREAM, raw=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(node.count_subscribers(f"/machine/{n}") for n in STREAMS):
        executor.spin_once(timeout_sec=0.05)
    time.sleep(1.0)  # let the emulator discover the types and bind
    for _ in range(20):
        executor.spin_once(timeout_sec=0.05)
    console = None
    if options.with_stack:
        console = subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "mission",
                                    str(REPO / "config" / "missions" / "default.yaml"), "--wait", "--timeout", "120"],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(3.0)                      # the mission under way: the base moves, every stream flows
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
        executor.spin_once(timeout_sec=max(0.0, min(next_t.values()) - time.monotonic()))
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    if console is not None:
        console.kill()
        console.wait()
    for proc in reversed(stack[2:]):        # the sides first, then the emulator (its final statistics), then the recorder
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    emulator.send_signal(signal.SIGTERM)
    end = time.monotonic() + 10.0
    while emulator.poll() is None and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.05)
    for proc in stack[:1]:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    shutil.rmtree(tmp, ignore_errors=True)
    setting = (f"with the whole stack (camera {options.camera}) and its default mission, netem 5 +/- 2 ms with 2 % loss"
               if options.with_stack else "netem 5 +/- 2 ms, no loss configured")
    print(f"{options.seconds:.0f} s per stream, {setting}; 2 cores shared")
    print(f"release thread: {final.get('release thread', {}).get('scheduling', '?')}")
    for name in STREAMS:
        f = final.get(name, {})
        print(f"{name:13s} sent {sent[name]:6d}  emulator got {f.get('sent', '?'):>6s}  dropped by model "
              f"{f.get('dropped', '?'):>3s}  released {f.get('delivered', '?'):>6s}  arrived {received[name]:6d}  "
              f"release late p50/p99/max "
              f"{f.get('release_late_p50_ms', '?')}/{f.get('release_late_p99_ms', '?')}/"
              f"{f.get('release_late_max_ms', '?')} ms")
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
