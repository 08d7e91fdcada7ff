"""The camera's budget: render + encode per frame, the camera node's CPU, frame sizes, glass to glass.

    .venv/bin/python bench/camera.py [--part render,node,glass] [--seconds 30]

``render``: the frames of a dig cycle with the base driving, drawn and JPEG-encoded in this
process, p50/p99 per frame for the raster renderer and, side by side, for VTK's offscreen OpenGL
where VTK is installed (``pip install -e '.[vtk]'``); frame sizes by resolution and quality (the sizes a
campaign's size model is checked against). ``node``: the camera node of ``scripts/machine`` (the
plant's samples at 100 Hz in, frames at 10 Hz out) for ``--seconds``: its CPU as a share of one
core (/proc), and its own render-and-encode times from its status. ``glass``: the stack
(``scripts/record``, ``network``, ``remote``, ``machine``) and the web station in headless
Chromium for ``--seconds``: the camera's stamp to the frame on the page's canvas, p50/p95,
against the default link's delay (the emulator's camera flow). Budget: render + encode p99 under
20 ms and under 15 % of a core at 10 Hz; glass to glass p50 within the link's delay + 50 ms and
p95 within + 100 ms.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TICKS_S = os.sysconf("SC_CLK_TCK")


def _poses(n: int) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(base pose, q) of ``n`` frames at 10 Hz: the dig cycle, the base turning a slow circle."""
    from excavator_arm_control.trajectory import dig_cycle
    from excavator_plant.arm_model import ArmParams
    cycle = dig_cycle(ArmParams())
    return [((0.2 * t * math.cos(0.05 * t), 0.2 * t * math.sin(0.05 * t), 0.05 * t),
             tuple(cycle.sample(t % 19.0).q)) for t in (k * 0.1 for k in range(n))]  # type: ignore[misc]


def render_part() -> None:
    from excavator_camera.render import RendererError, encode_jpeg, make_renderer
    from excavator_camera.view import CameraSettings, MachineView
    from excavator_plant.arm_model import ArmParams, SoilParams
    from excavator_plant.base_model import BaseParams
    frames = _poses(600)
    waypoints = [(5.0, 2.0), (10.0, -3.0), (15.0, 0.0)]
    results = {}
    for renderer_name in ("raster", "vtk"):
        settings = CameraSettings(renderer=renderer_name)
        try:
            renderer = make_renderer(settings)
        except RendererError as exc:
            print(f"{renderer_name}: not measured ({exc})")
            continue
        view = MachineView(settings, ArmParams(), BaseParams(), SoilParams())
        times, sizes = [], []
        cpu0 = time.process_time()
        for pose, q in frames:
            started = time.perf_counter()
            view.observe(pose, q)
            data = encode_jpeg(renderer.draw(view.frame(pose, q, waypoints)), settings.jpeg_quality)
            times.append((time.perf_counter() - started) * 1e3)
            sizes.append(len(data))
        cpu_ms = (time.process_time() - cpu0) * 1e3 / len(frames)
        results[renderer_name] = float(np.percentile(times, 99))
        print(f"{renderer_name}: render + encode 320 x 240 q70, {len(frames)} frames: p50 {np.percentile(times, 50):.2f} "
              f"ms, p99 {np.percentile(times, 99):.2f} ms, CPU {cpu_ms:.2f} ms a frame ({cpu_ms:.1f} % of a core at "
              f"10 Hz); frames {np.mean(sizes) / 1e3:.1f} KB mean ({min(sizes) / 1e3:.1f}-{max(sizes) / 1e3:.1f})")
    if len(results) == 2:
        print(f"vtk / raster p99: {results['vtk'] / results['raster']:.1f}")
    print("frame size [KB] by resolution and JPEG quality (raster, mean of 100 dig-cycle frames):")
    for width, height in ((160, 120), (320, 240), (640, 480)):
        settings = CameraSettings(width_px=width, height_px=height)
        view, renderer = MachineView(settings, ArmParams(), BaseParams(), SoilParams()), make_renderer(settings)
        images = [renderer.draw(view.frame(pose, q, waypoints)) for pose, q in frames[::6]]
        cells = [f"q{quality} {np.mean([len(encode_jpeg(i, quality)) for i in images]) / 1e3:5.1f}"
                 for quality in (20, 40, 60, 70, 80, 90)]
        print(f"  {width} x {height}: " + ", ".join(cells))


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_S


def _env(log_root: Path) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"), EXCAVATOR_LOG_ROOT=str(log_root),
                EXCAVATOR_RUN_ID="run", PYTHONUNBUFFERED="1")


