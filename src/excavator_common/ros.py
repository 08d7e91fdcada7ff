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
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

T = TypeVar("T")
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
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except StartupError as exc:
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
                # statistics) must reach every matched reader before the writers go away.
                for publisher in node.publishers:
                    publisher.wait_for_all_acked(Duration(seconds=0.5))
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
