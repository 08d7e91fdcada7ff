"""The nodes' runtime: the plant's sampling clock wakes it at the sample instants, the release of
held commands runs only while one is held, and a node can be profiled."""

from __future__ import annotations

import pstats
import time

from rclpy.experimental import EventsExecutor

from excavator_common import codec, topics
from excavator_common.guards import SETTLE_TIMEOUT_S, UNKNOWN_NODE, Source
from excavator_common.values import NS, TorqueCommand
from excavator_ros.nodes import PlantNode
from excavator_ros.runtime import _profiled, now_ns


def test_the_plant_node_samples_on_its_timer_phase(ros):
    """Sampling starts on the timer's phase, so every sample instant is a timer call: the offset
    between the next call and the next sample is a whole number of grid periods (up to the few
    microseconds between reading the clock and the timer)."""
    node = PlantNode()
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        grid = node.plant.sample_grid_ns
        assert node._timer.timer_period_ns == grid == 10_000_000
        deadline = time.monotonic() + 10.0
        while not node.plant.started and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert node.plant.started
        for _ in range(3):                    # checked again after a few wake-ups
            next_call = now_ns(node) + node._timer.time_until_next_call()
            offset = (next_call - node.plant.next_tick_ns()) % grid
            assert min(offset, grid - offset) < 200_000, f"timer {offset / 1e6:.3f} ms off the sample grid"
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


def test_a_command_from_an_unnamed_sender_is_held_and_the_release_timer_runs_only_meanwhile(ros):
    """The graph has not named the sender yet: the torque is held, not applied, and the release
    timer runs; after SETTLE_TIMEOUT_S with nobody named it is refused, and the timer stops."""
    node = PlantNode()
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        plant = node.plant
        plant.start(now_ns(node) - 2 * NS)
        held = node.held
        assert not held.checking                             # nothing held: no wake-ups
        port = next(p for p in plant.inputs if p.topic == topics.WHEEL_TORQUE_CMD)
        data = codec.encode(topics.WHEEL_TORQUE_CMD, TorqueCommand(now_ns(node), (0.25, 0.125)))
        node.receive(port, data, Source(lambda: ((UNKNOWN_NODE,), 1)))
        assert topics.WHEEL_TORQUE_CMD in held and held.checking
        assert tuple(plant.base.torque) != (0.25, 0.125)
        deadline = time.monotonic() + SETTLE_TIMEOUT_S + 3.0
        while topics.WHEEL_TORQUE_CMD in held and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert topics.WHEEL_TORQUE_CMD not in held and not held.checking
        assert plant.refusals.counts.get("unauthorized") == 1   # this test's graph lists no publisher
        assert tuple(plant.base.torque) != (0.25, 0.125)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


def _busy() -> int:
    return sum(i * i for i in range(20_000))


def test_a_node_is_profiled_into_its_own_file_only_when_asked(tmp_path, monkeypatch):
    monkeypatch.delenv("EXCAVATOR_PROFILE_DIR", raising=False)
    with _profiled("quiet"):
        _busy()
    assert not list(tmp_path.iterdir())
    monkeypatch.setenv("EXCAVATOR_PROFILE_DIR", str(tmp_path / "prof"))
    with _profiled("excavator_plant"):
        _busy()
    stats = pstats.Stats(str(tmp_path / "prof" / "excavator_plant.prof"))
    assert any(name == "_busy" for (_, _, name) in stats.stats)
