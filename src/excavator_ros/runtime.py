"""rclpy plumbing shared by every node: configuration from parameters, start-up, shutdown, logging."""

from __future__ import annotations

import contextlib
import cProfile
import importlib
import logging
import math
import os
import signal
import sys
import threading
import time
import typing
from collections.abc import Callable, Iterator
from typing import Any, NoReturn, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from excavator_common.guards import Log
from excavator_common.params import ParameterFileError, accepted_range, from_parameters, parameter_fields
from excavator_ros.qos import LinkQosError

T = TypeVar("T")
RCLError = _rclpy.RCLError

# Units by the suffix of a parameter's name (SI throughout), for the parameter descriptors.
_UNITS = (("_m_s2", "m/s^2"), ("_rad_s2", "rad/s^2"), ("_m_s", "m/s"), ("_rad_s", "rad/s"), ("_mps", "m/s"),
          ("_nms_rad", "N m s/rad"), ("_nm_rad", "N m/rad"), ("_nms", "N m s/rad"), ("_nm", "N m"),
          ("_kgm2", "kg m^2"), ("_kg", "kg"), ("_n_m2", "N/m^2"), ("_rad", "rad"), ("_s", "s"), ("_m", "m"),
          ("_hz", "Hz"), ("_dbm", "dBm"), ("_db", "dB"), ("_mbps", "Mbit/s"), ("_bps", "bit/s"),
          ("_bytes", "bytes"))


class StartupError(RuntimeError):
    """A node cannot start with the parameters it was given."""


def unit(name: str) -> str:
    """The SI unit a parameter's name announces ('' when it names none)."""
    leaf = name.rsplit(".", 1)[-1]
    return next((u for suffix, u in _UNITS if leaf.endswith(suffix)), "")


def _descriptor(name: str, hint: Any, default: Any, cls: type[Any]) -> ParameterDescriptor:
    """Read-only, with the unit its name announces and, for a number, the range its checks accept."""
    text = f"{cls.__name__}.{name}" + (f" [{unit(name)}]" if unit(name) else "")
    d = ParameterDescriptor(read_only=True, dynamic_typing=True)
    if hint is float and isinstance(default, (int, float)) and not isinstance(default, bool):
        lower, upper, open_lower = accepted_range(cls, name, float(default))
        if (lower, upper) != (-math.inf, math.inf):
            d.floating_point_range = [FloatingPointRange(from_value=lower, to_value=upper, step=0.0)]
            text += f", {'>' if open_lower else '>='} {lower:g}" + (f" and <= {upper:g}" if upper < math.inf else "")
    d.description = text + " (read-only: restart the node to change it)"
    if typing.get_origin(hint) is tuple:
        kind = typing.get_args(hint)[0]
        d.type = ParameterType.PARAMETER_STRING_ARRAY if kind is str else ParameterType.PARAMETER_DOUBLE_ARRAY
    return d


def declare_config(node: Node, cls: type[T]) -> T:
    """Declare every field of configuration ``cls`` as a read-only ROS parameter (the dataclass
    defaults, the paper's values) and build ``cls`` from the values the node was given, exactly as
    the batch runner builds it from the parameter files (:func:`from_parameters`)."""
    values: dict[str, Any] = {}
    for name, hint, default in parameter_fields(cls):
        value = list(default) if isinstance(default, tuple) else default
        try:
            values[name] = node.declare_parameter(name, value, _descriptor(name, hint, default, cls)).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise StartupError(f"parameter {name}: {exc}") from exc
    try:
        return from_parameters(cls, values, source=f"node {node.get_name()} parameters")
    except ParameterFileError as exc:
        raise StartupError(str(exc)) from exc


def restart_count() -> int:
    """How many times the launch script has restarted this process (``EXCAVATOR_RESTART_COUNT``)."""
    value = os.environ.get("EXCAVATOR_RESTART_COUNT", "0")
    return int(value) if value.isdigit() else 0


def now_ns(node: Node) -> int:
    return int(node.get_clock().now().nanoseconds)


