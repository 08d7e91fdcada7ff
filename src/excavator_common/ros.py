"""rclpy plumbing shared by every node: parameters from dataclasses, start-up, log throttling."""

from __future__ import annotations

import dataclasses
import signal
import sys
import threading
import time
from typing import Any, Callable, TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

T = TypeVar("T")
RCLError = _rclpy.RCLError
NS = 1_000_000_000


class StartupError(RuntimeError):
    """A node cannot start with the parameters it was given."""


def declare_dataclass(node: Node, cls: type[T], prefix: str, *, read_only: bool = True) -> T:
    """Declare ``prefix.<field>`` parameters with the dataclass defaults and build ``cls``.

    Values are validated by the dataclass itself; a bad value stops start-up with a message
    naming the parameter.
    """
    values: dict[str, Any] = {}
    for field in dataclasses.fields(cls):  # type: ignore[arg-type]
        name = f"{prefix}.{field.name}"
        descriptor = ParameterDescriptor(description=f"{cls.__name__}.{field.name}", read_only=read_only)
        values[field.name] = node.declare_parameter(name, field.default, descriptor).value
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise StartupError(f"parameters {prefix}.*: {exc}") from exc


def now_ns(node: Node) -> int:
    return node.get_clock().now().nanoseconds


UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"   # what discovery reports before a participant's node names arrive


def unexpected_publishers(publishers: dict[str, list[str]], allowed: set[str]) -> tuple[str, ...]:
    """``"node on topic"`` for every publisher of a command topic whose node is not ``allowed``."""
    return tuple(sorted(f"{name} on {topic}" for topic, names in publishers.items() for name in names
                        if name not in allowed))


class CommandAuthority:
    """Watches who publishes on a node's command topics (see SECURITY.md).

    Every ``period_s`` the graph is asked for the publishers of ``topics``; ``on_change`` gets
    the unexpected ones (empty tuple when all is well) whenever that set changes, and each
    change is logged once. Node names are what DDS discovery reports: this keeps honest
    mistakes and stray tools (a bag player, a second console) off the machine, not an attacker
    who can name a node like the emulator. A publisher whose node name discovery has not yet
    delivered counts as unexpected only once it stays unnamed for ``unnamed_grace_s``.
    """

    def __init__(self, node: Node, topics: list[str], allowed: list[str], on_change: Callable[[tuple[str, ...]], None],
                 period_s: float = 0.2, unnamed_grace_s: float = 2.0) -> None:
        self._node = node
        self._unnamed_since: float | None = None
        self._grace_s = unnamed_grace_s
        self._topics = list(topics)
        self._allowed = set(allowed)
        self._on_change = on_change
        self.intruders: tuple[str, ...] = ()
        node.create_timer(period_s, self.check)

    def check(self) -> None:
        publishers = {t: [i.node_name for i in self._node.get_publishers_info_by_topic(t)] for t in self._topics}
        intruders = unexpected_publishers(publishers, self._allowed)
        unnamed = any(i.startswith(UNKNOWN_NODE) for i in intruders)
        now = time.monotonic()
        self._unnamed_since = (self._unnamed_since or now) if unnamed else None
        if unnamed and now - self._unnamed_since < self._grace_s:
            intruders = tuple(i for i in intruders if not i.startswith(UNKNOWN_NODE))
        if intruders == self.intruders:
            return
        if intruders:
            self._node.get_logger().error(f"unexpected publisher(s): {', '.join(intruders)} (allowed: "
                                          f"{sorted(self._allowed)}): refusing commands, stopping")
        else:
            self._node.get_logger().warning("the unexpected publishers are gone")
        self.intruders = intruders
        self._on_change(intruders)


class BurstLogger:
    """Logs the first problem of a burst at once and the rest as one summary line.

    A subscriber fed a stream of bad messages writes one line per burst, not one per message.
    """

    def __init__(self, node: Node, what: str, quiet_period_s: float = 5.0) -> None:
        self._log = node.get_logger()
        self._what = what
        self._quiet_s = quiet_period_s
        self._last_s = -float("inf")
        self._suppressed = 0

    def __call__(self, reason: object) -> None:
        t = time.monotonic()
        if t - self._last_s >= self._quiet_s:
            extra = f" ({self._suppressed} more since the last report)" if self._suppressed else ""
            self._log.error(f"rejected {self._what}: {reason}{extra}")
            self._last_s, self._suppressed = t, 0
        else:
            self._suppressed += 1


def _drain(node: Node, executor: SingleThreadedExecutor) -> None:
    """Handle what is already queued, for nodes that ask for it (``drain_s``, e.g. a recorder)."""
    drain_s = getattr(node, "drain_s", 0.0)
    if not drain_s:
        return
    deadline = time.monotonic() + drain_s
    idle_since = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - idle_since < 0.3:
        before = node.handled_messages
        executor.spin_once(timeout_sec=0.05)
        if node.handled_messages != before:
            idle_since = time.monotonic()


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Start-up and shutdown for every node; returns the exit code.

    SIGINT and SIGTERM end the spin loop while the ROS context is still valid, so that a node's
    ``close()`` can still publish (final statistics) and flush (a bag) before shutdown.
    """
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        rclpy.init(args=args if args is not None else sys.argv,
                   signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:    # e.g. a parameter file that is not valid YAML: the message names it
        print(f"error: cannot start: {exc}", file=sys.stderr)
        return 2
    node: Node | None = None
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (StartupError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None and rclpy.ok():
            _drain(node, executor)
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close) and rclpy.ok():
                close()
            if rclpy.ok():
                # Reliable samples published just before shutdown (a last sample, final
                # statistics) must reach every matched reader before the writers go away:
                # 0.5 s in all, not per publisher, so that a stopping side stays well within 5 s.
                deadline = time.monotonic() + 0.5
                for publisher in node.publishers:
                    remaining = deadline - time.monotonic()
                    if remaining > 0.0:
                        publisher.wait_for_all_acked(Duration(seconds=remaining))
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
