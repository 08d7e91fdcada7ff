"""The stack's timing on a busy machine, ordinary threads against real-time ones, side by side.

    .venv/bin/python bench/stack_realtime.py [--load 2] [--repeats 2] [--mission config/missions/short.yaml]
        [--against ../before]

Runs ``scripts/demo`` (the whole stack, recorded) alternately with ``EXCAVATOR_REALTIME=off`` and
``on`` while ``--load`` busy processes of ordinary priority hold the cores (a build, a browser, a
test runner), and reports from each run's bag: the machine-side sample timing as the recorder
received it (p99 and max of the interval minus its period: odometry 50 ms, joint states 10 ms),
how late the plant wrote each sample (an observer in this process reads the writer's DDS source
timestamp of every sample: that minus the sample's stamp, p50/p99/max), the mission's position
error, and the CPU time of every process of the stack (the demo's children, reaped by it).
``--modes on`` runs the real-time stack only.

``--cameras on,off`` runs each round with the camera and its receiver and without them
(``CAMERA=off``), side by side; the end prints the mean CPU of each and their ratio.

``--against DIR`` runs another checkout's ``scripts/demo`` after this one's in every round (e.g.
``git worktree add ../before REV``; its first demo installs its own virtual environment), so that
a change is measured side by side on the same machine; the end prints each checkout's mean CPU.
"""

from __future__ import annotations

import argparse
import os
import random
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PERIODS_S = {"/machine/odom": 0.05, "/machine/joint_states": 0.01}


