"""Ctrl-C (SIGINT) or SIGTERM to any launch script stops everything it started within 5 s, with
the bag closed and readable (the demo's ordered stop takes 1.3-1.5 s on an idle 2-core machine)."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from rosbags.rosbag2 import Reader

from stack import REPO, Stack, alive, isolated_env, logged_pids

pytestmark = pytest.mark.integration
LIMIT_S = 5.0


def _stop(proc: subprocess.Popen, sig: int, children: list[int] = ()) -> float:
    """Send ``sig``; if the script hangs, kill it and the children it started (own sessions each)."""
    began = time.monotonic()
    proc.send_signal(sig)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        for pid in (proc.pid, *children):
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        proc.wait()
    return time.monotonic() - began


def test_each_side_script_stops_on_sigint_or_sigterm(tmp_path):
    stack = Stack(tmp_path)
    try:
        stack.start()
        assert stack.console("mission", str(REPO / "config" / "missions" / "short.yaml")).returncode == 0
        time.sleep(3.0)
        pids = stack.started_pids()
        took = {side: _stop(stack.procs[side], sig) for side, sig in
                (("machine", signal.SIGINT), ("remote", signal.SIGTERM), ("network", signal.SIGINT),
                 ("record", signal.SIGTERM))}
    finally:
        stack.kill_everything()
    print("stop times: " + ", ".join(f"{side} {t:.2f} s" for side, t in took.items()))
    assert all(t < LIMIT_S for t in took.values()), took
    assert not [p for p in pids if alive(p)], "a node outlived its script"
    with Reader(stack.bag) as reader:
        assert reader.message_count > 100 and reader.duration > 3 * 10**9


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_the_demo_stops_everything_and_closes_the_bag(tmp_path, sig):
    env = isolated_env(tmp_path / "logs")
    bag = tmp_path / "bag"
    with open(tmp_path / "demo.log", "wb") as log:
        demo = subprocess.Popen([str(REPO / "scripts" / "demo"), "--mission",
                                 str(REPO / "config" / "missions" / "short.yaml"),
                                 "-o", str(bag)], env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    logs = tmp_path / "logs" / "run"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((logs / "position_controller.log").exists() and
                                               "running" in (logs / "position_controller.log").read_text()):
        time.sleep(0.2)
    time.sleep(2.0)
    pids = logged_pids(logs)
    took = _stop(demo, sig, pids)
    print(f"demo stopped {took:.2f} s after {signal.Signals(sig).name}")
    assert took < LIMIT_S
    assert pids and not [p for p in pids if alive(p)], "a process outlived the demo"
    with Reader(bag) as reader:
        assert reader.message_count > 100
