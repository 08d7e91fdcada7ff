"""The web console's protocol: what a browser may ask for, the live state it is shown, and who
has control.

Every WebSocket text message from a browser is one JSON object with an ``op`` (:func:`parse`):
``mission`` (``waypoints`` [[x, y], ...] in metres, checked against the workspace as the CLI
checks a mission file), ``cancel``, ``estop``, ``release`` (with ``"confirm": true``), ``drive``
(``forward`` and ``turn`` deflections in [-1, 1], ``turbo``; sent every 50 ms while held), ``jog``
(``axes``: boom, stick, bucket deflections in [-1, 1], ``turbo``), ``dig`` (the default dig
cycle) and ``take_control``. The server turns deflections into requests by the operator core
(:func:`~operator_console.core.drive_request`), as the CLI does: the page knows no limits.
Anything else (not JSON, unknown ops or fields, numbers that are not finite or out of range,
more than :data:`MAX_MESSAGE_BYTES`) is a :class:`BadRequest`, and the server drops the
connection. A browser can ask for nothing the CLI console could not send.

:class:`LiveState` gathers the decoded ROS values into the frame the page draws (JSON, sent at
:data:`FRAME_RATE_HZ`, with the age of every view); :class:`Control` gives control to one
connection at a time: the first to connect, until another one takes it explicitly.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from excavator_base_control.mission import MissionError, Workspace, validate_waypoints
from excavator_camera.render import jpeg_size
from excavator_common.codec import MAX_IMAGE_PX
from excavator_common.values import ImageFrame, JointSample, PathValue, PoseSample, Status, Wrench
from excavator_plant.arm_model import ArmModel, ArmParams
from operator_console.core import ConsoleConfig, Freshness, OperatorSettings, contact_strength

MAX_MESSAGE_BYTES = 8192
FRAME_RATE_HZ = 15.0
MESSAGES_PER_S = 60.0               # per connection: drive requests at 20 Hz and clicks, with room
TRAIL_POINTS = 600
OPS = {"mission": {"waypoints"}, "cancel": set(), "estop": set(), "release": {"confirm"},
       "drive": {"forward", "turn", "turbo"}, "jog": {"axes", "turbo"}, "dig": set(), "take_control": set()}


class BadRequest(ValueError):
    """A browser message that is not one the console accepts; the text says why."""


@dataclass(frozen=True)
class Request:
    """One checked browser request."""

    op: str
    waypoints: tuple[tuple[float, float], ...] = ()
    forward: float = 0.0
    turn: float = 0.0
    axes: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbo: bool = False

    @property
    def moves(self) -> bool:
        """Whether it asks the base or the arm to move."""
        return self.op == "drive" and (self.forward, self.turn) != (0.0, 0.0) or self.op == "jog" and any(self.axes)


def _number(value: Any, name: str, limit: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadRequest(f"{name} must be a finite number, got {str(value)[:40]!r}")
    if abs(value) > limit:
        raise BadRequest(f"{name} {value:g} is beyond {limit:g}")
    return float(value)


def parse(text: str | bytes, config: ConsoleConfig, max_waypoints: int) -> Request:
    """The request a browser message makes, or :class:`BadRequest`: numbers within twice the
    configured limits (the remote side clamps them to the limits)."""
    if isinstance(text, bytes) or len(text.encode()) > MAX_MESSAGE_BYTES:
        raise BadRequest(f"messages are JSON text of at most {MAX_MESSAGE_BYTES} bytes")
    try:
        message = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadRequest(f"not JSON: {exc.msg}") from exc
    if not isinstance(message, dict) or message.get("op") not in OPS:
        raise BadRequest(f"a message is an object with op one of {sorted(OPS)}")
    op = message["op"]
    extra = set(message) - {"op"} - OPS[op]
    if extra:
        raise BadRequest(f"{op} takes {sorted(OPS[op]) or 'no fields'}, not {sorted(extra)}")
    if op == "mission":
        raw = message.get("waypoints")
        if not isinstance(raw, list) or not all(isinstance(p, list) and len(p) == 2 for p in raw):
            raise BadRequest("waypoints must be a list of [x, y] pairs")
        try:
            waypoints = validate_waypoints([tuple(_number(v, "waypoint", 1e6) for v in p) for p in raw],
                                           config.workspace, source="browser mission", max_waypoints=max_waypoints)
        except MissionError as exc:
            raise BadRequest(str(exc)) from exc
        return Request(op, waypoints=tuple(waypoints))
    turbo = message.get("turbo", False)
    if not isinstance(turbo, bool):
        raise BadRequest("turbo must be true or false")
    if op == "drive":
        return Request(op, forward=_number(message.get("forward"), "forward", 1.0),
                       turn=_number(message.get("turn"), "turn", 1.0), turbo=turbo)
    if op == "jog":
        raw = message.get("axes")
        if not isinstance(raw, list) or len(raw) != 3:
            raise BadRequest("axes must be [boom, stick, bucket] deflections in [-1, 1]")
        a, b, c = (_number(r, "jog axis", 1.0) for r in raw)
        return Request(op, axes=(a, b, c), turbo=turbo)
    if op == "release" and message.get("confirm") is not True:
        raise BadRequest('release needs "confirm": true (the page asks the operator first)')
    return Request(op)


class Control:
    """Which connection has control: the first to connect, until another takes it."""

    def __init__(self) -> None:
        self.holder: int | None = None

    def connected(self, client: int) -> None:
        if self.holder is None:
            self.holder = client

    def disconnected(self, client: int) -> bool:
        """Forget ``client``; whether it had control (its driving must then stop)."""
        had = self.holder == client
        if had:
            self.holder = None
        return had

    def take(self, client: int) -> int | None:
        """``client`` takes control; returns who had it (None if nobody)."""
        previous, self.holder = self.holder, client
        return previous if previous != client else None

    def allows(self, client: int, op: str) -> bool:
        """Whether ``client`` may do ``op``: the holder anything, a watcher only stop the machine or
        take control (as anyone may press an e-stop)."""
        return client == self.holder or op in ("estop", "take_control")


def _status_values(status: Status) -> dict[str, Any]:
    return {name: dict(values) | {"level": level, "message": message} for name, level, message, values in status.entries}


@dataclass
class LiveState:
    """The latest of everything the page shows, from the remote side's topics, with the machine's
    stamp of each view's newest data (:class:`~operator_console.core.Freshness`)."""

    arm: ArmParams = field(default_factory=ArmParams)
    workspace: Workspace = field(default_factory=Workspace)
    operator: OperatorSettings = field(default_factory=OperatorSettings)
    freshness: Freshness = field(default_factory=lambda: Freshness(OperatorSettings()))
    pose: tuple[float, float, float] | None = None
    speed: tuple[float, float] = (0.0, 0.0)
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    reference: tuple[float, float] | None = None
    planned: list[tuple[float, float]] = field(default_factory=list)
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    mission: dict[str, Any] = field(default_factory=dict)
    machine: dict[str, Any] = field(default_factory=dict)
    arm_status: dict[str, Any] = field(default_factory=dict)
    links: dict[str, dict[str, Any]] = field(default_factory=dict)
    joints: tuple[float, ...] = ()
    contact_n: float = 0.0                      # the soil's force on the bucket [N]
    image_refusals: int = 0

    def __post_init__(self) -> None:
        self.freshness = Freshness(self.operator)

    def on_pose(self, sample: PoseSample) -> None:
        self.freshness.seen("pose", sample.stamp_ns)
        self.pose = (sample.x, sample.y, sample.theta)
        self.speed = (sample.v, sample.omega)
        if not self.trail or math.dist(self.trail[-1], (sample.x, sample.y)) >= 0.01:
            self.trail.append((sample.x, sample.y))

    def on_reference(self, sample: PoseSample) -> None:
        self.reference = (sample.x, sample.y)

    def on_path(self, path: PathValue, mission: bool) -> None:
        points = [(x, y) for x, y, _ in path.points]
        if mission:
            self.waypoints = points
        else:
            self.planned = points

    def on_mission_status(self, status: Status) -> None:
        self.mission = _status_values(status).get("mission", {})

    def on_machine_status(self, status: Status) -> None:
        self.freshness.seen("machine", status.stamp_ns)
        self.machine = _status_values(status).get("base", {})

    def on_arm_status(self, status: Status) -> None:
        values = _status_values(status)
        self.arm_status = next(iter(values.values()), {})

    def on_network(self, status: Status) -> None:
        for name, values in _status_values(status).items():
            if name.startswith("link "):
                self.links[name[5:]] = {k: values.get(k) for k in ("message", "sent", "delivered", "dropped",
                                                                   "delay_p50_ms", "delay_p95_ms")}

    def on_joints(self, sample: JointSample) -> None:
        if len(sample.position) == 3 and all(map(math.isfinite, sample.position)):
            self.freshness.seen("arm", sample.stamp_ns)
            self.joints = sample.position

    def on_wrench(self, wrench: Wrench) -> None:
        force = math.hypot(*wrench.force)
        self.contact_n = force if math.isfinite(force) else 0.0

    def on_image(self, image: ImageFrame) -> str | None:
        """A camera frame that came through: None if the browsers get it, else why it is refused
        (not a JPEG, or one of an implausible size)."""
        try:
            width, height = jpeg_size(image.data)
        except ValueError as exc:
            self.image_refusals += 1
            return str(exc)
        if not (0 < width <= MAX_IMAGE_PX and 0 < height <= MAX_IMAGE_PX):
            self.image_refusals += 1
            return f"a {width} x {height} px frame is beyond {MAX_IMAGE_PX} px"
        self.freshness.seen("camera", image.stamp_ns)
        return None

    def frame(self, now_ns: int, control: Mapping[str, Any]) -> str:
        """The JSON frame the page draws."""
        arm = None
        if len(self.joints) == 3:
            points = ArmModel(self.arm).points(self.joints)
            arm = {"q": list(self.joints), "O2": list(points["O2"]), "O3": list(points["O3"]), "O4": list(points["O4"])}
        w = self.workspace
        return json.dumps({
            "t_ns": now_ns, "pose": self.pose, "speed": self.speed, "trail": list(self.trail),
            "reference": self.reference, "planned": self.planned, "waypoints": self.waypoints,
            "workspace": [w.x_min, w.x_max, w.y_min, w.y_max], "mission": self.mission, "machine": self.machine,
            "arm": arm, "arm_status": self.arm_status, "links": self.links, "control": dict(control),
            "ages_ms": self.freshness.ages_ms(now_ns), "stale": self.freshness.stale(now_ns),
            "contact": {"force_n": self.contact_n, "rumble": contact_strength(self.operator, self.contact_n)},
            "image_refusals": self.image_refusals})
