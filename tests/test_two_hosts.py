"""The stack split across two hosts: two network namespaces joined by a veth pair.

The machine side and the network emulator run in one namespace, the remote side, the recorder
and the console in the other; Fast DDS uses UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, no
shared memory across the namespaces), discovery stays on LOCALHOST plus the one static peer,
and the streams use the wireless QoS (best effort, shallow queues). Needs root for
``ip netns``; skipped with the reason otherwise.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import time

import pytest

from excavator_bags.analysis import summarize_bag
from excavator_bags.info import bag_info
from excavator_bags.reader import BagReader
from stack import REPO, logged_pids

pytestmark = pytest.mark.integration


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True)


@pytest.fixture
def namespaces():
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 to create network namespaces")
    tag = f"{os.getpid() % 10000}{random.randint(0, 99)}"
    machine, remote = f"exm{tag}", f"exr{tag}"
    subnet = f"10.{random.randint(100, 250)}.{random.randint(0, 250)}"
    setup = [("ip", "netns", "add", machine), ("ip", "netns", "add", remote),
             ("ip", "link", "add", f"vm{tag}", "type", "veth", "peer", "name", f"vr{tag}"),
             ("ip", "link", "set", f"vm{tag}", "netns", machine), ("ip", "link", "set", f"vr{tag}", "netns", remote),
             ("ip", "-n", machine, "addr", "add", f"{subnet}.1/24", "dev", f"vm{tag}"),
             ("ip", "-n", remote, "addr", "add", f"{subnet}.2/24", "dev", f"vr{tag}"),
             ("ip", "-n", machine, "link", "set", f"vm{tag}", "up"), ("ip", "-n", remote, "link", "set", f"vr{tag}", "up"),
             ("ip", "-n", machine, "link", "set", "lo", "up"), ("ip", "-n", remote, "link", "set", "lo", "up")]
    try:
        for cmd in setup:
            result = _run(*cmd)
            if result.returncode != 0:
                pytest.skip(f"cannot build network namespaces here: {' '.join(cmd)}: {result.stderr.strip()}")
        yield (machine, f"{subnet}.1"), (remote, f"{subnet}.2")
    finally:
        _run("ip", "netns", "del", machine)
        _run("ip", "netns", "del", remote)


def test_mission_with_the_sides_on_two_hosts(namespaces, tmp_path):
    (machine, machine_ip), (remote, remote_ip) = namespaces
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)), EXCAVATOR_LOG_ROOT=str(tmp_path / "logs"),
               EXCAVATOR_RUN_ID="run", PYTHONUNBUFFERED="1")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    logs = tmp_path / "logs" / "run"
    logs.mkdir(parents=True)
    bag = tmp_path / "bag"
    common = ["--params-file", str(REPO / "config" / "stack.yaml"), "--link-qos", "wireless"]
    sides = [(remote, remote_ip, machine_ip, "record", ["-o", str(bag)]), (machine, machine_ip, remote_ip, "network", []),
             (remote, remote_ip, machine_ip, "remote", []), (machine, machine_ip, remote_ip, "machine", [])]
    procs = []
    try:
        for ns, _, peer, script, extra in sides:
            with open(logs / f"{script}.log", "wb") as log:
                procs.append(subprocess.Popen(["ip", "netns", "exec", ns, str(REPO / "scripts" / script), *extra,
                                               *common, "--peer", peer], env=env, stdout=log,
                                              stderr=subprocess.STDOUT, start_new_session=True))
            time.sleep(1.0 if script == "record" else 0.0)
        deadline = time.monotonic() + 90
        ready = {"network_emulator": "forwarding", "position_controller": "ready", "velocity_controller": "ready",
                 "plant": "base plant running"}
        while time.monotonic() < deadline and not all(
                (logs / f"{n}.log").exists() and t in (logs / f"{n}.log").read_text() for n, t in ready.items()):
            time.sleep(0.2)
        result = subprocess.run(["ip", "netns", "exec", remote, str(REPO / "scripts" / "console"), "--peer", machine_ip,
                                 "--link-qos", "wireless", "mission", str(REPO / "config" / "missions" / "short.yaml"),
                                 "--wait", "--timeout", "90"], env=env, capture_output=True, text=True, timeout=150)
        assert result.returncode == 0, result.stdout + result.stderr
    finally:
        hung = False
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    hung = True
                    proc.kill()
                    proc.wait()
        for pid in logged_pids(logs) if hung else ():      # whatever a hung script left behind
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
    summary = summarize_bag(bag)
    err = summary["position_error_m"]
    print(f"two hosts: mission {summary['mission'].get('state')}, error mean {err['mean'] * 1e3:.2f} mm, "
          f"max {err['max'] * 1e3:.2f} mm; links " +
          ", ".join(f"{n} {link['lost']}/{link['sent']}" for n, link in summary["links"].items()))
    assert summary["mission"]["state"] == "done"
    assert err["mean"] < 0.01
    # The recorder (remote host) saw both sides, so both copies of every link topic crossed the veth.
    for name in ("odom", "cmd_vel"):
        link = summary["links"][name]
        assert link["sent"] > 200 and link["delivered"] > 0.9 * link["sent"]
    info = {t.name: t for t in bag_info(BagReader(bag)).topics}
    assert info["/machine/odom"].offered_qos[0].reliability.name == "BEST_EFFORT"
