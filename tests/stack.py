"""Start the real stack through its launch scripts, in a ROS domain of its own, and stop it."""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SIDES = ("record", "network", "remote", "machine")
ROS_VARIABLES = ("ROS_DOMAIN_ID", "FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE")
READY = {"network_emulator": "forwarding", "position_controller": "ready", "arm_controller": "ready",
         "velocity_controller": "ready", "plant": "base plant running"}


def alive(pid: int) -> bool:
    """Whether a process with this PID exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def logged_pids(logs: Path) -> list[int]:
    """Every PID the launch scripts logged in ``logs`` as started (or restarted)."""
    return [int(p) for log in sorted(logs.glob("*.log")) for p in re.findall(r"started \w+ \(pid (\d+)", log.read_text())]


def isolated_env(log_root: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(random.randint(101, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds.xml"),
               EXCAVATOR_LOG_ROOT=str(log_root), EXCAVATOR_RUN_ID="run", PYTHONUNBUFFERED="1")
    return env


class Stack:
    """The four launch scripts as separate process groups, like ``scripts/demo`` starts them."""

    def __init__(self, tmp: Path, *params: Path, arm_controller_at: str = "machine") -> None:
        self.tmp = tmp
        self.bag = tmp / "bag"
        self.logs = tmp / "logs" / "run"
        self.env = isolated_env(tmp / "logs")
        self.env["ARM_CONTROLLER_AT"] = arm_controller_at
        self.params = [a for p in (REPO / "config" / "stack.yaml", *params) for a in ("--params-file", str(p))]
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self) -> None:
        self.logs.mkdir(parents=True, exist_ok=True)
        for side in SIDES:
            extra = ["-o", str(self.bag)] if side == "record" else []
            with open(self.logs / f"{side}.log", "wb") as log:
                self.procs[side] = subprocess.Popen([str(REPO / "scripts" / side), *extra, *self.params],
                                                    env=self.env, start_new_session=True,
                                                    stdout=log, stderr=subprocess.STDOUT)
            if side == "record":
                self.wait_for_log("recorder", "recording to", 30.0)
        for node, text in READY.items():
            self.wait_for_log(node, text, 60.0)

    def wait_for_log(self, node: str, text: str, timeout_s: float, times: int = 1) -> None:
        """Wait until ``node``'s log holds ``text`` ``times`` times (a restarted node appends to it)."""
        deadline = time.monotonic() + timeout_s
        path = self.logs / f"{node}.log"
        while time.monotonic() < deadline:
            if path.exists() and path.read_text().count(text) >= times:
                return
            time.sleep(0.1)
        raise TimeoutError(f"{node} did not log {text!r} within {timeout_s} s")

    def node_pid(self, node: str) -> int:
        """PID of a node started by one of the scripts (from the script's own log line)."""
        for side in SIDES:
            log = self.logs / f"{side}.log"
            if log.exists():
                found = re.findall(rf"started {node} \(pid (\d+)", log.read_text())
                if found:
                    return int(found[-1])             # the latest, after a restart
        raise LookupError(node)

    def console(self, *args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
        cmd = [str(REPO / ".venv" / "bin" / "excavator-console"), *args, "--ros-args",
               "--params-file", str(REPO / "config" / "excavator.yaml")]
        return subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=timeout_s)

    def stop(self) -> None:
        """SIGTERM in order: machine, remote, network, recorder; each must exit within 10 s."""
        for side in reversed(SIDES):
            proc = self.procs.get(side)
            if proc is None or proc.poll() is not None:
                continue
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                raise AssertionError(f"scripts/{side} did not stop within 10 s of SIGTERM") from None

    def start_mission(self, name: str = "default", timeout_s: float = 120.0) -> subprocess.Popen[str]:
        """The operator console sending ``config/missions/NAME.yaml`` and waiting for it."""
        return subprocess.Popen([str(REPO / ".venv" / "bin" / "excavator-console"), "mission",
                                 str(REPO / "config" / "missions" / f"{name}.yaml"), "--wait", "--timeout",
                                 f"{timeout_s:g}"], env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)

    @contextmanager
    def probe(self, name: str) -> Iterator:
        """An rclpy node called ``name`` in this stack's domain (an intruder, a misbehaving console);
        the test process's environment is restored afterwards."""
        import rclpy
        from rclpy.node import Node
        saved = {variable: os.environ.get(variable) for variable in ROS_VARIABLES}
        os.environ.update({variable: self.env[variable] for variable in ROS_VARIABLES})
        rclpy.init()
        node = Node(name)
        try:
            yield node
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
            for variable, value in saved.items():
                if value is None:
                    os.environ.pop(variable, None)
                else:
                    os.environ[variable] = value

    def started_pids(self) -> list[int]:
        """Every node PID the scripts report having started."""
        return logged_pids(self.logs)

    def kill_everything(self) -> None:
        """Clean-up after a failed test: every script and node this stack started, by PID."""
        for pid in [p.pid for p in self.procs.values()] + self.started_pids():
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for proc in self.procs.values():
            proc.wait()


def spin(node, seconds: float, until=lambda: False) -> None:
    """Spin a probe node for ``seconds`` or until ``until()`` holds."""
    import rclpy
    end = time.monotonic() + seconds
    while time.monotonic() < end and not until():
        rclpy.spin_once(node, timeout_sec=0.02)
