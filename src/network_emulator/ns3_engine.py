"""The real ns-3 as a network engine: the paper's scenario (Table 3) simulated packet by packet.

The scenario is C++ (``ns3_scenario.cc``, compiled at run time through the ``ns3`` wheel's cppyy
bindings, since the simulator cannot call back into Python) and builds the scenario of the
packet-level reference runs (``docs/network.md``; their traces are ``tests/data/ns3-traces``),
which it reproduces byte for byte: 802.11b DSSS ad hoc (data at ``data_rate_mbps``, ACKs and
broadcasts at 1 Mbps), ``ConstantRateWifiManager``, log-distance path loss, Nakagami fading with
m0 = m1 = m2 = ``nakagami_m`` (``rayleigh`` is m = 1), random way-point over a
``RandomRectanglePositionAllocator``, DSR with ns-3's defaults, pre-filled ARP caches,
``RngSeedManager`` seed 12345 and run ``seed``. ns-3 runs one simulation per process and takes
7-15 s to import, so every run happens in a child process (:func:`simulate`), and several seeds
run in parallel (:func:`simulate_seeds`).

The engine takes the ``manet`` model's parameters (:class:`Ns3Params`); the MAC and DSR
settings that the fast model exposes (retry limit, contention window, DSR timers, ...) are ns-3's
own defaults here, and a value other than the default is refused rather than ignored.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Protocol

from network_emulator.channels import ChannelConfigError
from network_emulator.manet import ManetParams, Movements
from network_emulator.traces import PacketTrace, TraceRecord, load_trace, write_trace

SCENARIO_SOURCE = Path(__file__).with_name("ns3_scenario.cc")
INSTALL_HINT = "install the ns-3 engine with `.venv/bin/pip install '.[ns3]'` (the `ns3` wheel from PyPI)"
# The fast model's MAC and DSR settings; the engine uses ns-3's own values for them (and moves its
# nodes itself).
NS3_OWN_SETTINGS = ("ack_rate_mbps", "broadcast_rate_mbps", "retry_limit", "cw_min", "cw_max", "broadcast_jitter_s",
                    "nonprop_request_timeout_s", "request_period_s", "max_request_period_s", "request_retries",
                    "maintenance_timeout_s", "maintenance_retries", "mac_queue_max_delay_s", "send_buffer_timeout_s",
                    "mtu_bytes", "hold_until_received", "shorten_routes", "salvage_packets", "gratuitous_reply_holdoff_s",
                    "movements_file")
_simulated_here = False
USER_PRIORITY = {"control": 6, "state": 5, "status": 0, "video": 1}
"""The 802.1D user priority each traffic class's packets carry: voice, video, best effort, background."""
ENQUEUED = ("BE", "BK", "VI", "VO", "DCF")
"""The MAC queues :meth:`Ns3CoSimulation.enqueued` counts, in ns-3's AcIndex order, then the non-QoS one."""


class Ns3Error(ChannelConfigError):
    """The ns-3 engine is missing, refused its parameters or failed to run."""


@dataclasses.dataclass(frozen=True)
class Ns3Run:
    """One engine run: its trace, the time to import ns-3 and compile the scenario, and the time
    the simulation itself took [s, wall clock]; with ``events``, every reference packet's events at
    the nodes' MACs and PHYs as (seq, answer, kind, node, t [s], peer) (kinds ``manet_core.EVENT_*``:
    handed to the MAC, an attempt begins, received by a MAC, dropped by the MAC; answer 1 for the
    control packet answering state packet seq; peer the node an attempt is addressed to), every
    other frame's start as (DSR option type or -1, size [bytes], 4, node, t, peer or -1 for a
    broadcast), and each PHY's decode (kind 5) or drop (6, then a kind 7 with the reason in place
    of peer) of a reference packet's frame: ``ns3_scenario.cc``'s events."""

    trace: PacketTrace
    setup_s: float
    run_s: float
    events: tuple[tuple[int, int, int, int, float, int], ...] = ()


