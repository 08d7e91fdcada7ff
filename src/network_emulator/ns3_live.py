"""The real ns-3 in real time: the live emulator's ``model: ns3`` engine.

ns-3's ``RealtimeSimulatorImpl`` paces the scenario of :mod:`network_emulator.ns3_engine` by the
wall clock in a C++ thread of a child process (ns-3 runs one simulation per process and takes
7-15 s to import, which the emulator should not pay at every reconfiguration). A packet is one
line on the child's stdin; the child injects it into ns-3 at once
(``Simulator::ScheduleWithContext``, at ns-3's real time), and ns-3's C++ callbacks write one line
per delivery, and a probe line every ``probe_period_s``, to its stdout. Each report carries the
simulator's lag (the wall clock minus the simulated time when it was written): a simulator that
cannot keep up runs late rather than stretching delays silently, and :meth:`Ns3RealTime.lag_summary`
says by how much (:meth:`Ns3RealTime.take_lag`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import select
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from network_emulator.ns3_engine import USER_PRIORITY, Ns3Error, Ns3Params, require_ns3, scenario_in_this_process

MAX_DATAGRAM = 65_507
LAG_WARN_S = 0.005
"""Lag above which the simulator is said not to keep up with the wall clock [s]."""


class Ns3RealTime:
    """ns-3 paced by the wall clock in a child process; packets in with :meth:`send`, their fate
    out through :meth:`pump`, which the caller runs in a thread of its own.

    Callbacks: ``on_arrival(t_s)`` with ``t_s`` in the caller's clock (its send time plus the wall
    time the packet took), ``on_lost()`` once a packet has not arrived ``lost_after_s`` (wall) after
    it was sent, or when the engine has stopped. :meth:`send` and :meth:`pump`'s callbacks must be
    serialised by the caller (pass its lock to :meth:`pump`).
    """

    def __init__(self, params: Ns3Params, *, start_timeout_s: float = 120.0, probe_period_s: float = 0.1) -> None:
        require_ns3()
        self.params = params
        self._stderr = tempfile.TemporaryFile(mode="w+")
        spec = json.dumps({"params": dataclasses.asdict(params), "probe_period_s": probe_period_s})
        self._child = subprocess.Popen([sys.executable, "-m", "network_emulator.ns3_live", "--serve", spec],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, bufsize=0)
        assert self._child.stdin is not None and self._child.stdout is not None
        self._in = self._child.stdin.fileno()
        self._out = self._child.stdout.fileno()
        self._buffer = b""
        self._pending: dict[int, tuple[float, float, Callable[[float], None], Callable[[], None]]] = {}
        self._next_id = 0
        self._lags_s: list[float] = []          # since the last take_lag()
        self.lag_max_s = 0.0                     # since the start
        self.stopped: str | None = None
        self.distance_m = float("nan")            # machine to remote side, at the last probe
        self.setup_s = self._wait_ready(start_timeout_s)

    def _wait_ready(self, timeout_s: float) -> float:
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._out], [], [], left)[0]:
                self.close()
                raise Ns3Error(f"the ns-3 real-time engine did not start within {timeout_s:.0f} s")
            data = os.read(self._out, 4096)
            if not data:
                code = self._child.wait()
                said = self.child_said()
                self.close()
                raise Ns3Error(f"the ns-3 real-time engine did not start (exit {code}): {said}")
            self._buffer += data
        line, _, self._buffer = self._buffer.partition(b"\n")
        words = line.split()
        if len(words) != 2 or words[0] != b"ready":
            self.close()
            raise Ns3Error(f"the ns-3 real-time engine said {line[:200]!r} instead of ready")
        return float(words[1])

    def child_said(self) -> str:
        """The last lines the child wrote to its stderr."""
        self._stderr.seek(0)
        lines = [line for line in self._stderr.read().strip().splitlines() if "materialize" not in line]
        return " | ".join(lines[-3:]) or "no output"

    def send(self, t_s: float, up: bool, size_bytes: int, on_arrival: Callable[[float], None],
             on_lost: Callable[[], None], traffic_class: str = "status") -> None:
        """Send one packet now, from the machine (``up``) or the remote side; ``t_s`` is the
        caller's clock, in which the arrival is reported."""
        if self.stopped is not None or size_bytes > MAX_DATAGRAM:
            on_lost()
            return
        packet = self._next_id
        self._next_id = (self._next_id + 1) % 2**32
        self._pending[packet] = (t_s, time.monotonic(), on_arrival, on_lost)
        try:
            os.write(self._in, b"s %d %d %d %d\n" % (up, max(4, size_bytes), packet, USER_PRIORITY[traffic_class]))
        except OSError:
            self._pending.pop(packet)
            on_lost()

    def place_machine(self, t_s: float, x_m: float, y_m: float) -> None:
        """The simulated base is at (``x_m``, ``y_m``) [m] of its odometry now: the machine's node
        moves there at ns-3's real time (``t_s``, the caller's clock, is not needed)."""
        if self.stopped is None:
            with contextlib.suppress(OSError):
                os.write(self._in, b"m %r %r\n" % (x_m, y_m))

    def pump(self, guard: contextlib.AbstractContextManager[Any] | None = None) -> bool:
        """Wait for the engine's next reports and hand them out, holding ``guard``: arrivals, and
        losses of packets older than ``lost_after_s``. False once the engine has stopped (every
        packet still pending is then lost)."""
        try:
            data = os.read(self._out, 65536)
        except OSError:
            data = b""
        now = time.monotonic()
        with guard or contextlib.nullcontext():
            if not data:
                if self.stopped is None:
                    self.stopped = f"the ns-3 engine stopped (exit {self._child.poll()}): {self.child_said()}"
                for _, _, _, on_lost in self._pending.values():
                    on_lost()
                self._pending.clear()
                return False
            *lines, self._buffer = (self._buffer + data).split(b"\n")
            for line in lines:
                words = line.split()
                if not words:
                    continue
                lag = float(words[-1])
                self._lags_s.append(lag)
                self.lag_max_s = max(self.lag_max_s, lag)
                if words[0] == b"l":
                    self.distance_m = float(words[2])
                elif words[0] == b"a":
                    entry = self._pending.pop(int(words[1]), None)
                    if entry is not None:
                        t_s, sent, on_arrival, on_lost = entry
                        if now - sent <= self.params.lost_after_s:
                            on_arrival(t_s + (now - sent))
                        else:
                            on_lost()
            expired = [p for p, entry in self._pending.items() if now - entry[1] > self.params.lost_after_s]
            for packet in expired:
                self._pending.pop(packet)[3]()
        return True

    @property
    def in_flight(self) -> int:
        """Packets sent whose fate is not known yet."""
        return len(self._pending)

    def take_lag(self) -> dict[str, float]:
        """The simulator's lag behind the wall clock in the reports since the last call [ms]: p50,
        p99, max ({} if there were none). Call it holding the lock given to :meth:`pump`."""
        lags, self._lags_s = np.asarray(self._lags_s) * 1e3, []
        if not lags.size:
            return {}
        return {"p50": float(np.percentile(lags, 50)), "p99": float(np.percentile(lags, 99)), "max": float(lags.max())}

    def close(self) -> None:
        """Stop the simulator and its process (what is in flight is lost at the next :meth:`pump`)."""
        if self._child.poll() is None:
            try:
                os.write(self._in, b"q\n")
                self._child.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self._child.kill()
                self._child.wait()
        if self._child.stdin is not None:
            self._child.stdin.close()
        self._stderr.close()


