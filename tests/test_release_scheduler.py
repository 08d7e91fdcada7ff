"""The emulator's release thread: a packet already due with nothing queued or being published
ahead of it is left to the forwarding thread (no hand-off); anything else waits its turn."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

from excavator_ros.emulator import Outlet, ReleaseScheduler


class Recorder:
    def __init__(self, log: list) -> None:
        self.log = log

    def publish(self, data: bytes) -> None:
        self.log.append(("published", data))

    def delivered(self, flow: str, delay_s: float, late_s: float | None = None) -> None:
        self.log.append(("delivered", flow, delay_s >= 0.0, late_s is not None and late_s >= 0.0))


def flow(log: list) -> Outlet:
    sink = Recorder(log)
    route = SimpleNamespace(link=SimpleNamespace(delivered=sink.delivered), flow="odom", source="/machine/odom",
                            destination="/remote/odom")
    return Outlet(route, publisher=SimpleNamespace(publish=sink.publish))  # type: ignore[arg-type]


def test_a_due_packet_with_nothing_ahead_is_left_to_the_caller_and_counted():
    log: list = []
    scheduler, f = ReleaseScheduler(threading.Lock()), flow(log)
    now = time.monotonic()
    assert scheduler.push(now, f, b"a", now) is False
    scheduler.release_now(now, f, b"a", now)
    assert log == [("published", b"a"), ("delivered", "odom", True, True)]
    assert scheduler.push(now + 60.0, f, b"later", now) is True      # not due: queued
    assert scheduler.push(now, f, b"due", now) is True                # due, but behind a queued one
    assert scheduler.stop() == 2
    assert scheduler.push(now, f, b"after stop", now) is True         # a stopped emulator publishes nothing


def test_a_due_packet_behind_queued_ones_waits_for_the_thread_which_releases_in_due_order():
    log: list = []
    scheduler, f = ReleaseScheduler(threading.Lock()), flow(log)
    scheduler.start()
    now = time.monotonic()
    for k, delay in enumerate((0.03, 0.01, 0.02)):
        assert scheduler.push(now + delay, f, bytes([k]), now)
    time.sleep(0.005)
    assert scheduler.push(time.monotonic(), f, b"due", now) is True   # three are queued ahead of it
    time.sleep(0.1)
    scheduler.stop()
    assert [entry[1] for entry in log if entry[0] == "published"] == [b"due", b"\x01", b"\x02", b"\x00"]


def test_the_thread_serves_the_relays_queues_when_their_turn_comes():
    """The relay's queued packets are carried at their turn: the thread calls serve then, under the
    statistics lock, and wakes again when serve says."""
    log: list = []
    lock = threading.Lock()
    served: list[float] = []

    def serve(now: float) -> float | None:
        assert lock.locked()
        served.append(now)
        return now + 0.02 if len(served) < 3 else None

    scheduler = ReleaseScheduler(lock, serve)
    scheduler.start()
    start = time.monotonic()
    scheduler.serve_at(start + 0.02)
    time.sleep(0.15)
    scheduler.stop()
    assert len(served) == 3 and served[0] >= start + 0.02
    assert all(0.019 < b - a < 0.03 for a, b in zip(served, served[1:])), served
    assert log == []


def test_a_packet_is_released_on_time_while_the_statistics_are_being_read():
    """The statistics lock guards the counters only: a reader holding it (the emulator's statistics,
    about 2 ms a flow of 10 000 deliveries) delays the count of a release, never the release."""
    log: list = []
    lock = threading.Lock()
    scheduler, f = ReleaseScheduler(lock), flow(log)
    scheduler.start()
    now = time.monotonic()
    with lock:
        assert scheduler.push(now + 0.01, f, b"a", now)
        time.sleep(0.3)
        published = list(log)
    scheduler.stop()                                   # returns once the release is counted
    assert published == [("published", b"a")]                          # out on time, not yet counted
    assert log == [("published", b"a"), ("delivered", "odom", True, True)]


def test_stopping_waits_for_the_packet_being_published_to_be_counted():
    log: list = []
    scheduler, f = ReleaseScheduler(threading.Lock()), flow(log)
    publish, inside = f.publisher.publish, threading.Event()
    f.publisher.publish = lambda data: (inside.set(), time.sleep(0.2), publish(data))   # type: ignore[union-attr]
    scheduler.start()
    assert scheduler.push(time.monotonic() + 0.01, f, b"slow", time.monotonic())
    assert inside.wait(5.0)                           # the release thread is inside publish now
    assert log == []
    assert scheduler.stop() == 0
    assert log == [("published", b"slow"), ("delivered", "odom", True, True)]