@dataclasses.dataclass(frozen=True)
class Ns3Params(ManetParams):
    """The ``manet`` parameters, for the ns-3 engine; ``seed`` is ns-3's run number (>= 1).
    ``access_categories``: the stack's traffic (co-simulated or live) goes through a QoS MAC
    (802.11e EDCA), each packet in its traffic class's access category (:data:`USER_PRIORITY`);
    false: the paper's DCF, one queue (the reference protocol always runs on that)."""

    seed: int = 1
    access_categories: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        defaults = ManetParams()
        changed = [name for name in NS3_OWN_SETTINGS if getattr(self, name) != getattr(defaults, name)]
        if changed:
            raise Ns3Error(f"the ns3 engine uses ns-3's own MAC and DSR settings; {changed} cannot be set "
                           "(use model: manet to vary them)")
        if self.seed < 1:
            raise Ns3Error(f"ns3 seed is ns-3's run number and must be >= 1, got {self.seed}")
        if 0 < self.payload_bytes < 4:
            raise Ns3Error(f"ns3 payload_bytes must be 0 (each message's own size) or >= 4 (a packet carries its "
                           f"sequence number), got {self.payload_bytes}")


def available() -> bool:
    """Whether the ``ns3`` wheel is installed (without importing it: that takes seconds)."""
    return importlib.util.find_spec("ns") is not None


def require_ns3() -> None:
    if not available():
        raise Ns3Error(f"model ns3 needs ns-3: {INSTALL_HINT}")


def scenario_in_this_process(params: Ns3Params, packets: int = 0, period_s: float = 0.05,
                              start_s: float = 1.0, qos: bool = False) -> Any:
    """Import ns-3, compile the scenario code, and fill in its settings (once per process: a
    second simulation in one process is refused); ``qos``: a QoS MAC. Returns the compiled
    namespace and the settings."""
    global _simulated_here
    if _simulated_here:
        raise Ns3Error("ns-3 runs one simulation per process; use simulate(), Ns3CoSimulation or Ns3RealTime, "
                       "which start a child process")
    _simulated_here = True
    try:
        ns = importlib.import_module("ns").ns        # the wheel's cppyy namespace of all of ns-3
    except ImportError as exc:
        raise Ns3Error(f"model ns3 needs ns-3: {INSTALL_HINT}") from exc
    cppyy = ns.cppyy
    cppyy.cppdef(SCENARIO_SOURCE.read_text())
    code = cppyy.gbl.excavator_ns3
    scenario = code.Scenario()
    for name, value in (("data_rate_mbps", params.data_rate_mbps), ("mobile", params.scenario == "mobile"),
                        ("fixed_distance_m", params.fixed_distance_m), ("nodes", params.nodes),
                        ("area_m", params.area_m), ("speed_min_mps", params.speed_min_mps),
                        ("speed_max_mps", params.speed_max_mps), ("pause_s", params.pause_s),
                        ("tx_power_dbm", params.tx_power_dbm), ("sensitivity_dbm", params.sensitivity_dbm),
                        ("path_loss_exponent", params.path_loss_exponent),
                        ("reference_loss_db", params.reference_loss_db), ("fading", params.fading != "none"),
                        ("nakagami_m", 1.0 if params.fading == "rayleigh" else params.nakagami_m),
                        ("machine_follows_base", params.machine_follows_base),
                        ("payload_bytes", params.payload_bytes or 98), ("run", params.seed), ("packets", packets),
                        ("period_s", period_s), ("start_s", start_s), ("tail_s", params.lost_after_s),
                        ("qos", qos)):
        setattr(scenario, name, value)
    return code, scenario


