"""The machine's camera: clock-driven frames of the cab's view, from the plant's own samples.

:class:`CameraSide` keeps the latest base pose and joint sample the plant sent (and the mission's
waypoints, which cross the link to the machine), and at each frame instant renders what the cab
sees (:mod:`excavator_camera.view`), the pose carried forward to that instant by its velocity (a
pose sample is up to 50 ms old; the joints up to 10 ms), encodes it as JPEG and emits it with its
CameraInfo, both stamped with the frame instant. There is no frame before the first pose; a
frame that comes due while the last one is still being made is skipped, never queued. Every
second a status says how many frames went out, their size and (where a clock is given: in the
node, not in reproducible batch runs) what they cost to make.

The camera gives way to the link (:mod:`excavator_camera.adapt`): :class:`CameraReceiver`, on the
remote side, reports what came through a few times a second, and the camera steps its quality,
resolution and frame rate to keep the frames' latency under a target. With the renderer ``sized``
the frames are the size model's bytes, not images (campaigns: :mod:`excavator_camera.sizes`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from excavator_camera.adapt import Adapter, AdaptSettings, Level, ReceiverReport, ladder
from excavator_camera.render import Renderer, encode_jpeg, make_renderer
from excavator_camera.sizes import frame_bytes, placeholder
from excavator_camera.view import CameraSettings, MachineView
from excavator_common import names, topics
from excavator_common.guards import Authority, Log, Source, no_log
from excavator_common.params import require_positive
from excavator_common.stats import percentiles
from excavator_common.values import NS, OK, WARN, CameraModel, ImageFrame, JointSample, PathValue, PoseSample, Status, entry
from excavator_plant.arm_model import ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_plant.sampling import SampleClock
from excavator_sides.stepper import Port, Stepper

STATUS_PERIOD_NS = NS
SENT_KEPT = 64                # stamps of the latest frames kept to tell overdue ones from a report
RECEIVER_LINE = "camera_receiver"   # the report's status line
MAX_PREDICTION_S = 0.2        # a pose older than this is drawn where it was, not carried further
MAX_POSITION_M = 1e5          # a pose or waypoint further from the origin is refused as implausible


@dataclass(frozen=True)
class CameraAuthority:
    """Who may send the camera the machine's state (the plant), the mission and the receiver's
    reports (the emulator, from the remote side)."""

    state_publishers: tuple[str, ...] = (names.PLANT,)
    mission_publishers: tuple[str, ...] = (names.NETWORK_EMULATOR,)


@dataclass(frozen=True)
class CameraConfig:
    """The camera node's parameters: the camera, and the model's geometry it draws."""

    camera: CameraSettings = field(default_factory=CameraSettings)
    adaptation: AdaptSettings = field(default_factory=AdaptSettings)
    arm: ArmParams = field(default_factory=ArmParams)
    base: BaseParams = field(default_factory=BaseParams)
    soil: SoilParams = field(default_factory=SoilParams)
    authority: CameraAuthority = field(default_factory=CameraAuthority)


class CameraSide(Stepper):
    """The machine's camera: the cab's view, rendered from the plant's samples and encoded as JPEG on
    a clock at ``camera.rate_hz``, at the rung of its ladder the remote side's reports allow;
    ``clock`` [s] times each frame (the node's; a batch run gives none)."""

    node_name = names.CAMERA

    def __init__(self, config: CameraConfig, log: Log = no_log, renderer: Renderer | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        super().__init__(log)
        self.config = config
        self.settings = config.camera
        self.view = MachineView(config.camera, config.arm, config.base, config.soil)
        self.sized = config.camera.renderer == "sized"
        self._renderers: dict[tuple[int, int], Renderer] = {}
        if renderer is not None:
            self._renderers[(config.camera.width_px, config.camera.height_px)] = renderer
        s = config.camera
        self.adapter = Adapter(ladder(s.width_px, s.height_px, s.jpeg_quality), config.adaptation) \
            if config.adaptation.enabled else None
        self.clock = clock
        self._state_authority = Authority.of(config.authority.state_publishers)
        self._mission_authority = Authority.of(config.authority.mission_publishers)
        self._frames: SampleClock | None = None
        self._instant = 0
        self._pose: PoseSample | None = None
        self._joints: JointSample | None = None
        self._waypoints: tuple[tuple[float, float], ...] = ()
        self._sent: deque[int] = deque(maxlen=SENT_KEPT)
        self.frames = 0
        self.skipped = 0
        self.reports = 0
        self._bytes: list[int] = []
        self._times_ms: list[float] = []
        self._next_status_ns = 0
        self.inputs = (Port(topics.machine(topics.ODOM), self.on_pose, authority=True, max_rate_hz=400.0),
                       Port(topics.machine(topics.JOINT_STATES), self.on_joints, authority=True, max_rate_hz=2000.0),
                       Port(topics.machine(topics.MISSION_NAME), self.on_mission, authority=True, max_rate_hz=10.0),
                       Port(topics.machine(topics.CAMERA_FEEDBACK), self.on_report, authority=True, max_rate_hz=50.0))
        self.outputs = (topics.machine(topics.CAMERA_IMAGE), topics.machine(topics.CAMERA_INFO), topics.CAMERA_STATUS)
        for level in (self.adapter.levels if self.adapter is not None else (self.level,)):
            self._encode(level, (0.0, 0.0, 0.0), (0.9, -2.1, 0.0))   # every rung's renderer: fails here, not at a frame

    @property
    def level(self) -> Level:
        """The rung the camera sends at (the configured setting when it does not adapt)."""
        s = self.settings
        return self.adapter.level if self.adapter is not None else Level(s.width_px, s.height_px, 1, s.jpeg_quality)

    # -- inputs ---------------------------------------------------------------------------------------
    def _refused(self, now_ns: int, authority: Authority, source: Source, what: str) -> bool:
        reason = authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"{what}: {reason}")
        return reason is not None

    def on_pose(self, now_ns: int, sample: PoseSample, source: Source) -> None:
        if self._refused(now_ns, self._state_authority, source, "pose"):
            return
        if not all(math.isfinite(v) for v in (sample.x, sample.y, sample.theta, sample.v, sample.omega)) \
                or max(abs(sample.x), abs(sample.y)) > MAX_POSITION_M:
            self.refusals(now_ns, "malformed", f"pose {sample!r} is not finite or not plausible")
            return
        self._pose = sample

    def on_joints(self, now_ns: int, sample: JointSample, source: Source) -> None:
        if self._refused(now_ns, self._state_authority, source, "joint state"):
            return
        if len(sample.position) != 3 or not all(abs(v) < 1e3 for v in (*sample.position, *sample.velocity)):
            self.refusals(now_ns, "malformed", f"joint state needs three finite positions, got {sample.position!r}")
            return
        self._joints = sample

    def on_mission(self, now_ns: int, mission: PathValue, source: Source) -> None:
        if self._refused(now_ns, self._mission_authority, source, "mission"):
            return
        if not all(abs(x) <= MAX_POSITION_M and abs(y) <= MAX_POSITION_M for x, y, _ in mission.points):
            self.refusals(now_ns, "malformed", "mission with waypoints that are not finite or not plausible")
            return
        self._waypoints = tuple((x, y) for x, y, _ in mission.points)

    def on_report(self, now_ns: int, status: Status, source: Source) -> None:
        """A receiver report from the remote side (through the link): the adaptation's input."""
        if self._refused(now_ns, self._mission_authority, source, "receiver report"):
            return
        try:
            report = read_report(status)
        except ValueError as exc:
            self.refusals(now_ns, "malformed", f"receiver report: {exc}")
            return
        self.reports += 1
        if self.adapter is not None and self.adapter.on_report(now_ns, report, self._sent, self.frames):
            self._changed(now_ns)

    # -- frames ---------------------------------------------------------------------------------------
    def start(self, now_ns: int, first_ns: int | None = None) -> None:
        """Frames from ``first_ns`` on (a real-time node passes its timer's next call, so that it wakes
        at the frame instants), else from the next instant on the frame period's grid."""
        period_ns = round(NS / self.settings.rate_hz)
        first = first_ns if first_ns is not None else (now_ns // period_ns + 1) * period_ns
        self._frames = SampleClock(1.0 / self.settings.rate_hz, first)
        self._next_status_ns = now_ns + STATUS_PERIOD_NS
        if self.adapter is not None:
            self.adapter.start(now_ns)

    def next_tick_ns(self) -> int | None:
        return self._frames.next_ns if self._frames is not None else None

    def tick(self, now_ns: int) -> None:
        """The frame of the latest instant due (earlier ones due with it are skipped), the report
        timeout and the status."""
        if self._frames is None or self._frames.next_ns > now_ns:
            return
        t_ns = self._frames.take()
        self._instant += 1
        while self._frames.next_ns <= now_ns:
            self.skipped += 1
            t_ns = self._frames.take()
            self._instant += 1
        if self.adapter is not None and self.adapter.tick(now_ns):
            self._changed(now_ns)
        if self._pose is None:
            self.skipped += 1
        elif self._instant % self.level.divisor == 0:
            self._frame(t_ns)
        if now_ns >= self._next_status_ns:
            self._status(now_ns)

    def _changed(self, now_ns: int) -> None:
        self.info(f"camera now at {self.level.describe(self.settings.rate_hz)}")

    def _state_at(self, t_ns: int) -> tuple[tuple[float, float, float], tuple[float, ...]]:
        """The base pose and the joint angles at ``t_ns``, carried forward from the latest samples."""
        p = self._pose
        assert p is not None
        dt = min(max((t_ns - p.stamp_ns) / NS, 0.0), MAX_PREDICTION_S)
        heading = p.theta + 0.5 * p.omega * dt
        pose = (p.x + p.v * math.cos(heading) * dt, p.y + p.v * math.sin(heading) * dt, p.theta + p.omega * dt)
        j = self._joints
        if j is None:
            return pose, ()
        dt = min(max((t_ns - j.stamp_ns) / NS, 0.0), MAX_PREDICTION_S)
        velocity = j.velocity if len(j.velocity) == 3 else (0.0, 0.0, 0.0)
        return pose, tuple(q + dq * dt for q, dq in zip(j.position, velocity))

    def _encode(self, level: Level, pose: tuple[float, float, float], q: tuple[float, ...]) -> bytes:
        """One frame at ``level``: drawn and encoded, or (renderer ``sized``) of the size model's bytes."""
        size = (level.width_px, level.height_px)
        if (self.view.settings.width_px, self.view.settings.height_px) != size:
            self.view.resize(*size)
        if self.sized:
            return placeholder(frame_bytes(level.width_px, level.height_px, level.jpeg_quality))
        renderer = self._renderers.get(size)
        if renderer is None:
            renderer = self._renderers[size] = make_renderer(replace(self.settings, width_px=size[0],
                                                                     height_px=size[1]))
        return encode_jpeg(renderer.draw(self.view.frame(pose, q, self._waypoints)), level.jpeg_quality)

    def _frame(self, t_ns: int) -> None:
        started = self.clock() if self.clock is not None else 0.0
        pose, q = self._state_at(t_ns)
        if q:
            self.view.observe(pose, q)
        level = self.level
        data = self._encode(level, pose, q)
        if self.clock is not None:
            self._times_ms.append((self.clock() - started) * 1e3)
        k = self.view.intrinsics
        self.emit(topics.machine(topics.CAMERA_IMAGE), ImageFrame(t_ns, "jpeg", data))
        self.emit(topics.machine(topics.CAMERA_INFO), CameraModel(t_ns, k.width_px, k.height_px, k.fx, k.fy, k.cx, k.cy))
        self.frames += 1
        self._sent.append(t_ns)
        self._bytes.append(len(data))

    def _status(self, now_ns: int) -> None:
        s, level = self.settings, self.level
        values: dict[str, object] = {"frames": self.frames, "skipped": self.skipped,
                                     "rate_hz": s.rate_hz / level.divisor, "width_px": level.width_px,
                                     "height_px": level.height_px, "quality": level.jpeg_quality,
                                     "renderer": s.renderer, "adaptive": self.adapter is not None,
                                     "reports": self.reports, **self.refusals.summary()}
        if self.adapter is not None:
            values |= {"rung": self.adapter.index, "rungs": len(self.adapter.levels),
                       "steps_down": self.adapter.steps_down, "steps_up": self.adapter.steps_up}
        if self._bytes:
            values["frame_bytes_mean"] = round(sum(self._bytes) / len(self._bytes))
        if self._times_ms:
            values |= {f"frame_ms_{k}": f"{v:.2f}" for k, v in percentiles(self._times_ms, (50, 99)).items()}
        severity, text = (OK, "sending frames") if self._bytes else (WARN, "no frames: no pose from the plant yet")
        self.emit(topics.CAMERA_STATUS, Status(now_ns, (entry("camera", severity, text, values),)))
        self._bytes, self._times_ms = [], []
        self._next_status_ns = now_ns + STATUS_PERIOD_NS

    def describe(self) -> str:
        s = self.settings
        adapting = (f", adapting to a frame latency of {self.config.adaptation.latency_target_s:g} s "
                    f"({len(self.adapter.levels)} rungs, starting at the lowest)") if self.adapter is not None else ""
        return (f"{s.width_px} x {s.height_px} px at {s.rate_hz:g} Hz, field of view {s.hfov_rad:g} rad, JPEG quality "
                f"{s.jpeg_quality}, renderer {s.renderer}{adapting}")


# -- the remote side's receiver ---------------------------------------------------------------------


@dataclass(frozen=True)
class ReceiverSettings:
    """How often the receiver reports [s] and over how long a window of frames."""

    report_period_s: float = 0.25
    window_s: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "report_period_s", "window_s")


@dataclass(frozen=True)
class ReceiverAuthority:
    """Who may send the receiver the camera's frames (the emulator, from the machine)."""

    image_publishers: tuple[str, ...] = (names.NETWORK_EMULATOR,)


@dataclass(frozen=True)
class CameraReceiverConfig:
    """The camera receiver's parameters."""

    receiver: ReceiverSettings = field(default_factory=ReceiverSettings)
    authority: ReceiverAuthority = field(default_factory=ReceiverAuthority)


def report_status(report: ReceiverReport) -> Status:
    """A receiver report as the status line that crosses the link."""
    values: dict[str, object] = {"frames": report.frames, "bytes": report.bytes,
                                 "newest_stamp_ns": report.newest_stamp_ns, "total": report.total}
    if report.frames:
        values |= {"latency_p50_ms": f"{report.latency_p50_s * 1e3:.1f}",
                   "latency_p95_ms": f"{report.latency_p95_s * 1e3:.1f}"}
    text = "receiving frames" if report.frames else "no frames in the window"
    return Status(report.stamp_ns, (entry(RECEIVER_LINE, OK if report.frames else WARN, text, values),))


def read_report(status: Status) -> ReceiverReport:
    """The receiver report a status carries; ValueError naming what is wrong."""
    values = status.values(RECEIVER_LINE)
    if not values:
        raise ValueError(f"no {RECEIVER_LINE!r} line")
    try:
        frames, size, newest, total = (int(values[k]) for k in ("frames", "bytes", "newest_stamp_ns", "total"))
        p50, p95 = (float(values[k]) / 1e3 if k in values else math.nan for k in ("latency_p50_ms", "latency_p95_ms"))
    except (KeyError, ValueError) as exc:
        raise ValueError(f"frames, bytes, newest_stamp_ns and total must be integers, latencies numbers: {exc}") \
            from exc
    if min(frames, size, newest, total) < 0 or (frames and not (math.isfinite(p50) and math.isfinite(p95))) \
            or (math.isfinite(p95) and not -1.0 <= p95 <= 3600.0):
        raise ValueError(f"counts must be >= 0 and latencies finite and plausible, got {values}")
    return ReceiverReport(status.stamp_ns, frames, size, p50, p95, newest, total)


class CameraReceiver(Stepper):
    """The remote side's end of the camera: counts the frames that came through the link, their
    bytes and their latency (arrival minus the machine's stamp), and every ``report_period_s``
    reports the last ``window_s`` of them back to the camera."""

    node_name = names.CAMERA_RECEIVER

    def __init__(self, config: CameraReceiverConfig, log: Log = no_log) -> None:
        super().__init__(log)
        self.config = config
        self._authority = Authority.of(config.authority.image_publishers)
        self._window: deque[tuple[int, int, int]] = deque()    # (arrival, stamp, bytes) [ns, ns, bytes]
        self._newest_ns = 0
        self._next_ns: int | None = None
        self.frames = 0
        self.inputs = (Port(topics.remote(topics.CAMERA_IMAGE), self.on_frame, authority=True, max_rate_hz=200.0),)
        self.outputs = (topics.remote(topics.CAMERA_FEEDBACK),)

    def on_frame(self, now_ns: int, frame: ImageFrame, source: Source) -> None:
        reason = self._authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"camera frame: {reason}")
            return
        if frame.stamp_ns <= 0 or frame.stamp_ns > now_ns + NS:
            self.refusals(now_ns, "malformed", f"camera frame stamped {frame.stamp_ns} ns, not before now ({now_ns})")
            return
        self.frames += 1
        self._newest_ns = max(self._newest_ns, frame.stamp_ns)
        self._window.append((now_ns, frame.stamp_ns, len(frame.data)))

    def start(self, now_ns: int) -> None:
        self._next_ns = now_ns + round(self.config.receiver.report_period_s * NS)

    def next_tick_ns(self) -> int | None:
        return self._next_ns

    def tick(self, now_ns: int) -> None:
        if self._next_ns is None or now_ns < self._next_ns:
            return
        s = self.config.receiver
        while self._window and self._window[0][0] <= now_ns - round(s.window_s * NS):
            self._window.popleft()
        latencies = [(arrival - stamp) / NS for arrival, stamp, _ in self._window]
        p = percentiles(latencies, (50, 95)) if latencies else {}
        self.emit(topics.remote(topics.CAMERA_FEEDBACK), report_status(ReceiverReport(
            now_ns, len(latencies), sum(b for _, _, b in self._window), p.get("p50", math.nan), p.get("p95", math.nan),
            self._newest_ns, self.frames)))
        self._next_ns = max(self._next_ns + round(s.report_period_s * NS), now_ns + 1)

    def describe(self) -> str:
        s = self.config.receiver
        return f"reporting the camera's frames every {s.report_period_s:g} s over {s.window_s:g} s"
