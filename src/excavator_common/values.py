"""The values that travel on the stack's topics, as plain immutable objects.

The steppers (machine side, remote side) take and return these; the ROS nodes turn them into
messages and back with :mod:`excavator_common.codec`, the batch runner passes them directly.
Times are integer nanoseconds on the clock of whoever stamped them; SI units throughout. Every
command carries the stamp of the state sample it answers, so the machine knows its true age.
"""

from __future__ import annotations

from dataclasses import dataclass

NS = 1_000_000_000

Entry = tuple[str, int, str, tuple[tuple[str, str], ...]]
"""One status line: (name, level, message, key-values); levels as diagnostic_msgs (0 OK .. 2 ERROR)."""

OK, WARN, ERROR = 0, 1, 2


def entry(name: str, level: int, message: str, values: dict[str, object]) -> Entry:
    """A status line with its key-values as strings."""
    return name, level, message, tuple((k, str(v)) for k, v in values.items())


@dataclass(frozen=True, slots=True)
class PoseSample:
    """Base pose of point A and body velocity (nav_msgs/Odometry), stamped at the sample instant."""

    stamp_ns: int
    x: float            # [m]
    y: float            # [m]
    theta: float        # [rad]
    v: float            # forward speed [m/s]
    omega: float        # turn rate [rad/s]


@dataclass(frozen=True, slots=True)
class JointSample:
    """Joint positions [rad], velocities [rad/s] and efforts [N m] (sensor_msgs/JointState) in the
    topic's joint order; a field the message leaves empty is ``()``."""

    stamp_ns: int
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class TorqueCommand:
    """Joint torques [N m] (JointState efforts), stamped with the sample they answer."""

    stamp_ns: int
    torque: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """Velocity setpoint u1 [m/s], u2 [rad/s] (geometry_msgs/TwistStamped), stamped with the pose
    sample it answers."""

    stamp_ns: int
    v: float
    omega: float


@dataclass(frozen=True, slots=True)
class Status:
    """A diagnostic_msgs/DiagnosticArray: status lines at one instant."""

    stamp_ns: int
    entries: tuple[Entry, ...]

    def values(self, name: str) -> dict[str, str]:
        """Key-values of the first line called ``name`` ({} if there is none)."""
        for line in self.entries:
            if line[0] == name:
                return dict(line[3])
        return {}


@dataclass(frozen=True, slots=True)
class PathValue:
    """A nav_msgs/Path: (x, y, theta) points [m, m, rad] in the odom frame (missions, planned paths)."""

    stamp_ns: int
    points: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True, slots=True)
class ArmGoal:
    """A trajectory_msgs/JointTrajectory goal: (seconds from the goal's start, joint angles [rad])."""

    stamp_ns: int
    key_poses: tuple[tuple[float, tuple[float, ...]], ...]


@dataclass(frozen=True, slots=True)
class Drive:
    """An operator's live driving request (TwistStamped on /remote/drive): speed [m/s] and turn
    rate [rad/s], stamped by the console that sends it."""

    stamp_ns: int
    v: float
    omega: float


@dataclass(frozen=True, slots=True)
class ArmJog:
    """An operator's arm jog request (JointState velocities on /remote/arm_jog): joint rates
    [rad/s] of boom, stick and bucket, stamped by the console that sends it."""

    stamp_ns: int
    rates: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Wrench:
    """A force [N] and torque [N m] (geometry_msgs/WrenchStamped) in ``base_link``: the soil's
    reaction on the bucket tip, zero while the bucket is out of the soil."""

    stamp_ns: int
    force: tuple[float, float, float]
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ImageFrame:
    """A compressed camera image (sensor_msgs/CompressedImage), stamped at its capture: ``format``
    as image_transport's compressed transport names it (``jpeg``) and the encoded bytes."""

    stamp_ns: int
    format: str
    data: bytes


@dataclass(frozen=True, slots=True)
class CameraModel:
    """A pinhole camera without distortion (sensor_msgs/CameraInfo) [px], stamped as its frame."""

    stamp_ns: int
    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float


def for_diagnostics(node_name: str, status: Status) -> Status:
    """``status`` as a ``/diagnostics`` array: its lines named ``<node>: <line>``, levels kept."""
    return Status(status.stamp_ns, tuple((f"{node_name}: {name}", level, message, values)
                                         for name, level, message, values in status.entries))
