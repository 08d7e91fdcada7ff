"""The machine's camera: clock-driven frames of the cab's view, from the plant's own samples.

:class:`CameraSide` keeps the latest base pose and joint sample the plant sent (and the mission's
waypoints, which cross the link to the machine), and at each frame instant renders what the cab
sees (:mod:`excavator_camera.view`), the pose carried forward to that instant by its velocity (a
pose sample is up to 50 ms old; the joints up to 10 ms), encodes it as JPEG and emits it with its
CameraInfo, both stamped with the frame instant. There is no frame before the first pose; a
frame that comes due while the last one is still being made is skipped, never queued. Every
second a status says how many frames went out, their size and (where a clock is given: in the
node, not in reproducible batch runs) what they cost to make.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from excavator_camera.render import Renderer, encode_jpeg, make_renderer
from excavator_camera.view import CameraSettings, MachineView
from excavator_common import names, topics
from excavator_common.guards import Authority, Log, Source, no_log
from excavator_common.stats import percentiles
from excavator_common.values import NS, OK, WARN, CameraModel, ImageFrame, JointSample, PathValue, PoseSample, Status, entry
from excavator_plant.arm_model import ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_plant.sampling import SampleClock
from excavator_sides.stepper import Port, Stepper

STATUS_PERIOD_NS = NS
MAX_PREDICTION_S = 0.2        # a pose older than this is drawn where it was, not carried further
MAX_POSITION_M = 1e5          # a pose or waypoint further from the origin is refused as implausible


@dataclass(frozen=True)
class CameraAuthority:
    """Who may send the camera the machine's state (the plant) and the mission (the emulator)."""

    state_publishers: tuple[str, ...] = (names.PLANT,)
    mission_publishers: tuple[str, ...] = (names.NETWORK_EMULATOR,)


@dataclass(frozen=True)
class CameraConfig:
    """The camera node's parameters: the camera, and the model's geometry it draws."""

    camera: CameraSettings = field(default_factory=CameraSettings)
    arm: ArmParams = field(default_factory=ArmParams)
    base: BaseParams = field(default_factory=BaseParams)
    soil: SoilParams = field(default_factory=SoilParams)
    authority: CameraAuthority = field(default_factory=CameraAuthority)


class CameraSide(Stepper):
    """The machine's camera: the cab's view, rendered from the plant's samples and encoded as JPEG at
    ``camera.rate_hz``; ``clock`` [s] times each frame (the node's; a batch run gives none)."""

    node_name = names.CAMERA

    def __init__(self, config: CameraConfig, log: Log = no_log, renderer: Renderer | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        super().__init__(log)
        self.config = config
        self.settings = config.camera
        self.view = MachineView(config.camera, config.arm, config.base, config.soil)
        self.renderer = renderer if renderer is not None else make_renderer(config.camera)
        self.clock = clock
        self._state_authority = Authority.of(config.authority.state_publishers)
        self._mission_authority = Authority.of(config.authority.mission_publishers)
        self._frames: SampleClock | None = None
        self._pose: PoseSample | None = None
        self._joints: JointSample | None = None
        self._waypoints: tuple[tuple[float, float], ...] = ()
        self.frames = 0
        self.skipped = 0
        self._bytes: list[int] = []
        self._times_ms: list[float] = []
        self._next_status_ns = 0
        self.inputs = (Port(topics.machine(topics.ODOM), self.on_pose, authority=True, max_rate_hz=400.0),
                       Port(topics.machine(topics.JOINT_STATES), self.on_joints, authority=True, max_rate_hz=2000.0),
                       Port(topics.machine(topics.MISSION_NAME), self.on_mission, authority=True, max_rate_hz=10.0))
        self.outputs = (topics.machine(topics.CAMERA_IMAGE), topics.machine(topics.CAMERA_INFO), topics.CAMERA_STATUS)
        encode_jpeg(self.renderer.draw(self.view.frame((0.0, 0.0, 0.0), (0.9, -2.1, 0.0), ())), 50)  # fails here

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

    # -- frames ---------------------------------------------------------------------------------------
    def start(self, now_ns: int, first_ns: int | None = None) -> None:
        """Frames from ``first_ns`` on (a real-time node passes its timer's next call, so that it wakes
        at the frame instants), else from the next instant on the frame period's grid."""
        period_ns = round(NS / self.settings.rate_hz)
        first = first_ns if first_ns is not None else (now_ns // period_ns + 1) * period_ns
        self._frames = SampleClock(1.0 / self.settings.rate_hz, first)
        self._next_status_ns = now_ns + STATUS_PERIOD_NS

    def next_tick_ns(self) -> int | None:
        return self._frames.next_ns if self._frames is not None else None

    def tick(self, now_ns: int) -> None:
        """The frame of the latest instant due (earlier ones due with it are skipped) and the status."""
        if self._frames is None or self._frames.next_ns > now_ns:
            return
        t_ns = self._frames.take()
        while self._frames.next_ns <= now_ns:
            self.skipped += 1
            t_ns = self._frames.take()
        if self._pose is None:
            self.skipped += 1
        else:
            self._frame(t_ns)
        if now_ns >= self._next_status_ns:
            self._status(now_ns)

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

    def _frame(self, t_ns: int) -> None:
        started = self.clock() if self.clock is not None else 0.0
        pose, q = self._state_at(t_ns)
        if q:
            self.view.observe(pose, q)
        data = encode_jpeg(self.renderer.draw(self.view.frame(pose, q, self._waypoints)), self.settings.jpeg_quality)
        if self.clock is not None:
            self._times_ms.append((self.clock() - started) * 1e3)
        k = self.view.intrinsics
        self.emit(topics.machine(topics.CAMERA_IMAGE), ImageFrame(t_ns, "jpeg", data))
        self.emit(topics.machine(topics.CAMERA_INFO), CameraModel(t_ns, k.width_px, k.height_px, k.fx, k.fy, k.cx, k.cy))
        self.frames += 1
        self._bytes.append(len(data))

    def _status(self, now_ns: int) -> None:
        s = self.settings
        values: dict[str, object] = {"frames": self.frames, "skipped": self.skipped, "rate_hz": s.rate_hz,
                                     "width_px": s.width_px, "height_px": s.height_px, "quality": s.jpeg_quality,
                                     "renderer": s.renderer, **self.refusals.summary()}
        if self._bytes:
            values["frame_bytes_mean"] = round(sum(self._bytes) / len(self._bytes))
        if self._times_ms:
            values |= {f"frame_ms_{k}": f"{v:.2f}" for k, v in percentiles(self._times_ms, (50, 99)).items()}
        level, text = (OK, "sending frames") if self._bytes else (WARN, "no frames: no pose from the plant yet")
        self.emit(topics.CAMERA_STATUS, Status(now_ns, (entry("camera", level, text, values),)))
        self._bytes, self._times_ms = [], []
        self._next_status_ns = now_ns + STATUS_PERIOD_NS

    def describe(self) -> str:
        s = self.settings
        return (f"{s.width_px} x {s.height_px} px at {s.rate_hz:g} Hz, field of view {s.hfov_rad:g} rad, JPEG quality "
                f"{s.jpeg_quality}, renderer {s.renderer}")
