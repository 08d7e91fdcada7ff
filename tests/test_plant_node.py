"""The plant node's sampling clock: its timer wakes it at the sample instants."""

from __future__ import annotations

import time

from rclpy.experimental import EventsExecutor

from excavator_ros.nodes import PlantNode
from excavator_ros.runtime import now_ns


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
