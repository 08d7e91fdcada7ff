"""Batch runs: the distributed stack's own steppers and links, on one deterministic event clock.

The very objects the ROS nodes adapt (:mod:`excavator_sides`, :mod:`network_emulator.link`) are
wired here by topic, as the nodes are by their subscriptions: a value one stepper emits reaches
every stepper with an input port on that topic, at once for a local hop (about 1 ms in the
distributed stack) or, for a link topic, when the direction's link delivers it (or never). The
plant samples on its clock, the controllers answer on arrival, the actuators apply on arrival;
the operator's mission and arm goal are scripted events. A run carries the flows the live stack
carries for the same configuration: the arm plant samples and the arm controller holds the arm
in a base mission too, and the camera sends its frames (of the size model's bytes by default,
or rendered) to its receiver, which reports back. Every topic the distributed stack records is
written, with the same names, types and bytes, to an optional bag; the same configuration gives
the same bag, bit for bit.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from excavator_arm_control.trajectory import dig_cycle_key_poses
from excavator_bags.writer import BagWriter
from excavator_base_control.position_controller import FINISHED, MissionState, MissionStatus
from excavator_base_control.supervisor import STOPPED_STATES, SupervisorState
from excavator_batch.config import StackConfig, scene_of
from excavator_common import codec, names, topics
from excavator_common.guards import Source
from excavator_common.values import NS, ImageFrame, JointSample, PoseSample, Status, VelocityCommand
from excavator_plant.arm_model import ArmModel
from excavator_sides.arm import ArmController
from excavator_sides.camera import CameraReceiver, CameraSide
from excavator_sides.machine import PlantSide, VelocityLoop
from excavator_sides.remote import PositionControllerSide
from excavator_sides.stepper import Port, Stepper
from network_emulator.config import make_links
from network_emulator.link import Link
from network_emulator.ns3_engine import EngineChannel, Ns3CoSimulation
from network_emulator.relay import Packet, Relay, Route
from network_emulator.statistics import FlowStatistics
from operator_console import core

STOPPED = frozenset(state.value for state in STOPPED_STATES)
COMM_LOST = SupervisorState.COMM_LOST.value
CAMERA_MODES = ("sized", "rendered", "off")
_Wiring = tuple[tuple[tuple[Stepper, Port], ...], tuple[Callable[[int, Any], None], ...], Route | None]


class EventQueue:
    """Events ordered by (time, insertion order): deterministic for equal times.

    An event for the current time (a local hop, a stepper's outputs) goes to a FIFO instead of
    the heap: every heap event for that time was scheduled before the clock reached it, so before
    any FIFO event, and the order is the same (time, insertion) order at less cost.
    """

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, Callable[..., None], tuple[Any, ...]]] = []
        self._now: deque[tuple[int, Callable[..., None], tuple[Any, ...]]] = deque()
        self._now_ns = -1           # the time of the last event taken [ns]
        self._seq = itertools.count()
        self.taken = 0              # events taken so far

    def at(self, t_ns: int, fn: Callable[..., None], *args: Any) -> None:
        if t_ns == self._now_ns:
            self._now.append((t_ns, fn, args))
        else:
            heapq.heappush(self._heap, (t_ns, next(self._seq), fn, args))

    def peek_ns(self) -> int:
        """Time of the next event [ns]."""
        heap = self._heap
        return heap[0][0] if heap and (not self._now or heap[0][0] <= self._now_ns) else self._now_ns

    def pop(self) -> tuple[int, Callable[..., None], tuple[Any, ...]]:
        self.taken += 1
        heap = self._heap
        if heap and (not self._now or heap[0][0] <= self._now_ns):
            t_ns, _, fn, args = heapq.heappop(heap)
            self._now_ns = max(self._now_ns, t_ns)
            return t_ns, fn, args
        return self._now.popleft()

    def __bool__(self) -> bool:
        return bool(self._heap) or bool(self._now)


class Bus:
    """Topic-wired delivery between steppers and, through the network's relay, across the two links,
    with an optional bag."""

    def __init__(self, queue: EventQueue, uplink: Link, downlink: Link, bag: BagWriter | None = None) -> None:
        self.queue = queue
        self.bag = bag
        self.relay = Relay(uplink, downlink, self._released)
        self._crossing = self.relay.routes
        self._service_ns: int | None = None       # the event at which the relay next serves its queues
        self._ports: dict[str, list[tuple[Stepper, Port]]] = {}
        self.probes: dict[str, list[Callable[[int, Any], None]]] = {}
        self.sides_stopped = False      # at the end: the links still deliver what is in flight, nobody answers
        self._ticks: dict[Stepper, int] = {}      # each stepper's scheduled tick [ns]
        self._sources: dict[str, Source] = {}
        self._wiring: dict[str, _Wiring] = {}     # per topic: ports, probes, crossing (built on first use)

    def add(self, stepper: Stepper) -> None:
        for port in stepper.inputs:
            self._ports.setdefault(port.topic, []).append((stepper, port))
        self._wiring.clear()
        self.drain(stepper, 0)

    def probe(self, topic: str, fn: Callable[[int, Any], None]) -> None:
        """Call ``fn(t_ns, value)`` for every value published on ``topic``."""
        self.probes.setdefault(topic, []).append(fn)
        self._wiring.clear()

    def _source(self, sender: str) -> Source:
        source = self._sources.get(sender)
        if source is None:
            source = self._sources[sender] = Source.fixed(sender)
        return source

    def _wire(self, topic: str) -> _Wiring:
        wiring = self._wiring[topic] = (tuple(self._ports.get(topic, ())), tuple(self.probes.get(topic, ())),
                                        self._crossing.get(topic))
        return wiring

    def wanted(self, topic: str) -> bool:
        """Whether anything would take a value on ``topic`` (a port, a probe, a link or the bag)."""
        return self.bag is not None or topic in self._ports or topic in self.probes or topic in self._crossing

    def publish(self, t_ns: int, topic: str, value: Any, sender: str) -> None:
        ports, probes, crossing = self._wiring.get(topic) or self._wire(topic)
        data = None
        if self.bag is not None:
            data = codec.encode(topic, value)
            self.bag.write(topic, codec.CODECS[topic].typename, t_ns, data, value)
        for fn in probes:
            fn(t_ns, value)
        if self.sides_stopped:
            return
        if ports:
            source = self._source(sender)
            for stepper, port in ports:
                self.queue.at(t_ns, self._deliver, stepper, port, value, source)
        if crossing is not None:
            self.relay.admit(t_ns, crossing, Packet(topic, t_ns / NS, data, value), self._source(sender))
            self._schedule_service()

    def _released(self, route: Route, packet: Packet, arrival_s: float) -> None:
        self.queue.at(max(round(packet.received_s * NS), round(arrival_s * NS)), self._arrive, route, packet)

    def _schedule_service(self) -> None:
        """An event at the relay's next service time (once per time)."""
        due = self.relay.next_service_s()
        if due is not None and (self._service_ns is None or round(due * NS) < self._service_ns):
            self._service_ns = round(due * NS)
            self.queue.at(self._service_ns, self._serve, self._service_ns, due)

    def _serve(self, t_ns: int, due_ns: int, due_s: float) -> None:
        if self._service_ns != due_ns:
            return
        self._service_ns = None
        self.relay.serve(due_s)           # the exact time the relay asked for (the event's is rounded to ns)
        self._schedule_service()

    def _arrive(self, t_ns: int, route: Route, packet: Packet) -> None:
        self.relay.delivered(route, (t_ns - round(packet.received_s * NS)) / NS)
        self.publish(t_ns, route.destination, packet.value, names.NETWORK_EMULATOR)

    def _deliver(self, t_ns: int, stepper: Stepper, port: Port, value: Any, source: Source) -> None:
        port.handler(t_ns, value, source)
        self.drain(stepper, t_ns)

    def drain(self, stepper: Stepper, t_ns: int) -> None:
        """Publish what ``stepper`` emitted and keep its tick scheduled."""
        for topic, value in stepper.take_outputs():
            self.publish(t_ns, topic, value, stepper.node_name)
        due = stepper.next_tick_ns()
        if due is not None and self._ticks.get(stepper) != due:
            self._ticks[stepper] = due
            self.queue.at(due, self._tick, stepper, due)

    def _tick(self, t_ns: int, stepper: Stepper, due: int) -> None:
        if self._ticks.get(stepper) != due:
            return
        del self._ticks[stepper]
        stepper.tick(t_ns)
        self.drain(stepper, t_ns)


@dataclass
class ArmRun:
    """The arm's time series over the goal (one row per joint sample at the machine) and its figures."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    torque: np.ndarray
    o3_error_m: np.ndarray
    o4_error_m: np.ndarray
    o3: np.ndarray
    o3_ref: np.ndarray
    stale_periods: int
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass
class BatchResult:
    """Outcome of one batch run."""

    status: MissionStatus | None
    simulated_s: float
    position_errors_m: list[float] = field(default_factory=list)
    flows: dict[str, FlowStatistics] = field(default_factory=dict)
    bag_path: Path | None = None
    path: list[tuple[float, float, float]] = field(default_factory=list)        # machine (t, x, y) [s, m]
    reference: list[tuple[float, float, float]] = field(default_factory=list)   # remote (t, x_ref, y_ref)
    arm: ArmRun | None = None
    arm_state: str = ""
    base_stops: int = 0      # times the machine stopped the base (watchdog, e-stop, refused sender)
    watchdog_stops: int = 0  # ... of them by its watchdog (no fresh command for its timeout)
    base_refused: int = 0    # control packets the machine's velocity loop refused (its last status)
    stale_refused: int = 0   # ... of them for answering too old a sample
    command_ages_s: list[float] = field(default_factory=list)     # each command at the machine: arrival - stamp
    frames_sent: int = 0
    frame_latencies_s: list[float] = field(default_factory=list)  # each frame at the remote side: arrival - stamp
    camera_rung: int | None = None    # the adaptive camera's rung at the end (0: the configured setting)
    class_bytes: dict[str, int] = field(default_factory=dict)     # bytes sent per traffic class, both links
    events: int = 0          # events the run's queue took (deliveries, arrivals, ticks, scripted)

    @property
    def mean_error_m(self) -> float:
        return sum(self.position_errors_m) / len(self.position_errors_m) if self.position_errors_m else math.nan

    @property
    def max_error_m(self) -> float:
        return max(self.position_errors_m, default=math.nan)


def _arm_metrics(r: ArmRun) -> dict[str, Any]:
    tau = r.torque
    return {
        "o3_max_m": float(r.o3_error_m.max()), "o3_mean_m": float(r.o3_error_m.mean()),
        "o4_max_m": float(r.o4_error_m.max()), "o4_mean_m": float(r.o4_error_m.mean()),
        "torque_rms_nm": np.sqrt((tau ** 2).mean(axis=0)).tolist(),
        "torque_peak_nm": np.abs(tau).max(axis=0).tolist(),
        # Chattering: mean change of the applied torque from one control period to the next.
        "chatter_nm": np.abs(np.diff(tau, axis=0)).mean(axis=0).tolist(),
        "stale_periods": r.stale_periods,
    }


class BatchRun:
    """One run of the stack: a base mission, an arm goal, or both; call :meth:`run`.

    ``waypoints``: the operator's mission, sent ``operator_delay_s`` after the plant's first
    sample. ``arm_goal``: key poses (seconds from the goal's start, q), or ``"dig"`` for the default
    dig cycle; the arm controller runs at ``arm_placement`` (and holds the arm without a goal).
    ``camera``: ``sized`` frames of the size model's bytes (the default: campaigns), ``rendered``
    frames drawn and encoded as the node does, or ``off`` (the paper's traffic: no video); there is
    no camera either when its configuration disables it or the uplink does not carry it. The run
    ends ``tail_s`` after every job is finished, or at ``max_duration_s``.
    """

    def __init__(self, config: StackConfig, *, waypoints: Sequence[tuple[float, float]] | None = None,
                 arm_goal: Sequence[tuple[float, Sequence[float]]] | str | None = None,
                 arm_placement: str = "machine", camera: str = "sized", bag_path: Path | None = None,
                 operator_delay_s: float = 0.0, tail_s: float = 1.0, max_duration_s: float = 600.0) -> None:
        if waypoints is None and arm_goal is None:
            raise ValueError("a batch run needs a mission (waypoints), an arm goal, or both")
        if isinstance(arm_goal, str) and arm_goal != "dig":
            raise ValueError(f"arm_goal must be key poses or 'dig', got {arm_goal!r}")
        if camera not in CAMERA_MODES:
            raise ValueError(f"camera must be one of {', '.join(CAMERA_MODES)}, got {camera!r}")
        self.config = config
        self.waypoints = waypoints
        self.arm_goal: Sequence[tuple[float, Sequence[float]]] | None = \
            dig_cycle_key_poses(config.arm.arm) if isinstance(arm_goal, str) else arm_goal
        self.bag_path = bag_path
        self.operator_delay_ns = round(operator_delay_s * NS)
        self.tail_ns = round(tail_s * NS)
        self.max_ns = round(max_duration_s * NS)
        self.plant = PlantSide(config.plant)
        self.arm = ArmController(replace(config.arm, placement=arm_placement))
        self.steppers: list[Stepper] = [self.plant, self.arm]
        self.velocity: VelocityLoop | None = None
        self.position: PositionControllerSide | None = None
        if waypoints is not None:
            self.velocity = VelocityLoop(config.velocity)
            self.position = PositionControllerSide(config.position)
            self.steppers += [self.velocity, self.position]
        self.camera: CameraSide | None = None
        if camera != "off" and config.camera.camera.enabled and topics.CAMERA_IMAGE in config.uplink.topics:
            renderer = config.camera.camera.renderer if camera == "rendered" else "sized"
            if renderer == "sized" and camera == "rendered":
                raise ValueError("camera 'rendered' needs a renderer that draws (raster or vtk), not 'sized'")
            self.camera = CameraSide(replace(config.camera, camera=replace(config.camera.camera, renderer=renderer)))
            self.steppers += [self.camera, CameraReceiver(config.camera_receiver)]
        self.uplink, self.downlink = make_links(config.uplink, config.downlink, simulated_time=True)
        # An ns-3 co-simulation is advanced to each event's time before the event runs.
        self.cosims: list[Ns3CoSimulation] = list(dict.fromkeys(
            c.engine for c in (self.uplink.channel, self.downlink.channel)
            if isinstance(c, EngineChannel) and isinstance(c.engine, Ns3CoSimulation)))
        self.queue = EventQueue()
        self._end_ns: int | None = None
        self._done: set[str] = set()

    # -- probes: what the result holds ------------------------------------------------------------
    def _probes(self, bus: Bus, result: BatchResult) -> None:
        poses: dict[int, tuple[float, float]] = {}

        def pose(t_ns: int, s: PoseSample) -> None:
            poses[s.stamp_ns] = (s.x, s.y)
            result.path.append((s.stamp_ns / NS, s.x, s.y))

        def reference(t_ns: int, r: PoseSample) -> None:
            x, y = poses[r.stamp_ns]
            result.position_errors_m.append(math.hypot(r.x - x, r.y - y))
            result.reference.append((r.stamp_ns / NS, r.x, r.y))

        def mission(t_ns: int, status: Status) -> None:
            state = status.values("mission").get("state")
            if state in {s.value for s in FINISHED} and int(status.values("mission")["mission_id"]) > 0:
                self._finish("base", t_ns)

        previous: list[str | None] = [None]      # the base's state at its last status

        def base_status(t_ns: int, status: Status) -> None:
            values = status.values("base")
            state = values.get("state")
            if state in STOPPED and previous[0] not in STOPPED:
                result.base_stops += 1
                result.watchdog_stops += state == COMM_LOST
            previous[0] = state
            result.base_refused = sum(int(v) for k, v in values.items() if k.startswith("refused_"))
            result.stale_refused = int(values.get("refused_stale", 0))

        def command(t_ns: int, cmd: VelocityCommand) -> None:
            result.command_ages_s.append((t_ns - cmd.stamp_ns) / NS)

        def frame(t_ns: int, image: ImageFrame) -> None:
            result.frame_latencies_s.append((t_ns - image.stamp_ns) / NS)

        bus.probe(topics.machine(topics.ODOM), pose)
        bus.probe(topics.BASE_STATUS, base_status)
        bus.probe(topics.BASE_REFERENCE, reference)
        bus.probe(topics.MISSION_STATUS, mission)
        bus.probe(topics.machine(topics.CMD_VEL), command)
        bus.probe(topics.remote(topics.CAMERA_IMAGE), frame)
        if self.arm_goal is not None:
            def arm_status(t_ns: int, status: Status) -> None:
                values = status.values("arm")
                if values.get("state") in ("done", "refused") and int(values.get("goal_id", 0)) > 0:
                    result.arm_state = values["state"]
                    self._finish("arm", t_ns)
            bus.probe(self.arm.status_topic, arm_status)

    def _finish(self, job: str, t_ns: int) -> None:
        self._done.add(job)
        jobs = {"base"} if self.arm_goal is None else {"arm"} if self.waypoints is None else {"base", "arm"}
        if jobs <= self._done and self._end_ns is None:
            self._end_ns = t_ns + self.tail_ns

    # -- arm time series ------------------------------------------------------------------------------
    def _arm_recorder(self, bus: Bus) -> Callable[[], ArmRun]:
        arm = self.arm
        rows: list[tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []
        applied = [0, 0]   # commands the plant had accepted at the previous sample, stale periods

        def sample(t_ns: int, s: JointSample) -> None:
            if arm.tracking.status.goal_id == 0:
                return
            ref = arm.tracking.reference_at(s.stamp_ns / NS)
            accepted = self.plant.arm_commands
            if rows and accepted == applied[0]:
                applied[1] += 1
            applied[0] = accepted
            if ref is not None:
                rows.append((s.stamp_ns / NS, s.position, ref.q, s.effort))

        bus.probe(topics.machine(topics.JOINT_STATES), sample)

        def collect() -> ArmRun:
            model = ArmModel(self.config.plant.arm)
            q = np.array([r[1] for r in rows])
            q_ref = np.array([r[2] for r in rows])
            points, points_ref = model.points(q.reshape(-1, 3)), model.points(q_ref.reshape(-1, 3))
            o3, o3_ref, o4, o4_ref = points["O3"], points_ref["O3"], points["O4"], points_ref["O4"]
            result = ArmRun(np.array([r[0] for r in rows]), q, q_ref, np.array([r[3] for r in rows]),
                            np.linalg.norm(o3 - o3_ref, axis=1), np.linalg.norm(o4 - o4_ref, axis=1), o3, o3_ref,
                            applied[1])
            result.metrics = _arm_metrics(result)
            return result

        return collect

    # -- run --------------------------------------------------------------------------------------------
    def _operator(self, bus: Bus, first_ns: int) -> None:
        at = first_ns + self.operator_delay_ns
        if self.waypoints is not None:
            self.queue.at(at, bus.publish, topics.MISSION, core.mission(at, self.waypoints), names.OPERATOR_CONSOLE)
        if self.arm_goal is not None:
            self.queue.at(at, bus.publish, topics.remote(topics.ARM_GOAL), core.arm_goal(at, self.arm_goal),
                          names.OPERATOR_CONSOLE)

    def _statistics(self, t_ns: int, bus: Bus) -> None:
        if bus.wanted(topics.NETWORK_STATISTICS):     # percentiles of every flow: not made for nobody
            bus.publish(t_ns, topics.NETWORK_STATISTICS,
                        Status(t_ns, tuple(self.uplink.entries() + self.downlink.entries())), names.NETWORK_EMULATOR)
        self.queue.at(t_ns + round(self.config.statistics_period_s * NS), self._statistics, bus)

    def run(self) -> BatchResult:
        """Run until every job is done (plus ``tail_s``) or ``max_duration_s``."""
        try:
            if self.bag_path is None:
                return self._run(None)
            with BagWriter(self.bag_path, scene=scene_of(self.config)) as bag:
                return self._run(bag)
        finally:
            for cosim in self.cosims:
                cosim.close()

    def _pop(self) -> tuple[int, Callable[..., None], tuple[Any, ...]]:
        """The next event, once every co-simulated network has reached its time (a network that
        delivers a packet before then stops there, and the delivery becomes the next event)."""
        target = self.queue.peek_ns() / NS
        while any(cosim.now_s < target - 1e-9 for cosim in self.cosims):
            for cosim in self.cosims:
                cosim.advance(target)
            target = self.queue.peek_ns() / NS
        return self.queue.pop()

    def _run(self, bag: BagWriter | None) -> BatchResult:
        bus = Bus(self.queue, self.uplink, self.downlink, bag)
        result = BatchResult(None, 0.0, bag_path=self.bag_path)
        self._probes(bus, result)
        collect_arm = self._arm_recorder(bus) if self.arm_goal is not None else None
        first_ns = self.plant.start(0)
        for stepper in self.steppers:
            start = getattr(stepper, "start", None)
            if callable(start) and stepper is not self.plant:
                start(0)
            bus.add(stepper)
        self._operator(bus, first_ns)
        self.queue.at(0, self._statistics, bus)
        t_ns = 0
        pop = self._pop if self.cosims else self.queue.pop
        while self.queue:
            t_ns, fn, args = pop()
            if t_ns > self.max_ns or (self._end_ns is not None and t_ns > self._end_ns):
                self.queue.at(t_ns, fn, *args)
                break
            fn(t_ns, *args)
        # The sides stop first, as the launch scripts stop them before the emulator: what is in
        # flight is still delivered (and recorded), so every packet is either delivered or lost.
        bus.sides_stopped = True
        end_ns = t_ns
        for cosim in self.cosims:        # decide the fate of every packet still in ns-3
            while cosim.in_flight:
                cosim.advance(t_ns / NS + cosim.params.lost_after_s + 1e-3)
        while self.queue:
            t_ns, fn, args = self.queue.pop()
            if fn in (bus._arrive, bus._serve):
                fn(t_ns, *args)
                end_ns = t_ns
        self._statistics(end_ns, bus)
        result.simulated_s = t_ns / NS
        result.events = self.queue.taken
        result.status = self.position.controller.status if self.position is not None else None
        result.flows = {**self.uplink.flows, **self.downlink.flows}
        for link in (self.uplink, self.downlink):
            for flow, stats in link.flows.items():
                cls = link.queue.spec.class_of(flow)
                result.class_bytes[cls] = result.class_bytes.get(cls, 0) + stats.bytes
        if self.camera is not None:
            result.frames_sent = self.camera.frames
            result.camera_rung = self.camera.adapter.index if self.camera.adapter is not None else None
        if collect_arm is not None:
            result.arm = collect_arm()
        return result


def mission_done(result: BatchResult) -> bool:
    """Whether the run's base mission finished as done."""
    return result.status is not None and result.status.state is MissionState.DONE
