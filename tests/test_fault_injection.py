"""Fault injection, asserted from the bag: SIGKILL each process of a running mission in turn.

Expected (README, "Stop semantics"): when the command path is cut the machine stops within the
watchdog time plus one sample; the launch script restarts the killed node; with the default
resume policy the base then waits for the operator's release; the recorder's and the console's
deaths do not disturb control; when the velocity loop dies the wheels brake; nothing is left
running and no stale shared memory remains.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from excavator_bags.analysis import read_messages
from excavator_bags.recover import recover
from excavator_common import topics
from stack import REPO, Stack, alive

pytestmark = pytest.mark.integration
NS = 1_000_000_000
WATCHDOG_S, SAMPLE_S = 0.5, 0.05


def _stamp(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def base_status(bag):
    return [(_stamp(m) / NS, {kv.key: kv.value for kv in m.status[0].values})
            for _, _, m in read_messages(bag, {topics.BASE_STATUS})]


def arrivals(bag, topic):
    return [t / NS for _, t, _ in read_messages(bag, {topic})]


def zombie_segments() -> int:
    out = subprocess.run([str(REPO / ".venv" / "bin" / "fastdds"), "shm", "clean"], capture_output=True, text=True).stdout
    return int(out.split("zombie segments cleaned")[0].split()[-1])


@pytest.fixture
def running(tmp_path, request):
    """A stack with a mission under way (a console waiting for it): the default mission, or
    ``config/missions/NAME.yaml`` for a test parametrized indirectly with NAME (the tests that wait
    for the mission's end take the short one)."""
    zombie_segments()                                     # start from a clean slate
    stack = Stack(tmp_path)
    stack.env["EXCAVATOR_RESTART_DELAY_S"] = "1"
    try:
        stack.start()
        console = stack.start_mission(getattr(request, "param", "default"))
        stack.wait_for_log("position_controller", "mission 1: running", 60.0)
        time.sleep(4.0)
        yield stack, console
    finally:
        if console.poll() is None:
            console.kill()
        console.communicate()
        stack.kill_everything()


def finish(stack: Stack) -> None:
    """Stop in order and check nothing is left behind."""
    stack.stop()
    left = [pid for pid in stack.started_pids() if alive(pid)]
    assert not left, f"processes left behind: {left}"
    assert zombie_segments() == 0, "stale Fast DDS shared memory after the run"


def kill(stack: Stack, node: str) -> float:
    os.kill(stack.node_pid(node), signal.SIGKILL)
    return time.time()


def stopped_in_time(stack: Stack, killed_at: float) -> float:
    """From the bag: the machine entered comm_lost within watchdog + one sample of its last command."""
    last = [t for t in arrivals(stack.bag, topics.machine(topics.CMD_VEL)) if t < killed_at + 0.2][-1]
    stopped = next(t for t, v in base_status(stack.bag) if t > last and v["state"] == "comm_lost")
    print(f"machine stopped {stopped - last:.3f} s after the last command")
    assert stopped - last <= WATCHDOG_S + SAMPLE_S
    return stopped


def release_and_check(stack: Stack, killed_at: float) -> None:
    """After the restart the base waits for the operator; a release re-enables it."""
    stack.wait_for_log("velocity_controller", "watchdog: no accepted control packet", 10.0)
    stack.wait_for_log("velocity_controller", "until the operator releases it", 30.0)
    time.sleep(1.0)
    released = time.time()
    assert stack.console("release").returncode == 0
    time.sleep(1.5)
    finish(stack)
    stopped = stopped_in_time(stack, killed_at)
    status = base_status(stack.bag)
    waiting = [t for t, v in status if v["state"] == "awaiting_enable"]
    assert waiting and stopped < waiting[0] < released
    assert all(float(v["v_ref_m_s"]) == 0.0 for t, v in status if stopped <= t < released)
    assert any(v["state"] == "running" for t, v in status if t > released), "the release did not re-enable the base"


def test_remote_controller_killed_stops_the_machine_restart_waits_for_release(running):
    stack, _ = running
    killed = kill(stack, "position_controller")
    stack.wait_for_log("remote", "restarted position_controller", 20.0)
    release_and_check(stack, killed)


def test_emulator_killed_stops_the_machine_and_aborts_the_mission(running):
    stack, _ = running
    killed = kill(stack, "network_emulator")
    stack.wait_for_log("network", "restarted network_emulator", 20.0)
    release_and_check(stack, killed)
    missions = [m.status[0] for _, _, m in read_messages(stack.bag, {topics.MISSION_STATUS}) if m.status]
    assert any("communication lost" in s.message or "the machine stopped" in s.message for s in missions), \
        "the remote side did not abort the mission"


@pytest.mark.parametrize("running", ["short"], indirect=True)
def test_console_killed_does_not_disturb_the_mission(running):
    stack, console = running
    os.killpg(console.pid, signal.SIGKILL)
    stack.wait_for_log("position_controller", "mission 1: done", 90.0)
    finish(stack)
    states = {v["state"] for _, v in base_status(stack.bag)}
    assert "comm_lost" not in states and "running" in states
    done = [m.status[0] for _, _, m in read_messages(stack.bag, {topics.MISSION_STATUS})
            if m.status and {kv.key: kv.value for kv in m.status[0].values}["state"] == "done"]
    assert done


def test_recorder_killed_does_not_disturb_control_and_its_bag_is_recoverable(running):
    stack, _ = running
    killed = kill(stack, "recorder")
    stack.wait_for_log("record", "restarted recorder", 20.0)
    stack.wait_for_log("recorder", "scheduling: ", 30.0, times=2)     # the new one has subscribed
    print(f"the restarted recorder subscribed {time.time() - killed:.2f} s after the kill")
    time.sleep(3.0)                                    # the default mission is still under way
    finish(stack)
    second = stack.bag.with_name(f"{stack.bag.name}.1")
    states = [v["state"] for _, v in base_status(second)]
    assert states and set(states) == {"running"}, f"control was disturbed: {set(states)}"
    result = recover(stack.bag)
    last = max(t for _, t, _ in read_messages(stack.bag)) / NS
    print(f"recovered {result.messages} messages; the last {killed - last:.2f} s before the kill are lost")
    assert killed - last < 1.2


def test_velocity_loop_killed_the_wheels_brake_and_it_comes_back(running):
    stack, _ = running
    killed = kill(stack, "velocity_controller")
    stack.wait_for_log("plant", "wheel watchdog", 10.0)
    stack.wait_for_log("machine", "restarted velocity_controller", 20.0)
    stack.wait_for_log("velocity_controller", "ready", 60.0, times=2)
    ready = time.time()
    time.sleep(2.0)
    finish(stack)
    commands = [_stamp(m) / NS for _, _, m in read_messages(stack.bag, {topics.WHEEL_TORQUE_CMD})]
    last = max(t for t in commands if t < killed + 0.2)
    wheels = [(_stamp(m) / NS, list(m.velocity), list(m.effort))
              for _, _, m in read_messages(stack.bag, {topics.WHEEL_STATES})]
    # The watchdog counts its 100 ms from the last command's arrival, which a busy machine delays
    # past its stamp: from 250 ms after the stamp on, every sample must show the brake law.
    braking = [(t, w, e) for t, w, e in wheels if last + 0.25 <= t < last + 1.0]
    assert braking, "no wheel samples after the loop died"
    opposing = [t for t, w, e in wheels if t > last and all(tau * rate < 0.0 for tau, rate in zip(e, w))]
    print(f"brake law from {opposing[0] - last:.3f} s after the last command's stamp" if opposing
          else "the brake law never applied")
    wrong = [(t, w, e) for t, w, e in braking if not all(tau * rate <= 0.0 for tau, rate in zip(e, w))]
    assert not wrong, f"torque does not oppose the rates: {wrong[:3]}"
    rates_1s = [abs(w) for t, ws, _ in wheels if last + 1.0 <= t < last + 1.2 for w in ws]
    moving = max(abs(w) for t, ws, _ in wheels if last - 0.5 < t < last for w in ws)
    print(f"wheel rate {moving:.2f} rad/s before, {max(rates_1s):.3f} rad/s 1 s after the loop died")
    assert moving > 1.0 and max(rates_1s) < 0.25 * moving
    restarted = [(t, v["state"]) for t, v in base_status(stack.bag) if t > last + 1.0]
    assert restarted, "the restarted velocity loop published no status"
    print(f"the restarted loop's first status {restarted[0][0] - ready:.2f} s after it reported ready: "
          f"{sorted({s for _, s in restarted})}")
    # The mission's commands kept coming, but a restarted loop waits for the operator's release.
    assert {s for _, s in restarted} == {"awaiting_enable"}


def test_an_unexpected_command_publisher_stops_the_machine_until_released(running):
    import rclpy
    from geometry_msgs.msg import TwistStamped

    from excavator_common import codec
    from excavator_common.values import VelocityCommand
    from excavator_ros import qos
    stack, _ = running
    with stack.probe("rogue_teleop") as rogue:
        pub = rogue.create_publisher(TwistStamped, topics.machine(topics.CMD_VEL), qos.stream())
        appeared = time.time()
        end = time.monotonic() + 4.0
        while time.monotonic() < end:                     # tries to drive the machine at full speed
            pub.publish(codec.encode(topics.machine(topics.CMD_VEL), VelocityCommand(time.time_ns(), 1.5, 0.0)))
            rclpy.spin_once(rogue, timeout_sec=0.05)
    left = time.time()
    stack.wait_for_log("velocity_controller", "the unauthorised senders are gone", 10.0)
    time.sleep(1.0)
    released = time.time()
    assert stack.console("release").returncode == 0
    time.sleep(1.5)
    finish(stack)
    log = (stack.logs / "velocity_controller.log").read_text()
    assert "['rogue_teleop'] not allowed" in log
    status = base_status(stack.bag)
    refused = [t for t, v in status if v["state"] == "unauthorized"]
    print(f"unauthorized {refused[0] - appeared:.2f} s after the rogue publisher appeared")
    assert refused and refused[0] - appeared < 3.0
    # Not one of its commands was applied: a 1.5 m/s command would show as the machine's 0.5 m/s limit.
    assert max(float(v["v_ref_m_s"]) for _, v in status) <= 0.3
    assert all(float(v["v_ref_m_s"]) == 0.0 for t, v in status if refused[0] <= t < released)
    assert max(abs(float(v["v_m_s"])) for t, v in status if refused[0] + 1.0 <= t < released) < 0.01
    assert any(v["state"] == "awaiting_enable" for t, v in status if left - 1.0 < t < released)
    assert any(v["state"] == "running" for t, v in status if t > released)
    missions = [m.status[0].message for _, _, m in read_messages(stack.bag, {topics.MISSION_STATUS}) if m.status]
    assert any("the machine stopped (unauthorized)" in text for text in missions)