def _run_in_this_process(params: Ns3Params, packets: int, period_s: float, start_s: float,
                         config_defaults: str = "", events: bool = False) -> Ns3Run:
    """Run the reference protocol once in this process (see :func:`simulate`)."""
    started = time.perf_counter()
    code, scenario = scenario_in_this_process(params, packets, period_s, start_s)
    scenario.config_defaults = config_defaults
    scenario.events = events
    ready = time.perf_counter()
    flat = list(code.Run(scenario))
    finished = time.perf_counter()
    seen = list(code.TakeEvents())
    records = []
    for seq in range(packets):
        sent, received, answered, distance = flat[4 * seq:4 * seq + 4]
        # As in the reference traces, every delivery is kept, however late (the figures count a
        # packet later than 3 s as lost); the run lasts lost_after_s beyond the last send.
        state = received if received >= 0.0 else None
        ctrl = answered if state is not None and answered >= 0.0 else None
        records.append(TraceRecord(seq, sent, state, state, ctrl, distance))
    return Ns3Run(PacketTrace(tuple(records)), ready - started, finished - ready, _events(seen))


def _events(flat: Sequence[float]) -> tuple[tuple[int, int, int, int, float, int], ...]:
    """The scenario's events, six numbers each (:class:`Ns3Run`), as tuples."""
    return tuple((int(flat[k]), int(flat[k + 1]), int(flat[k + 2]), int(flat[k + 3]), float(flat[k + 4]),
                  int(flat[k + 5])) for k in range(0, len(flat), 6))


def simulate(params: Ns3Params, *, packets: int = 2400, period_s: float = 0.05, start_s: float = 1.0,
             timeout_s: float = 900.0, config_defaults: str = "", events: bool = False) -> Ns3Run:
    """Run the reference protocol (a state packet every ``period_s`` from ``start_s``, answered at
    once) through ns-3 in a child process; the trace of every packet (and with ``events`` their
    events, :class:`Ns3Run`; the payload must then be at least 8 bytes). ``config_defaults``
    ("Name=Value;..."): ns-3 attribute defaults beyond the scenario's, for experiments."""
    require_ns3()
    if events and 0 < params.payload_bytes < 8:
        raise Ns3Error(f"the events need a payload of at least 8 bytes (sequence number and mark), "
                       f"got payload_bytes {params.payload_bytes}")
    spec = json.dumps({"params": dataclasses.asdict(params), "packets": packets, "period_s": period_s,
                       "start_s": start_s, "config_defaults": config_defaults, "events": events})
    with tempfile.TemporaryDirectory(prefix="excavator-ns3-") as tmp:
        out = Path(tmp) / "trace.csv"
        timing = _child("simulation", ["--spec", spec, "-o", str(out)], timeout_s)
        flat = json.loads(out.with_suffix(".events.json").read_text()) if events else []
        return Ns3Run(load_trace(out), float(timing["setup_s"]), float(timing["run_s"]), _events(flat))