def busy(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


class WriteLateness:
    """Reads the plant's sample topics in a ROS domain and keeps, per topic, the writer's DDS
    source timestamp minus the sample's stamp [ms]: when the plant wrote each sample."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from excavator_common.topics import KNOWN_TYPES
        from excavator_ros import qos
        from excavator_ros.runtime import message_class
        self.late_ms: dict[str, list[float]] = {topic: [] for topic in PERIODS_S}
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = Node("write_lateness_observer", context=self._context)
        for topic in PERIODS_S:
            def receive(msg: Any, info: dict[str, int], late: list[float] = self.late_ms[topic]) -> None:
                stamp = msg.header.stamp
                late.append((info["source_timestamp"] - (stamp.sec * 1_000_000_000 + stamp.nanosec)) / 1e6)
            self._node.create_subscription(message_class(KNOWN_TYPES[topic]), topic, receive, qos.for_topic(topic))
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=0.1)

    def close(self) -> dict[str, tuple[float, float, float]]:
        """Stop; per topic (p50, p99, max) [ms]."""
        self._stop.set()
        self._thread.join()
        self._node.destroy_node()
        self._context.try_shutdown()
        return {topic: (float(np.percentile(v, 50)), float(np.percentile(v, 99)), max(v)) if v else (np.nan,) * 3
                for topic, v in self.late_ms.items()}


def run_demo(repo: Path, mode: str, mission: Path, out: Path,
             camera: str = "on") -> tuple[float, float, dict[str, tuple[float, float, float]]]:
    """One demo run of the checkout ``repo``; returns (wall time [s], CPU time of the stack's processes [s], the plant's
    write lateness per sample topic (p50, p99, max) [ms])."""
    domain = random.randint(101, 200)
    # PYTHONPATH: the checkout's own sources, so that it runs them even on a shared virtual environment.
    env = dict(os.environ, EXCAVATOR_REALTIME=mode, CAMERA=camera, ROS_DOMAIN_ID=str(domain), PYTHONPATH=str(repo / "src"),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", EXCAVATOR_LOG_ROOT=str(out / "logs"))
    observer = WriteLateness(domain)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    result = subprocess.run([str(repo / "scripts" / "demo"), "--mission", str(mission), "-o", str(out / "bag")],
                            env=env, capture_output=True, text=True)
    wall = time.monotonic() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    lateness = observer.close()
    if result.returncode != 0:
        sys.exit(f"demo ({repo}, {mode}) failed:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), lateness


def timing(bag: Path) -> dict[str, tuple[float, float]]:
    """Per machine-side sample topic: (p99, max) of the received interval minus the period [ms]."""
    from excavator_bags.analysis import read_messages
    times: dict[str, list[int]] = {topic: [] for topic in PERIODS_S}
    for topic, t_ns, _ in read_messages(bag, set(PERIODS_S)):
        times[topic].append(t_ns)
    figures = {}
    for topic, stamps in times.items():
        excess_ms = (np.diff(np.sort(stamps)) / 1e9 - PERIODS_S[topic]) * 1e3
        figures[topic] = (float(np.percentile(excess_ms, 99)), float(excess_ms.max()))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--load", type=int, default=2, help="busy processes beside the stack (default 2)")
    parser.add_argument("--repeats", type=int, default=2, help="runs per mode, alternating (default 2)")
    parser.add_argument("--mission", type=Path, default=REPO / "config" / "missions" / "short.yaml")
    parser.add_argument("--modes", default="off,on", help="EXCAVATOR_REALTIME values to alternate (default off,on)")
    parser.add_argument("--cameras", default="on", help="CAMERA values to alternate (default on; on,off compares)")
    parser.add_argument("--against", type=Path, help="another checkout whose demo runs after this one's in each round")
    options = parser.parse_args()
    modes, cameras = options.modes.split(","), options.cameras.split(",")
    if options.load < 0 or options.repeats < 1 or not set(modes) <= {"off", "on"} or not set(cameras) <= {"off", "on"}:
        parser.error("--load must be >= 0, --repeats >= 1 and --modes and --cameras lists of off and on")
    repos = [REPO]
    if options.against is not None:
        if not (options.against / "scripts" / "demo").is_file():
            parser.error(f"--against {options.against}: no scripts/demo there; give a checkout of this project")
        repos.append(options.against.resolve())
    cpu_of: dict[tuple[Path, str, str], list[float]] = {}
    # The stack's middleware settings (UDP on the loopback only), for the observer too.
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(REPO / "config" / "fastdds.xml"))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from multiprocessing import Process

    from excavator_bags.analysis import summarize_bag
    with tempfile.TemporaryDirectory(prefix="stack-realtime-") as tmp:
        for k in range(options.repeats):
            for mode, camera, (r, repo) in ((m, c, r) for m in modes for c in cameras for r in enumerate(repos)):
                out = Path(tmp) / f"{mode}-{camera}-{k}-{r}"
                hogs = [Process(target=busy, args=(900.0,), daemon=True) for _ in range(options.load)]
                for hog in hogs:
                    hog.start()
                try:
                    wall, cpu, lateness = run_demo(repo, mode, options.mission, out, camera)
                finally:
                    for hog in hogs:
                        hog.kill()
                        hog.join()
                cpu_of.setdefault((repo, mode, camera), []).append(cpu)
                figures = timing(out / "bag")
                err = summarize_bag(out / "bag")["position_error_m"]
                label = f"{repo}: " if len(repos) > 1 else ""
                print(f"{label}EXCAVATOR_REALTIME={mode:3} CAMERA={camera:3} load {options.load}: " + ", ".join(
                    f"{topic} interval excess p99 {p99:.2f} ms max {worst:.1f} ms" for topic, (p99, worst) in
                    figures.items()) + "; plant write lateness p50/p99/max " + ", ".join(
                    f"{topic} {a:.2f}/{b:.2f}/{c:.1f} ms" for topic, (a, b, c) in lateness.items())
                    + f"; position error mean {err['mean'] * 1e3:.2f} mm max "
                    f"{err['max'] * 1e3:.1f} mm; stack CPU {cpu:.1f} s in {wall:.1f} s", flush=True)
    for mode in modes:
        for camera in cameras:
            means = {repo: float(np.mean(cpu_of[repo, mode, camera])) for repo in repos}
            print(f"EXCAVATOR_REALTIME={mode} CAMERA={camera}: mean stack CPU " + ", ".join(
                (f"{repo} " if len(repos) > 1 else "") + f"{mean:.1f} s" for repo, mean in means.items()) +
                (f"; this checkout / the other {means[REPO] / means[repos[1]]:.2f}" if len(repos) > 1 else ""))
        if set(cameras) == {"on", "off"}:
            on, off = (float(np.mean(cpu_of[REPO, mode, c])) for c in ("on", "off"))
            print(f"EXCAVATOR_REALTIME={mode}: the camera and its receiver add {on - off:.1f} s of CPU "
                  f"({100 * (on / off - 1):.0f} %)")


if __name__ == "__main__":
    main()
