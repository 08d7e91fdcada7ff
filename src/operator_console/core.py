"""The operator core: what every front end (CLI, terminal drive, web station, batch operator) sends.

One configuration (:class:`ConsoleConfig`, from the same ``/**`` parameters the controllers
apply: the workspace, the joint ranges, the drive and jog limits), one e-stop repeat policy
(:func:`estop_offsets_s`), one way to build a mission and an arm goal, and one mapping from an
input's deflection to a request (:func:`drive_request`, :func:`jog_request`): a held input asks
for ``normal_fraction`` of the configured limits, with turbo for all of them, as
teleop_twist_joy's ``scale_linear`` and ``scale_linear_turbo`` do. The web page gets these
settings in its first frame (:func:`page_settings`), so that it asks for what the CLI would.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from excavator_arm_control.tracking import JogSettings
from excavator_arm_control.trajectory import JointLimits, dig_cycle_key_poses, validate_key_poses
from excavator_base_control.mission import Workspace
from excavator_base_control.teleop import DriveSettings
from excavator_common.params import require_positive
from excavator_common.values import ArmGoal, Drive, PathValue
from excavator_plant.arm_model import ArmParams

KeyPoses = Sequence[tuple[float, Sequence[float]]]


@dataclass(frozen=True)
class OperatorSettings:
    """How the operator's inputs become requests [fraction, s, Hz]."""

    normal_fraction: float = 0.67   # a full deflection without turbo asks for this fraction of the limits
    request_period_s: float = 0.05  # a held input is sent again this often (the deadman holds a request 0.2 s)
    estop_repeat_s: float = 1.0     # an e-stop engage or release is sent again for this long ...
    estop_repeat_hz: float = 10.0   # ... this often, against packet loss
    stale_after_s: float = 0.5      # a view whose newest data is older is shown stale, and driving stops
    contact_full_scale_n: float = 5000.0   # the soil force at which the pad's rumble is at full strength

    def __post_init__(self) -> None:
        require_positive(self, "normal_fraction", "request_period_s", "estop_repeat_s", "estop_repeat_hz",
                         "stale_after_s", "contact_full_scale_n")
        if self.normal_fraction > 1.0:
            raise ValueError(f"normal_fraction must be in (0, 1], got {self.normal_fraction!r}")


@dataclass(frozen=True)
class ConsoleConfig:
    """What the consoles check before sending and ask for: the same ``/**`` parameters the position
    and arm controllers apply (workspace, joint ranges, drive and jog limits, the arm)."""

    workspace: Workspace = field(default_factory=Workspace)
    joint_limits: JointLimits = field(default_factory=JointLimits)
    drive: DriveSettings = field(default_factory=DriveSettings)
    jog: JogSettings = field(default_factory=JogSettings)
    arm: ArmParams = field(default_factory=ArmParams)
    operator: OperatorSettings = field(default_factory=OperatorSettings)


VIEWS = ("pose", "camera", "machine", "arm")
"""What the station shows, each with the machine's stamp of its newest data: the map (base pose),
the camera, the machine's state (its supervision status) and the arm (joint states)."""


class Freshness:
    """The machine's stamp of the newest data of every view, their ages, and whether the station
    is stale: the pose older than ``stale_after_s``, or a camera that has sent frames and stopped.
    Ages are taken on the station's clock against the machine's stamps: on one host exact, across
    hosts as good as their clock synchronisation (chrony, PTP)."""

    def __init__(self, settings: OperatorSettings) -> None:
        self.stale_after_ns = round(settings.stale_after_s * 1e9)
        self.stamps: dict[str, int] = {}

    def seen(self, view: str, stamp_ns: int) -> None:
        """Data of ``view`` stamped ``stamp_ns`` arrived (an older stamp than the newest changes nothing)."""
        if stamp_ns > self.stamps.get(view, -1):
            self.stamps[view] = stamp_ns

    def ages_ms(self, now_ns: int) -> dict[str, float | None]:
        """Each view's age [ms] at ``now_ns`` (None: no data yet)."""
        return {view: (now_ns - self.stamps[view]) / 1e6 if view in self.stamps else None for view in VIEWS}

    def stale(self, now_ns: int) -> str | None:
        """Why the station is stale (driving stops), or None."""
        if "pose" not in self.stamps:
            return "no data from the machine yet"
        for view, what in (("pose", "data"), ("camera", "camera frames")):
            stamp = self.stamps.get(view)
            if stamp is not None and now_ns - stamp > self.stale_after_ns:
                return f"no {what} from the machine for {(now_ns - stamp) / 1e9:.1f} s"
        return None