def _serve(params: Ns3Params, probe_period_s: float) -> int:
    """The child: build the scenario, say ``ready``, run it in real time, inject what stdin says."""
    started = time.perf_counter()
    code, scenario = scenario_in_this_process(params, qos=params.access_categories)
    code.LiveBuild(scenario, sys.stdout.fileno(), probe_period_s)
    print(f"ready {time.perf_counter() - started:.3f}", flush=True)
    code.LiveRun()
    send, move = code.LiveSend, code.LiveMoveMachine
    for line in sys.stdin.buffer:
        words = line.split()
        if not words or words[0] == b"q":
            break
        if words[0] == b"m":
            move(float(words[1]), float(words[2]))
        else:
            send(words[1] == b"1", int(words[2]), int(words[3]), int(words[4]))
    code.LiveStop()
    sys.stdout.flush()
    os._exit(0)          # ns-3's static objects are not torn down after a real-time run


def main(argv: list[str] | None = None) -> int:
    """The child process of :class:`Ns3RealTime`."""
    parser = argparse.ArgumentParser(prog="python -m network_emulator.ns3_live", description=main.__doc__)
    parser.add_argument("--serve", required=True, help="JSON: params, probe_period_s")
    options = parser.parse_args(argv)
    spec = json.loads(options.serve)
    try:
        return _serve(Ns3Params(**spec["params"]), float(spec["probe_period_s"]))
    except Ns3Error as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
