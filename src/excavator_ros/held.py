"""Messages held until the ROS graph names their senders, for the receivers that check authority.

The first message of a new, legitimate sender often arrives before the graph has its node's name:
such a message is held (the latest per key) and checked again every 20 ms, then handed on with the
graph's answer once it names every publisher, or after ``SETTLE_TIMEOUT_S`` with whatever it lists
(the receiver then refuses it). The check's timer runs only while something is held: an idle 50 Hz
timer costs about 12 ms of CPU a second.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Generic, TypeVar

from rclpy.node import Node

from excavator_common.guards import SETTLE_TIMEOUT_S, Source, SourceQuery

T = TypeVar("T")
CHECK_PERIOD_S = 0.02


class HeldForSender(Generic[T]):
    """``hold(key, item, query)`` keeps ``item`` until ``Source(query)`` settles (or the timeout);
    then ``release(item, source)`` is called, from the node's executor."""

    def __init__(self, node: Node, release: Callable[[T, Source], None]) -> None:
        self._release = release
        self._held: dict[str, tuple[T, SourceQuery, float]] = {}
        self._timer = node.create_timer(CHECK_PERIOD_S, self._check)
        self._timer.cancel()

    def hold(self, key: str, item: T, query: SourceQuery) -> None:
        """Hold ``item`` in place of any earlier one of ``key`` (which keeps its waiting time)."""
        since = self._held[key][2] if key in self._held else time.monotonic()
        self._held[key] = (item, query, since)
        if self._timer.is_canceled():
            self._timer.reset()

    def __contains__(self, key: object) -> bool:
        return key in self._held

    @property
    def checking(self) -> bool:
        """Whether the check's timer runs (only while something is held)."""
        return not self._timer.is_canceled()

    def _check(self) -> None:
        for key, (item, query, since) in list(self._held.items()):
            source = Source(query)
            if source.settled or time.monotonic() - since >= SETTLE_TIMEOUT_S:
                del self._held[key]
                self._release(item, source)
        if not self._held:
            self._timer.cancel()

