"""A node's spin loop survives an event of an entity it has just destroyed (seen in CI: the
recorder replaced a reliable subscription by a best-effort one while the old one's
incompatible-QoS event was still queued, and the events executor raised InvalidHandle), and
nothing else."""

from __future__ import annotations

import pytest
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from excavator_ros.runtime import spin_once


class Raising:
    def __init__(self, exc: Exception) -> None:
        self.exc, self.turns = exc, 0

    def spin_once(self, timeout_sec: float) -> None:
        self.turns += 1
        raise self.exc


def test_an_event_of_a_destroyed_entity_is_dropped():
    executor = Raising(_rclpy.InvalidHandle("cannot use Destroyable because destruction was requested"))
    spin_once(executor, 0.1)  # type: ignore[arg-type]
    assert executor.turns == 1


@pytest.mark.parametrize("exc", [_rclpy.InvalidHandle("some other invalid handle"), RuntimeError("boom")])
def test_anything_else_still_ends_the_spin(exc):
    with pytest.raises(type(exc)):
        spin_once(Raising(exc), 0.1)  # type: ignore[arg-type]
