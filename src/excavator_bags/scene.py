"""The 3D scene of a run, derived from the recorded streams, for bag viewers (Foxglove, RViz).

ROS 2's TF message package cannot be installed from PyPI, so no node publishes ``/tf``; the bag
writer derives it instead (:class:`Scene`, given to :class:`~excavator_bags.writer.BagWriter`),
in the recorder and in the batch runner alike: ``/robot_description`` (the URDF of
:mod:`excavator_plant.robot_description`) and ``/tf_static`` once, ``/tf`` from every
machine-side pose sample (``odom`` -> ``base_link``), arm joint state and wheel state, and
``/remote/scene_markers`` (mission waypoints, planned path, the reference of the latest
command and the workspace) whenever they change. Each derived message carries the stamp and
the record time of the message it comes from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from excavator_arm_control.trajectory import JointLimits
from excavator_base_control.mission import Workspace
from excavator_common import cdr, codec, topics
from excavator_common.codec import STORE, serialize
from excavator_plant.arm_model import ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_plant.robot_description import (
    ODOM_FRAME,
    Transform,
    arm_transforms,
    base_transform,
    static_transforms,
    urdf,
    wheel_transforms,
)

_T = STORE.types
Record = tuple[str, str, int, bytes]
"""A derived message: (topic, message type, record time [ns], CDR bytes)."""
WAYPOINTS, PLANNED, REFERENCE, WORKSPACE = 0, 1, 2, 3
MARKER_Z_M = 0.01            # markers just above the ground


@dataclass(frozen=True)
class _Style:
    ns: str
    kind: int
    scale: float
    rgba: tuple[float, float, float, float]


STYLES = {WAYPOINTS: _Style("waypoints", 7, 0.08, (0.1, 0.5, 1.0, 1.0)),      # SPHERE_LIST
          PLANNED: _Style("planned_path", 4, 0.02, (0.2, 0.8, 0.2, 1.0)),      # LINE_STRIP
          REFERENCE: _Style("reference", 2, 0.06, (1.0, 0.2, 0.2, 1.0)),       # SPHERE
          WORKSPACE: _Style("workspace", 4, 0.04, (0.6, 0.6, 0.6, 1.0))}       # LINE_STRIP


def tf_message(t_ns: int, transforms: Sequence[Transform]) -> bytes:
    """A ``tf2_msgs/TFMessage`` of ``transforms`` stamped ``t_ns``."""
    return cdr.tf_message([(t_ns, tr.parent, tr.child, tr.translation + tr.rotation) for tr in transforms])


def _marker(t_ns: int, key: int, points: Sequence[tuple[float, float]]) -> cdr.Marker:
    """The marker of shape ``key`` through ``points`` (a sphere at the first point; deleted when
    there are none)."""
    style = STYLES[key]
    x, y = points[0] if style.kind == 2 and points else (0.0, 0.0)
    return (t_ns, ODOM_FRAME, style.ns, key, style.kind, 0 if points else 2, (x, y, MARKER_Z_M, 0.0, 0.0, 0.0, 1.0),
            (style.scale,) * 3, style.rgba, [(px, py, MARKER_Z_M) for px, py in points] if style.kind != 2 else [])


class Scene:
    """Derives the scene's messages from the machine's and the remote side's streams."""

    def __init__(self, arm: ArmParams | None = None, base: BaseParams | None = None, soil: SoilParams | None = None,
                 limits: JointLimits | None = None, workspace: Workspace | None = None) -> None:
        self.arm, self.base, self.soil = arm or ArmParams(), base or BaseParams(), soil or SoilParams()
        lim = limits or JointLimits()
        self.limits = ((lim.boom_min_rad, lim.boom_max_rad), (lim.stick_min_rad, lim.stick_max_rad),
                       (lim.bucket_min_rad, lim.bucket_max_rad))
        self.workspace = workspace or Workspace()
        self._started = False
        # rosbags builds a type's serializer on first use (tens of milliseconds): not at the first
        # sample of a run, which a recorder must write as promptly as the others.
        tf_message(0, static_transforms(self.arm, self.base, self.soil))
        serialize(_T[topics.STRING](data=""), topics.STRING)

    def start(self, t_ns: int) -> list[Record]:
        """The model, the fixed frames and the workspace, once, at the first message of the scene's streams."""
        self._started = True
        w = self.workspace
        corners = [(w.x_min, w.y_min), (w.x_max, w.y_min), (w.x_max, w.y_max), (w.x_min, w.y_max), (w.x_min, w.y_min)]
        return [(topics.ROBOT_DESCRIPTION, topics.STRING, t_ns,
                 serialize(_T[topics.STRING](data=urdf(self.arm, self.base, self.soil, self.limits)), topics.STRING)),
                (topics.TF_STATIC, topics.TF_MESSAGE, t_ns,
                 tf_message(t_ns, static_transforms(self.arm, self.base, self.soil))),
                self._markers(t_ns, t_ns, {WORKSPACE: corners})]

    def _markers(self, t_ns: int, stamp_ns: int, shapes: dict[int, Sequence[tuple[float, float]]]) -> Record:
        return (topics.SCENE_MARKERS, topics.MARKER_ARRAY, t_ns,
                cdr.marker_array([_marker(stamp_ns, key, pts) for key, pts in shapes.items()]))

    def derive(self, topic: str, t_ns: int, data: bytes, value: Any = None) -> list[Record]:
        """The scene's messages that a message on ``topic`` recorded at ``t_ns`` makes (a message
        that does not decode makes none: the bag keeps it as it came). ``value``: the message's
        decoded value, if the caller has it (then ``data`` is not decoded)."""
        if topic not in _SOURCES:              # a bag without the machine's streams gets no scene
            return []
        out = [] if self._started else self.start(t_ns)
        if value is None:
            try:
                value = codec.decode(topic, data)
            except codec.MessageError:
                return out
        if topic == topics.machine(topics.ODOM):
            out.append((topics.TF, topics.TF_MESSAGE, t_ns, tf_message(
                value.stamp_ns, [base_transform(value.x, value.y, value.theta, self.base)])))
        elif topic == topics.machine(topics.JOINT_STATES) and len(value.position) == 3:
            out.append((topics.TF, topics.TF_MESSAGE, t_ns, tf_message(value.stamp_ns,
                                                                       arm_transforms(value.position, self.arm))))
        elif topic == topics.WHEEL_STATES and len(value.position) == 2:
            out.append((topics.TF, topics.TF_MESSAGE, t_ns, tf_message(value.stamp_ns,
                                                                       wheel_transforms(value.position, self.base))))
        elif topic in (topics.MISSION, topics.PLANNED_PATH):
            points = [(x, y) for x, y, _ in value.points]
            out.append(self._markers(t_ns, value.stamp_ns, {WAYPOINTS if topic == topics.MISSION else PLANNED: points}))
        elif topic == topics.BASE_REFERENCE:
            out.append(self._markers(t_ns, value.stamp_ns, {REFERENCE: [(value.x, value.y)]}))
        return out


_SOURCES = frozenset({topics.machine(topics.ODOM), topics.machine(topics.JOINT_STATES), topics.WHEEL_STATES,
                      topics.MISSION, topics.PLANNED_PATH, topics.BASE_REFERENCE})
