"""What every stepper offers its runners: input ports, an outbox, a clock to be ticked by.

A runner (a ROS node, or the batch runner's event queue) delivers each received value to the
port's handler with the time of arrival, collects what the stepper emitted with
:meth:`Stepper.take_outputs` after every call, and calls :meth:`Stepper.tick` no later than
:meth:`Stepper.next_tick_ns`. That is the whole contract; the rules live in the handlers. Every
status a stepper emits also goes to ``/diagnostics``, its lines named ``<node>: <line>``, as ROS
tools (rqt_robot_monitor, Foxglove's diagnostics panels) expect.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from excavator_common import topics
from excavator_common.guards import Log, Refusals, Source, no_log
from excavator_common.values import Status, for_diagnostics

Handler = Callable[[int, Any, Source], None]


@dataclass(frozen=True)
class Port:
    """One input topic of a stepper.

    ``authority``: the handler decides on the sender, so the runner must pass the topic's
    publishers (:class:`Source`); a runner may hold such a message until the graph names every
    publisher (at most :data:`excavator_common.guards.SETTLE_TIMEOUT_S`), so that the first message
    of a new, legitimate sender is not refused for being early. ``needs_source(value)``: whether
    this value's handling depends on the sender (an e-stop engage does not, and is never held).
    ``max_rate_hz`` > 0: a runner drops messages beyond this rate before decoding them (flood
    protection); the burst allowance is half a second's worth.
    """

    topic: str
    handler: Handler
    authority: bool = False
    max_rate_hz: float = 0.0
    needs_source: Callable[[Any], bool] = lambda value: True


class Stepper:
    """Base of the steppers: the outbox, refusal counting and the log sink."""

    node_name = ""

    def __init__(self, log: Log = no_log) -> None:
        self.log = log
        self.refusals = Refusals(log, self.node_name or type(self).__name__)
        self.inputs: tuple[Port, ...] = ()
        self.outputs: tuple[str, ...] = ()
        self._outbox: list[tuple[str, Any]] = []

    def emit(self, topic: str, value: Any) -> None:
        self._outbox.append((topic, value))
        if isinstance(value, Status) and topic != topics.DIAGNOSTICS:
            self._outbox.append((topics.DIAGNOSTICS, for_diagnostics(self.node_name, value)))

    def take_outputs(self) -> list[tuple[str, Any]]:
        """Everything emitted since the last call, in order: (topic, value)."""
        out, self._outbox = self._outbox, []
        return out

    def next_tick_ns(self) -> int | None:
        """When :meth:`tick` must next be called (None: it need not be)."""
        return None

    def tick(self, now_ns: int) -> None:
        """Time-driven work up to ``now_ns`` (sampling, periodic status)."""

    def describe(self) -> str:
        """One line on what the stepper does with which settings (logged when its node is ready)."""
        return ""

    def on_malformed(self, now_ns: int, topic: str, reason: str, kind: str = "malformed") -> None:
        """A message on ``topic`` could not be decoded (``kind`` malformed) or was too large
        (``oversized``): refused, counted, logged."""
        self.refusals(now_ns, kind, f"{topic}: {reason}")

    def on_flood(self, now_ns: int, topic: str) -> None:
        """A message on ``topic`` came faster than its port's rate limit and was dropped unread."""
        self.refusals(now_ns, "flood", f"{topic}: more than the port's rate limit; dropped unread")

    def info(self, text: str) -> None:
        self.log(logging.INFO, text)

    def warning(self, text: str) -> None:
        self.log(logging.WARNING, text)

    def error(self, text: str) -> None:
        self.log(logging.ERROR, text)
