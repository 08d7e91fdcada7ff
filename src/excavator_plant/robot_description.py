"""The machine as a ROS robot description: a URDF and the transforms of its frames.

Frames (REP 105/103: x forward, y left, z up): ``base_link`` is point A of the base (the wheel
axle's midpoint, the pose on ``odom``), at wheel-axle height; the wheels turn about y at
+/- L/2. The arm stands on the base in its x-z plane: ``arm_base`` is the boom pivot O1, at
``-soil.ground_y_m`` above the ground (the ground line of the soil model), and ``boom``,
``stick`` and ``bucket`` have their origins at O1, O2 and O3 with x along the link, so the
fixed ``bucket_tip`` frame is O4. The arm angles of the model (boom from the horizontal, stick
relative to boom, bucket relative to stick, positive lifting) are rotations about -y. The base
is the paper's small wheeled platform and the arm a full-size excavator arm, as in the paper,
which models them separately; the description keeps both at their own dimensions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from excavator_plant.arm_model import ArmParams, SoilParams
from excavator_plant.base_model import BaseParams

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
ARM_BASE_FRAME = "arm_base"
WHEEL_FRAMES = ("right_wheel", "left_wheel")
ARM_FRAMES = ("boom", "stick", "bucket")
TIP_FRAME = "bucket_tip"
WHEEL_WIDTH_M = 0.02
ARM_LINK_THICKNESS_M = 0.3


@dataclass(frozen=True)
class Transform:
    """The pose of frame ``child`` in frame ``parent``: a translation [m] and a unit quaternion
    (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def about_y(angle_rad: float) -> tuple[float, float, float, float]:
    """The quaternion of a rotation by ``angle_rad`` about +y."""
    return 0.0, math.sin(angle_rad / 2.0), 0.0, math.cos(angle_rad / 2.0)


def about_z(angle_rad: float) -> tuple[float, float, float, float]:
    """The quaternion of a rotation by ``angle_rad`` about +z."""
    return 0.0, 0.0, math.sin(angle_rad / 2.0), math.cos(angle_rad / 2.0)


def arm_mount_height_m(base: BaseParams, soil: SoilParams) -> float:
    """Height of the boom pivot O1 above ``base_link`` [m]."""
    return -soil.ground_y_m - base.wheel_radius_m


def static_transforms(arm: ArmParams, base: BaseParams, soil: SoilParams) -> list[Transform]:
    """The fixed frames: the arm's mount on the base and the bucket tip O4 (for ``/tf_static``)."""
    return [Transform(BASE_FRAME, ARM_BASE_FRAME, (0.0, 0.0, arm_mount_height_m(base, soil)), (0.0, 0.0, 0.0, 1.0)),
            Transform(ARM_FRAMES[2], TIP_FRAME, (arm.bucket_length_m, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))]


def base_transform(x_m: float, y_m: float, theta_rad: float, base: BaseParams) -> Transform:
    """``odom`` -> ``base_link`` from the pose of point A [m, m, rad]."""
    return Transform(ODOM_FRAME, BASE_FRAME, (x_m, y_m, base.wheel_radius_m), about_z(theta_rad))


def arm_transforms(q: Sequence[float], arm: ArmParams) -> list[Transform]:
    """The boom, stick and bucket frames for the arm angles ``q`` [rad] (the model's convention)."""
    offsets = (0.0, arm.boom_length_m, arm.stick_length_m)
    parents = (ARM_BASE_FRAME, *ARM_FRAMES[:2])
    return [Transform(parent, child, (offset, 0.0, 0.0), about_y(-angle))
            for parent, child, offset, angle in zip(parents, ARM_FRAMES, offsets, q)]


def wheel_transforms(angles_rad: Sequence[float], base: BaseParams) -> list[Transform]:
    """The right and left wheel frames for their angles [rad] (positive rolls the base forward)."""
    half = base.track_width_m / 2.0
    return [Transform(BASE_FRAME, frame, (0.0, side * half, 0.0), about_y(angle))
            for frame, side, angle in zip(WHEEL_FRAMES, (-1.0, 1.0), angles_rad)]


def _origin(xyz: Sequence[float], rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{" ".join(f"{v:g}" for v in xyz)}" rpy="{" ".join(f"{v:g}" for v in rpy)}"/>'


def _link(name: str, geometry: str, origin: str, rgba: str) -> str:
    return (f'  <link name={quoteattr(name)}>\n    <visual>\n      {origin}\n      <geometry>{geometry}</geometry>\n'
            f'      <material name={quoteattr(name + "_colour")}><color rgba="{rgba}"/></material>\n'
            f'    </visual>\n  </link>\n')


def _joint(name: str, kind: str, parent: str, child: str, origin: str, axis: str = "",
           limits: tuple[float, float] | None = None) -> str:
    text = (f'  <joint name={quoteattr(name)} type="{kind}">\n    <parent link={quoteattr(parent)}/>\n'
            f'    <child link={quoteattr(child)}/>\n    {origin}\n')
    if axis:
        text += f'    <axis xyz="{axis}"/>\n'
    if limits is not None:
        text += f'    <limit lower="{limits[0]:g}" upper="{limits[1]:g}" effort="1e6" velocity="2"/>\n'
    return text + "  </joint>\n"


def urdf(arm: ArmParams, base: BaseParams, soil: SoilParams,
         arm_limits_rad: Sequence[tuple[float, float]] = ((-math.pi, math.pi),) * 3) -> str:
    """The URDF of the machine, with the joint names of ``joint_states`` and ``wheel_states``.
    ``arm_limits_rad``: (lower, upper) of boom, stick, bucket in the URDF's convention (about -y,
    which is the model's angle)."""
    r, half = base.wheel_radius_m, base.track_width_m / 2.0
    body = f'<box size="{4 * r + base.com_offset_m * 2:g} {base.track_width_m - WHEEL_WIDTH_M:g} {r:g}"/>'
    parts = [_link(BASE_FRAME, body, _origin((base.com_offset_m / 2.0, 0.0, r / 2.0)), "0.9 0.6 0.1 1")]
    for frame, joint, side in zip(WHEEL_FRAMES, ("right_wheel_joint", "left_wheel_joint"), (-1.0, 1.0)):
        wheel = f'<cylinder radius="{r:g}" length="{WHEEL_WIDTH_M:g}"/>'
        parts.append(_link(frame, wheel, _origin((0.0, 0.0, 0.0), (math.pi / 2.0, 0.0, 0.0)), "0.1 0.1 0.1 1"))
        parts.append(_joint(joint, "continuous", BASE_FRAME, frame, _origin((0.0, side * half, 0.0)), "0 1 0"))
    mount = arm_mount_height_m(base, soil)
    post = f'<cylinder radius="{ARM_LINK_THICKNESS_M / 3:g}" length="{mount:g}"/>'
    parts.append(_link(ARM_BASE_FRAME, post, _origin((0.0, 0.0, -mount / 2.0)), "0.4 0.4 0.4 1"))
    parts.append(_joint("arm_mount", "fixed", BASE_FRAME, ARM_BASE_FRAME, _origin((0.0, 0.0, mount))))
    lengths = (arm.boom_length_m, arm.stick_length_m, arm.bucket_length_m)
    parents = (ARM_BASE_FRAME, *ARM_FRAMES[:2])
    offsets = (0.0, arm.boom_length_m, arm.stick_length_m)
    for frame, parent, length, offset, limits in zip(ARM_FRAMES, parents, lengths, offsets, arm_limits_rad):
        box = f'<box size="{length:g} {ARM_LINK_THICKNESS_M:g} {ARM_LINK_THICKNESS_M:g}"/>'
        parts.append(_link(frame, box, _origin((length / 2.0, 0.0, 0.0)), "0.95 0.75 0.1 1"))
        parts.append(_joint(f"{frame}_joint", "revolute", parent, frame, _origin((offset, 0.0, 0.0)), "0 -1 0",
                            limits))
    parts.append(f"  <link name={quoteattr(TIP_FRAME)}/>\n")
    parts.append(_joint("bucket_tip_joint", "fixed", ARM_FRAMES[2], TIP_FRAME, _origin((arm.bucket_length_m, 0.0, 0.0))))
    return '<?xml version="1.0"?>\n<robot name="excavator">\n' + "".join(parts) + "</robot>\n"