def contact_strength(settings: OperatorSettings, force_n: float) -> float:
    """The pad's rumble strength (0-1) for the soil's force on the bucket [N]: zero out of contact."""
    if not math.isfinite(force_n) or force_n <= 0.0:
        return 0.0
    return min(1.0, force_n / settings.contact_full_scale_n)


def estop_offsets_s(settings: OperatorSettings) -> list[float]:
    """When to send an e-stop engage or release, in seconds after the operator pressed it."""
    n = max(1, math.ceil(settings.estop_repeat_s * settings.estop_repeat_hz))
    return [k / settings.estop_repeat_hz for k in range(n)]


def mission(stamp_ns: int, waypoints: Sequence[tuple[float, float]]) -> PathValue:
    """A mission (checked waypoints [m]); no waypoints cancels the running one."""
    return PathValue(stamp_ns, tuple((float(x), float(y), 0.0) for x, y in waypoints))


def checked_key_poses(config: ConsoleConfig, key_poses: KeyPoses) -> KeyPoses:
    """``key_poses`` if they make a goal within the joint ranges, else ArmTrajectoryError naming the bad one."""
    validate_key_poses(key_poses, config.joint_limits)
    return key_poses


def dig_key_poses(config: ConsoleConfig) -> KeyPoses:
    """The default dig cycle's key poses for the configured arm, checked against the joint ranges."""
    return checked_key_poses(config, dig_cycle_key_poses(config.arm))


def arm_goal(stamp_ns: int, key_poses: KeyPoses) -> ArmGoal:
    """An arm goal from checked key poses (seconds from the goal's start, q [rad])."""
    return ArmGoal(stamp_ns, tuple((float(t), tuple(float(v) for v in q)) for t, q in key_poses))


def _clamp(value: float) -> float:
    return max(-1.0, min(1.0, value)) if math.isfinite(value) else 0.0


def drive_request(config: ConsoleConfig, stamp_ns: int, forward: float, turn: float, turbo: bool = False) -> Drive:
    """A drive request from deflections in [-1, 1] (forward, turn left): ``normal_fraction`` of the
    limits at full deflection, the limits with ``turbo``."""
    scale = 1.0 if turbo else config.operator.normal_fraction
    return Drive(stamp_ns, _clamp(forward) * scale * config.drive.max_speed_m_s,
                 _clamp(turn) * scale * config.drive.max_turn_rate_rad_s)


def jog_request(config: ConsoleConfig, deflections: Sequence[float], turbo: bool = False) -> tuple[float, float, float]:
    """Boom, stick and bucket rates [rad/s] from deflections in [-1, 1]."""
    scale = (1.0 if turbo else config.operator.normal_fraction) * config.jog.max_rate_rad_s
    boom, stick, bucket = (_clamp(d) * scale for d in deflections)
    return boom, stick, bucket


def page_settings(config: ConsoleConfig) -> dict[str, Any]:
    """The settings the web page asks by (sent in its first frame)."""
    o = config.operator
    return {"max_speed_m_s": config.drive.max_speed_m_s, "max_turn_rate_rad_s": config.drive.max_turn_rate_rad_s,
            "max_jog_rad_s": config.jog.max_rate_rad_s, "normal_fraction": o.normal_fraction,
            "request_period_ms": o.request_period_s * 1e3, "stale_after_ms": o.stale_after_s * 1e3,
            "deadman_ms": config.drive.deadman_s * 1e3, "contact_full_scale_n": o.contact_full_scale_n}