def _started_pid(log: Path, node: str, timeout_s: float = 60.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = re.findall(rf"started {node} \(pid (\d+)", log.read_text()) if log.exists() else []
        if found:
            return int(found[-1])
        time.sleep(0.2)
    sys.exit(f"{node} did not start (see {log})")


def _wait_for(log: Path, text: str, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not (log.exists() and text in log.read_text()):
        if time.monotonic() > deadline:
            sys.exit(f"{log.name}: no '{text}' after {timeout_s:.0f} s")
        time.sleep(0.2)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _camera_statuses(domain: int, seconds: float, pid: int) -> tuple[float, list[dict[str, str]]]:
    """The camera process's CPU share over ``seconds`` and the statuses it published meanwhile."""
    import rclpy
    from rclpy.node import Node

    from excavator_common import codec, topics
    from excavator_ros import qos
    from excavator_ros.runtime import message_class
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("camera_bench", context=context)
    statuses: list[dict[str, str]] = []
    node.create_subscription(message_class(topics.DIAGNOSTIC_ARRAY), topics.CAMERA_STATUS,
                             lambda data: statuses.append(codec.decode(topics.CAMERA_STATUS, data).values("camera")),
                             qos.for_topic(topics.CAMERA_STATUS), raw=True)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    cpu0, t0 = _cpu_s(pid), time.monotonic()
    while time.monotonic() - t0 < seconds:
        executor.spin_once(timeout_sec=0.1)
    share = (_cpu_s(pid) - cpu0) / (time.monotonic() - t0)
    node.destroy_node()
    context.try_shutdown()
    return share, statuses


def node_part(seconds: float) -> None:
    with tempfile.TemporaryDirectory(prefix="camera-node-") as tmp:
        env = _env(Path(tmp))
        logs = Path(tmp) / "run"
        # No remote side reports here, so an adaptive camera would sit at its lowest setting: the
        # budget is for the configured one (320 x 240, quality 70, 10 Hz), held fixed.
        fixed = Path(tmp) / "fixed-camera.yaml"
        fixed.write_text("camera:\n  ros__parameters:\n    adaptation:\n      enabled: false\n")
        with open(Path(tmp) / "machine.out", "wb") as out:
            machine = subprocess.Popen([str(REPO / "scripts" / "machine"), "--params-file", str(fixed)], env=env,
                                       stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            pid = _started_pid(Path(tmp) / "machine.out", "camera")
            _wait_for(logs / "camera.log", "camera ready")
            _wait_for(logs / "plant.log", "base plant running")
            time.sleep(3.0)                              # past the start-up
            share, statuses = _camera_statuses(int(env["ROS_DOMAIN_ID"]), seconds, pid)
        finally:
            _stop(machine)
    p99 = [float(s["frame_ms_p99"]) for s in statuses if "frame_ms_p99" in s]
    p50 = [float(s["frame_ms_p50"]) for s in statuses if "frame_ms_p50" in s]
    sizes = [int(s["frame_bytes_mean"]) for s in statuses if "frame_bytes_mean" in s]
    print(f"camera node fixed at its configured 10 Hz (scripts/machine, {seconds:.0f} s): {100 * share:.1f} % of one "
          "core (budget 15 %); "
          f"render + encode in the node, per second: p50 {np.median(p50):.2f} ms, p99 {np.median(p99):.2f} ms "
          f"(worst second {max(p99):.2f} ms; budget 20 ms); frames {np.mean(sizes) / 1e3:.1f} KB")


def glass_part(seconds: float) -> None:
    from playwright.sync_api import sync_playwright

    from excavator_bags.analysis import read_messages
    from excavator_common import topics
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("glass to glass needs Chromium (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="camera-glass-") as tmp:
        env = _env(Path(tmp))
        logs, bag = Path(tmp) / "run", Path(tmp) / "bag"
        params = ["--params-file", str(REPO / "config" / "stack.yaml")]
        procs = []
        try:
            for side in ("record", "network", "remote", "machine"):
                extra = ["-o", str(bag)] if side == "record" else []
                with open(Path(tmp) / f"{side}.out", "wb") as out:
                    procs.append(subprocess.Popen([str(REPO / "scripts" / side), *extra, *params], env=env, stdout=out,
                                                  stderr=subprocess.STDOUT, start_new_session=True))
                if side == "record":
                    _wait_for(logs / "recorder.log", "recording to")
            _wait_for(logs / "plant.log", "base plant running")
            with socket.socket() as probe:
                probe.bind(("127.0.0.1", 0))
                port = probe.getsockname()[1]
            with open(logs / "web.log", "wb") as out:
                procs.append(subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "web", "--port", str(port),
                                               "--ros-args", "--params-file", str(REPO / "config" / "excavator.yaml")],
                                              env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True))
            _wait_for(logs / "web.log", "operator station: ")
            url = (logs / "web.log").read_text().split("operator station: ")[1].split()[0]
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(url)
                time.sleep(3.0)
                page.click("#dig")                  # the arm moves: every frame differs
                page.evaluate("window.excavator.metrics.camera.glassMs.length = 0")
                time.sleep(seconds)
                glass = page.evaluate("window.excavator.metrics.camera.glassMs")
                browser.close()
        finally:
            for proc in reversed(procs):
                _stop(proc)
        delays = [(t - (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)) / 1e6
                  for _, t, m in read_messages(bag, {topics.remote(topics.CAMERA_IMAGE)})]
        sent = [(t - (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)) / 1e6
                for _, t, m in read_messages(bag, {topics.machine(topics.CAMERA_IMAGE)})]
    link = float(np.percentile(delays, 50)) - float(np.percentile(sent, 50))
    p50, p95 = np.percentile(glass, 50), np.percentile(glass, 95)
    print(f"glass to glass over the default link ({len(glass)} frames, {seconds:.0f} s): p50 {p50:.1f} ms, p95 {p95:.1f} "
          f"ms; the camera's stamp to the machine-side topic p50 {np.percentile(sent, 50):.1f} ms, to the remote side "
          f"p50 {np.percentile(delays, 50):.1f} ms (the link's share p50 {link:.1f} ms)")
    print(f"  budget p50 <= link + 50 = {link + 50:.1f} ms: {'met' if p50 <= link + 50 else 'NOT met'}; "
          f"p95 <= link + 100 = {link + 100:.1f} ms: {'met' if p95 <= link + 100 else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", default="render,node,glass", help="which parts to run (default all)")
    parser.add_argument("--seconds", type=float, default=30.0, help="how long the node and glass parts run")
    options = parser.parse_args()
    parts = options.part.split(",")
    if not set(parts) <= {"render", "node", "glass"} or options.seconds <= 0:
        parser.error("--part is a list of render, node, glass; --seconds > 0")
    for part in parts:
        {"render": render_part, "node": lambda: node_part(options.seconds),
         "glass": lambda: glass_part(options.seconds)}[part]()


if __name__ == "__main__":
    main()