def log_sink(node: Node) -> Log:
    """A stepper's log sink writing to the node's ROS logger."""
    logger = node.get_logger()

    def log(level: int, text: str) -> None:
        if level >= logging.ERROR:
            logger.error(text)
        elif level >= logging.WARNING:
            logger.warning(text)
        elif level >= logging.INFO:
            logger.info(text)
        else:
            logger.debug(text)
    return log


def publisher_names(node: Node, subscription: Any) -> list[str]:
    """The names of the nodes publishing on ``subscription``'s topic, one per publisher.

    The graph query of ``Node.get_publishers_info_by_topic`` on the subscription's own resolved
    name, without building a ``TopicEndpointInfo`` (and its QoS profile) per publisher, which is
    what the authority check of every message needs: 36 against 135 us with two publishers."""
    with node.handle:
        return [info["node_name"] for info in
                _rclpy.rclpy_get_publishers_info_by_topic(node.handle, subscription.topic_name, False)]


def message_class(type_name: str) -> Any:
    """The rclpy message class of a type name such as ``nav_msgs/msg/Odometry``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _drain(node: Node, executor: Executor) -> None:
    """Handle what is already queued, for nodes that ask for it (``drain_s``, e.g. a recorder)."""
    drain_s = getattr(node, "drain_s", 0.0)
    if not drain_s:
        return
    deadline = time.monotonic() + drain_s
    idle_since = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - idle_since < 0.3:
        before = node.handled_messages  # type: ignore[attr-defined]
        executor.spin_once(timeout_sec=0.05)
        if node.handled_messages != before:  # type: ignore[attr-defined]
            idle_since = time.monotonic()


REALTIME_MODES = ("on", "off")

# SCHED_FIFO priorities (1-99; a higher one preempts a lower one) with EXCAVATOR_REALTIME=on: what
# keeps time first, then the machine's loops, then what forwards and plans, then playback and
# recording; every ordinary process (a build, a browser, a test runner) comes after all of them.
PRIORITY_RELEASE = 50        # the emulator's release thread: a packet leaves when it is due
PRIORITY_PLANT = 45          # the plant's sampling clock, command checks and watchdogs
PRIORITY_MACHINE_LOOP = 44   # the velocity loop and the arm controller (100 Hz)
PRIORITY_FORWARDING = 40     # the emulator's executor, DDS receive and ns-3 threads
PRIORITY_PLANNING = 40       # the position controller (20 Hz)
PRIORITY_PLAYBACK = 30       # the bag player's publishing thread
PRIORITY_CAMERA = 25         # the camera: video is the lowest class of the link, and of the machine's CPU
PRIORITY_RECORDING = 20      # the recorder: ahead of ordinary load, behind every control thread


def realtime_mode() -> str:
    """``EXCAVATOR_REALTIME``: ``on`` (default: the stack's nodes run their threads real-time, each
    at its priority above) or ``off`` (every thread ordinary); another value is a
    :class:`StartupError`."""
    mode = os.environ.get("EXCAVATOR_REALTIME", "on")
    if mode not in REALTIME_MODES:
        raise StartupError(f"EXCAVATOR_REALTIME must be one of {list(REALTIME_MODES)}, got {mode!r}")
    return mode


def realtime_thread(priority: int) -> str:
    """Run the calling thread (and the threads it starts later, which inherit it) under SCHED_FIFO
    at ``priority``, unless ``EXCAVATOR_REALTIME=off``; without the permission (CAP_SYS_NICE or
    RLIMIT_RTPRIO), stay as it is. Returns the scheduling it runs under, in words."""
    return _run_fifo(priority, lambda: [0])


def realtime_process(priority: int) -> str:
    """Put every ordinary thread of this process (the interpreter's, the executor's, DDS's) and of
    the processes it has started (the emulator's ns-3 engine), and those they start later, under
    SCHED_FIFO at ``priority``, as :func:`realtime_thread` does for one; threads already real-time
    (the emulator's release thread) keep their priority. Linux only (``/proc``); returns the
    scheduling, in words."""
    return _run_fifo(priority, lambda: [tid for pid in ("self", *_children()) for tid in _threads(pid)
                                        if os.sched_getscheduler(tid) == os.SCHED_OTHER])


def _threads(pid: str) -> list[int]:
    try:
        return [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]
    except OSError:             # the process has just ended
        return []


def _children() -> list[str]:
    """The processes this one has started and that still run (their ids)."""
    found: list[str] = []
    for tid in _threads("self"):
        try:
            with open(f"/proc/self/task/{tid}/children") as children:
                found += children.read().split()
        except OSError:
            pass
    return found


def _run_fifo(priority: int, threads: Callable[[], list[int]]) -> str:
    """SCHED_FIFO at ``priority`` for the ``threads`` (ids; 0 is the caller) where permitted."""
    if realtime_mode() == "off":
        return "SCHED_OTHER (EXCAVATOR_REALTIME=off)"
    try:
        for tid in threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:       # the thread has just ended
                pass
    except (OSError, AttributeError):        # not permitted, or not Linux
        return "SCHED_OTHER (SCHED_FIFO not permitted)"
    return f"SCHED_FIFO {priority}"


def exit_process(code: int) -> NoReturn:
    """End a node's process once it has shut down (its bag closed, its last messages acknowledged):
    flush the standard streams and leave without the interpreter's teardown of every module and
    the middleware's static destructors, which took 0.2-0.8 s a process and, over the stack's
    ordered stop (controllers, plant, emulator, recorder, one after the other), about 2 s."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


@contextlib.contextmanager
def _profiled(name: str) -> Iterator[None]:
    """With ``EXCAVATOR_PROFILE_DIR``, a cProfile of the node's spinning thread (its callbacks and
    the executor's Python) written to ``DIR/NAME.prof`` when it stops (``python -m pstats``)."""
    folder = os.environ.get("EXCAVATOR_PROFILE_DIR")
    if not folder:
        yield
        return
    profile = cProfile.Profile()
    profile.enable()
    try:
        yield
    finally:
        profile.disable()
        os.makedirs(folder, exist_ok=True)
        profile.dump_stats(os.path.join(folder, f"{name}.prof"))


SPIN_SLICE_S = 0.1
"""How long a node's executor runs before its loop checks for a stop signal [s] (a signal stops a
node within this)."""


def spin_node(factory: Callable[[], Node], args: list[str] | None = None, priority: int | None = None) -> int:
    """Start-up and shutdown for every node; returns the exit code (2: refused configuration).

    SIGINT and SIGTERM end the spin loop while the ROS context is still valid, so that a node's
    ``close()`` can still publish (final statistics) and flush (a bag) before shutdown. With
    ``priority``, once the node is built (its compiled cores warmed up at ordinary priority, so
    that a start-up never takes a core from a running stack), every thread of its process runs
    under SCHED_FIFO at that priority where the process may (:func:`realtime_process`); the node
    logs which.
    """
    try:
        realtime_mode()
    except StartupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:    # e.g. a parameter file that is not valid YAML: the message names it
        print(f"error: cannot start: {exc}", file=sys.stderr)
        return 2
    node: Node | None = None
    # rclpy's C++ event-queue executor: about 100 us of CPU per received message against about 420 us
    # for the SingleThreadedExecutor (bench/executor_cost.py), which decides whether a flood on one
    # topic starves the other processes on a 2-core machine. No callback of the stack takes a
    # MessageInfo (which this executor does not support in this rclpy). It runs the callbacks in
    # its C++ loop for up to SPIN_SLICE_S at a time (a future that never completes) instead of
    # returning to Python after each one: 2-19 % less CPU a message (bench/executor_cost.py).
    executor = EventsExecutor()
    never = Future()
    try:
        node = factory()
        if priority is not None:
            node.get_logger().info(f"scheduling: {realtime_process(priority)}")
        executor.add_node(node)
        with _profiled(node.get_name()):
            while not stop.is_set() and rclpy.ok():
                executor.spin_until_future_complete(never, timeout_sec=SPIN_SLICE_S)
    except (StartupError, LinkQosError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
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