def _child(what: str, arguments: list[str], timeout_s: float) -> Any:
    """Run this module as a child process with ``arguments``; its last line of output, as JSON."""
    try:
        done = subprocess.run([sys.executable, "-m", "network_emulator.ns3_engine", *arguments],
                              capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        raise Ns3Error(f"the ns-3 {what} did not finish within {timeout_s:.0f} s") from exc
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
        raise Ns3Error(f"the ns-3 {what} failed (exit {done.returncode}): " + " | ".join(tail))
    return json.loads(done.stdout.strip().splitlines()[-1])


def simulate_movements(params: Ns3Params, until_s: float, *, timeout_s: float = 900.0) -> Movements:
    """Every node's course in ns-3's scenario up to ``until_s`` [s], in a child process: per node
    the (t, x, y, vx, vy) at time 0 and at every course change [s, m, m/s]. The movements of
    :func:`simulate` with the same parameters (mobility draws from random streams of its own), for
    the fast model to replay (``ManetNetwork(..., movements=...)``)."""
    require_ns3()
    spec = json.dumps({"params": dataclasses.asdict(params), "until_s": until_s})
    flat = _child("mobility run", ["--movements", spec], timeout_s)
    courses: list[list[tuple[float, float, float, float, float]]] = [[] for _ in range(params.nodes)]
    for k in range(0, len(flat), 6):
        node, t, x, y, vx, vy = flat[k:k + 6]
        courses[int(node)].append((t, x, y, vx, vy))
    return tuple(tuple(course) for course in courses)


def simulate_seeds(params: Ns3Params, seeds: Sequence[int], *, packets: int = 2400,
                   workers: int | None = None, events: bool = False) -> list[Ns3Run]:
    """:func:`simulate` for several seeds, ``workers`` child processes at a time (default: all cores)."""
    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        return list(pool.map(lambda s: simulate(dataclasses.replace(params, seed=s), packets=packets, events=events),
                             seeds))


class Ns3CoSimulation:
    """ns-3 in lockstep with a discrete-event caller (the batch runner), in a child process.

    The caller :meth:`send` s packets of their real size at its own simulated time and
    :meth:`advance` s ns-3 to the time of its next event; every packet's fate comes back through
    the callbacks given with it: ``on_arrival(t_s)`` when ns-3 delivers it, ``on_lost()`` when it
    has not arrived ``lost_after_s`` after it was sent. Deterministic for a seed. Packets larger
    than a UDP datagram (65 507 bytes) are lost, as they would be on the real network.
    """

    MAX_DATAGRAM = 65_507

    def __init__(self, params: Ns3Params) -> None:
        require_ns3()
        self.params = params
        self._child: subprocess.Popen[str] | None = None
        self._stderr = tempfile.TemporaryFile(mode="w+")    # a file, never a pipe that could fill and block the child
        self._now_s = 0.0
        self._next_id = 0
        self._pending: dict[int, tuple[float, Callable[[float], None], Callable[[], None]]] = {}
        self._sends: list[str] = []
        self.setup_s = 0.0

    def _start(self) -> subprocess.Popen[str]:
        spec = json.dumps({"params": dataclasses.asdict(self.params)})
        child = subprocess.Popen([sys.executable, "-m", "network_emulator.ns3_engine", "--serve", spec],
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, text=True,
                                 bufsize=1)
        assert child.stdout is not None
        line = child.stdout.readline().split()
        if not line or line[0] != "ready":
            child.kill()
            child.wait()
            raise Ns3Error(f"the ns-3 co-simulation did not start: {self._child_said()}")
        self.setup_s = float(line[1])
        return child

    def _child_said(self) -> str:
        """The last lines the child wrote to its stderr."""
        self._stderr.seek(0)
        return " | ".join(self._stderr.read().strip().splitlines()[-3:]) or "no output"

    @property
    def now_s(self) -> float:
        """The time ns-3 has reached [s]."""
        return self._now_s

    def send(self, t_s: float, up: bool, size_bytes: int, on_arrival: Callable[[float], None],
             on_lost: Callable[[], None], traffic_class: str = "status") -> None:
        """Send one packet at ``t_s``, which must be the time the co-simulation has reached (the
        caller advances it to each event's time first), from the machine (``up``) or the remote side."""
        if abs(t_s - self._now_s) > 1e-9:
            raise Ns3Error(f"a packet sent at {t_s:.9f} s while the co-simulation is at {self._now_s:.9f} s")
        if size_bytes > self.MAX_DATAGRAM:
            on_lost()
            return
        packet = self._next_id
        self._next_id += 1
        self._pending[packet] = (t_s, on_arrival, on_lost)
        self._sends.append(f"s {int(up)} {max(4, size_bytes)} {packet} {USER_PRIORITY[traffic_class]}\n")

    def place_machine(self, t_s: float, x_m: float, y_m: float) -> None:
        """The simulated base is at (``x_m``, ``y_m``) [m] of its odometry from ``t_s`` on (the time
        the co-simulation has reached, as for :meth:`send`): the machine's node moves there."""
        if abs(t_s - self._now_s) > 1e-9:
            raise Ns3Error(f"the machine placed at {t_s:.9f} s while the co-simulation is at {self._now_s:.9f} s")
        self._sends.append(f"m {x_m!r} {y_m!r}\n")

    def advance(self, t_s: float) -> None:
        """Run ns-3 towards ``t_s``: it stops there, or at the first delivery before (reported at
        once, so that the caller can answer at that time); see :attr:`now_s`."""
        if t_s <= self._now_s + 1e-9 and not self._sends:
            return
        if self._child is None:
            self._child = self._start()
        child = self._child
        assert child.stdin is not None and child.stdout is not None
        child.stdin.write("".join(self._sends) + f"a {max(t_s, self._now_s)!r}\n")
        self._sends.clear()
        reply = child.stdout.readline().split()
        if not reply or reply[0] != "d":
            raise Ns3Error(f"the ns-3 co-simulation stopped answering at {t_s:.3f} s (exit {child.poll()}): "
                           f"{self._child_said()}")
        reached = float(reply[1])
        if abs(reached - t_s) <= 1e-9:      # ns-3 keeps whole nanoseconds: within one, t_s is reached
            reached = t_s
        self._now_s = max(self._now_s, reached)
        for k in range(2, len(reply), 2):
            packet, arrived = int(reply[k]), float(reply[k + 1])
            entry = self._pending.pop(packet, None)
            if entry is not None:
                sent, on_arrival, on_lost = entry
                if arrived - sent <= self.params.lost_after_s:
                    on_arrival(arrived)
                else:
                    on_lost()
        expired = [p for p, (sent, _, _) in self._pending.items() if self._now_s - sent > self.params.lost_after_s]
        for packet in expired:
            self._pending.pop(packet)[2]()

    @property
    def in_flight(self) -> int:
        """Packets sent whose fate is not known yet."""
        return len(self._pending)

    def enqueued(self) -> dict[str, int]:
        """MPDUs every node's MAC has queued so far, by queue (:data:`ENQUEUED`: the access
        categories with ``access_categories``, else DCF): where ns-3 put the packets."""
        if self._child is None:
            return dict.fromkeys(ENQUEUED, 0)
        assert self._child.stdin is not None and self._child.stdout is not None
        self._child.stdin.write("".join(self._sends) + "c\n")
        self._sends.clear()
        reply = self._child.stdout.readline().split()
        if not reply or reply[0] != "c":
            raise Ns3Error(f"the ns-3 co-simulation did not count its queues: {self._child_said()}")
        return dict(zip(ENQUEUED, map(int, reply[1:]), strict=True))

    def close(self) -> None:
        """Stop the child process (what is in flight stays undecided)."""
        if self._child is not None:
            try:
                assert self._child.stdin is not None
                self._child.stdin.write("q\n")
                self._child.stdin.close()
                self._child.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self._child.kill()
                self._child.wait()
            self._child = None
        self._stderr.close()


class PacketEngine(Protocol):
    """What carries an :class:`EngineChannel`'s packets: ns-3 in simulated time
    (:class:`Ns3CoSimulation`) or paced by the wall clock (:class:`~network_emulator.ns3_live.Ns3RealTime`)."""

    params: Ns3Params

    def send(self, t_s: float, up: bool, size_bytes: int, on_arrival: Callable[[float], None],
             on_lost: Callable[[], None], traffic_class: str = "status") -> None: ...

    def place_machine(self, t_s: float, x_m: float, y_m: float) -> None: ...


class EngineChannel:
    """One direction of a :class:`PacketEngine`: packets go in with :meth:`submit`, their fate
    comes back later through the callbacks (no synchronous :meth:`transmit`)."""

    needs_size = True

    def __init__(self, engine: PacketEngine, up: bool) -> None:
        self.engine = engine
        self.up = up

    def submit(self, send_time_s: float, size_bytes: int, on_arrival: Callable[[float], None],
               on_lost: Callable[[], None], traffic_class: str = "status") -> None:
        """Send a packet of ``size_bytes`` (or ``payload_bytes``, when that is > 0, as the manet
        model) in ``traffic_class``'s access category (with ``access_categories``; else ns-3's one queue)."""
        self.engine.send(send_time_s, self.up, self.engine.params.payload_bytes or size_bytes, on_arrival, on_lost,
                         traffic_class)

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        raise Ns3Error("an ns-3 channel decides a packet's fate when ns-3 delivers it; use submit()")

    def free_after(self, start_s: float) -> float:
        raise Ns3Error("an ns-3 channel queues its packets in ns-3; use submit()")

    @property
    def follows_base(self) -> bool:
        """Whether the machine's node stands where the simulated base is (:meth:`place_machine`)."""
        return self.engine.params.machine_follows_base

    def place_machine(self, t_s: float, x_m: float, y_m: float) -> None:
        """The simulated base is at (``x_m``, ``y_m``) [m] of its odometry from ``t_s`` on."""
        assert self.follows_base, "place_machine needs machine_follows_base"
        self.engine.place_machine(t_s, x_m, y_m)


def _serve(params: Ns3Params) -> int:
    """The child of :class:`Ns3CoSimulation`: commands on stdin, arrivals on stdout."""
    started = time.perf_counter()
    code, scenario = scenario_in_this_process(params, qos=params.access_categories)
    code.CoStart(scenario)
    print(f"ready {time.perf_counter() - started:.3f}", flush=True)
    for line in sys.stdin:
        parts = line.split()
        if not parts or parts[0] == "q":
            break
        if parts[0] == "s":
            code.CoSend(parts[1] == "1", int(parts[2]), int(parts[3]), int(parts[4]))
        elif parts[0] == "c":
            print("c " + " ".join(str(int(n)) for n in code.CoEnqueued()), flush=True)
        elif parts[0] == "m":
            code.MoveMachine(float(parts[1]), float(parts[2]))
        elif parts[0] == "a":
            reached = code.CoAdvance(float(parts[1]))
            arrivals = list(code.CoTake())
            print(f"d {reached!r} " + " ".join(f"{int(arrivals[k])} {arrivals[k + 1]!r}"
                                                for k in range(0, len(arrivals), 2)), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """The child process of :func:`simulate` (one run, its trace written as a reference CSV), of
    :class:`Ns3CoSimulation` (``--serve``) or of :func:`simulate_movements` (``--movements``)."""
    parser = argparse.ArgumentParser(prog="python -m network_emulator.ns3_engine", description=main.__doc__)
    parser.add_argument("--spec", help="JSON: params, packets, period_s, start_s")
    parser.add_argument("--serve", help="JSON: params; co-simulate over stdin/stdout")
    parser.add_argument("--movements", help="JSON: params, until_s; print the node movements as JSON")
    parser.add_argument("-o", "--output", type=Path)
    options = parser.parse_args(argv)
    if not options.serve and not options.movements and (not options.spec or options.output is None):
        parser.error("--spec and -o, --serve or --movements")
    try:
        if options.serve:
            return _serve(Ns3Params(**json.loads(options.serve)["params"]))
        if options.movements:
            wanted = json.loads(options.movements)
            code, scenario = scenario_in_this_process(Ns3Params(**wanted["params"]))
            print(json.dumps(list(code.Movements(scenario, float(wanted["until_s"])))))
            return 0
        spec: dict[str, Any] = json.loads(options.spec)
        run = _run_in_this_process(Ns3Params(**spec["params"]), int(spec["packets"]), float(spec["period_s"]),
                                   float(spec["start_s"]), str(spec.get("config_defaults", "")),
                                   bool(spec.get("events", False)))
    except Ns3Error as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    write_trace(run.trace, options.output)
    if run.events:
        options.output.with_suffix(".events.json").write_text(json.dumps([v for e in run.events for v in e]))
    print(json.dumps({"setup_s": run.setup_s, "run_s": run.run_s}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
