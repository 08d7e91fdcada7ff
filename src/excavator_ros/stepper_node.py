"""The one ROS adapter of a stepper: its ports become raw subscriptions, its outputs publishers.

Per received message, cheapest check first: the port's rate limit (a flood is dropped unread),
the codec's size and shape checks (:func:`excavator_common.codec.decode`), then the stepper's
handler, which decides on the sender itself: for ports that check authority it gets the topic's
publishers from the ROS graph, asked for that very message. Whatever the stepper emitted is
encoded and published at once. A message that makes a handler fail is logged (bounded, at most
once a second) and dropped: a bad message never stops the node.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from typing import Any, Generic, TypeVar, cast

from rclpy.node import Node

from excavator_common import codec, topics
from excavator_common.guards import Source, SourceQuery, TokenBucket, bounded
from excavator_common.topics import KNOWN_TYPES
from excavator_ros import qos
from excavator_ros.held import HeldForSender
from excavator_ros.runtime import declare_config, log_sink, message_class, now_ns, publisher_names
from excavator_sides.stepper import Port, Stepper

C = TypeVar("C")
NO_SOURCE = Source(lambda: ((), 0))


class StepperNode(Node, Generic[C]):
    """A node around one stepper; ``build(config, log, started_ns)`` makes the stepper."""

    def __init__(self, name: str, config_cls: type[C], build: Callable[[C, Any, int], Stepper]) -> None:
        super().__init__(name)
        self.config: C = declare_config(self, config_cls)
        self.started_ns = now_ns(self)
        self.stepper = build(self.config, log_sink(self), self.started_ns)
        codec.warm_up([*self.stepper.outputs, *(p.topic for p in self.stepper.inputs)])
        self._outputs = {topic: self.create_publisher(message_class(KNOWN_TYPES[topic]), topic,
                                                         qos.for_topic(topic))
                            for topic in (*self.stepper.outputs, topics.DIAGNOSTICS)}
        self._buckets: dict[str, TokenBucket] = {}
        self._queries: dict[str, SourceQuery] = {}
        self._last_failure = 0.0
        for port in self.stepper.inputs:
            if port.max_rate_hz > 0.0:
                self._buckets[port.topic] = TokenBucket(port.max_rate_hz, max(5.0, port.max_rate_hz / 2.0))
            self._subscribe(port)
        # The latest message per port whose sender the graph cannot name yet.
        self.held: HeldForSender[tuple[Port, Any]] = HeldForSender(self, self._release)

    def _subscribe(self, port: Port) -> None:
        holder: list[Any] = []

        def query() -> tuple[list[str], int]:
            return publisher_names(self, holder[0]), holder[0].get_publisher_count()

        self._queries[port.topic] = query
        holder.append(self.create_subscription(message_class(KNOWN_TYPES[port.topic]), port.topic,
                                               lambda data: self.receive(port, cast(bytes, data)), qos.for_topic(port.topic),
                                               raw=True))

    def receive(self, port: Port, data: bytes, source: Source | None = None) -> None:
        """One message: rate limit, decode, then the handler (``source``: for tests, else the graph)."""
        now = now_ns(self)
        bucket = self._buckets.get(port.topic)
        if bucket is not None and not bucket.take(now):
            self.stepper.on_flood(now, port.topic)
        else:
            try:
                value = codec.decode(port.topic, data)
            except codec.MessageError as exc:
                self.stepper.on_malformed(now, port.topic, str(exc), exc.kind)
            else:
                if source is None:
                    source = Source(self._queries[port.topic]) if port.authority else NO_SOURCE
                if port.authority and port.needs_source(value) and not source.settled:
                    self.held.hold(port.topic, (port, value), self._queries[port.topic])
                else:
                    self._handle(port, now, value, source)
        self.publish_outputs()

    def _handle(self, port: Port, now: int, value: Any, source: Source) -> None:
        try:
            port.handler(now, value, source)
        except Exception as exc:  # noqa: BLE001 - a message must never stop the node
            self._failed(f"handling a message on {port.topic}", exc, "message dropped")

    def _release(self, held: tuple[Port, Any], source: Source) -> None:
        port, value = held
        self._handle(port, now_ns(self), value, source)
        self.publish_outputs()

    def _failed(self, doing: str, exc: Exception, outcome: str) -> None:
        """An internal error while ``doing`` something, logged at most once a second, with ``outcome``."""
        if time.monotonic() - self._last_failure >= 1.0:
            self._last_failure = time.monotonic()
            where = traceback.extract_tb(exc.__traceback__)[-1]
            self.get_logger().error(bounded(f"internal error {doing}: {type(exc).__name__}: "
                                            f"{exc} (at {where.filename}:{where.lineno}); {outcome}"))

    def publish_outputs(self) -> None:
        for topic, value in self.stepper.take_outputs():
            self._outputs[topic].publish(codec.encode(topic, value))

    def ready(self, text: str) -> None:
        self.get_logger().info(f"{self.get_name()} ready: {text}")
