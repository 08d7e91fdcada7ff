"""The machine in 3D: the URDF against the model, and the bag's /tf against the arm model."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from excavator_batch.config import load_stack_config
from excavator_batch.runner import BatchRun
from excavator_common import topics
from excavator_plant.arm_model import ArmModel, ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_plant.robot_description import urdf

STORE = get_typestore(Stores.ROS2_JAZZY)       # an independent decoder: rosbags' own, not the stack's codec


def _xyz(element: ET.Element) -> list[float]:
    return [float(v) for v in element.find("origin").get("xyz").split()]  # type: ignore[union-attr]


def test_the_urdf_has_the_models_joints_and_dimensions():
    arm, base, soil = ArmParams(), BaseParams(), SoilParams()
    robot = ET.fromstring(urdf(arm, base, soil))
    links = {link.get("name") for link in robot.findall("link")}
    joints = {joint.get("name"): joint for joint in robot.findall("joint")}
    assert set(topics.ARM_JOINTS) | set(topics.WHEEL_JOINTS) <= set(joints)
    for joint in joints.values():              # a tree: every joint connects two declared links
        assert joint.find("parent").get("link") in links and joint.find("child").get("link") in links  # type: ignore[union-attr]
    assert _xyz(joints["stick_joint"])[0] == arm.boom_length_m
    assert _xyz(joints["bucket_joint"])[0] == arm.stick_length_m
    assert _xyz(joints["bucket_tip_joint"])[0] == arm.bucket_length_m
    assert [_xyz(joints[j])[1] for j in topics.WHEEL_JOINTS] == [-base.track_width_m / 2, base.track_width_m / 2]
    assert {joints[j].get("type") for j in topics.ARM_JOINTS} == {"revolute"}
    assert {joints[j].get("type") for j in topics.WHEEL_JOINTS} == {"continuous"}
    # The boom pivot stands at the soil model's ground line above the ground.
    assert _xyz(joints["arm_mount"])[2] + base.wheel_radius_m == pytest.approx(-soil.ground_y_m)


def _rotation(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _matrix(transform) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _rotation(transform.rotation)
    m[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return m


def test_a_batch_bag_shows_the_machine_in_3d_and_its_transforms_match_the_arm_model(tmp_path):
    config = load_stack_config()
    BatchRun(config, waypoints=[(1.5, 0.0), (2.5, 1.0)], arm_goal="dig", bag_path=tmp_path / "bag",
             max_duration_s=12.0).run()
    tf: dict[int, dict[str, object]] = {}          # stamp -> child frame -> transform
    joints, odom, static, descriptions, marker_sets = [], [], [], [], set()
    with Reader(tmp_path / "bag") as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}  # type: ignore[union-attr]
        for connection, _, data in reader.messages():
            msg = STORE.deserialize_cdr(data, connection.msgtype)
            if connection.topic == topics.TF:
                for t in msg.transforms:
                    stamp = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
                    tf.setdefault(stamp, {})[t.child_frame_id] = (t.header.frame_id, t.transform)
            elif connection.topic == topics.TF_STATIC:
                static.extend(msg.transforms)
            elif connection.topic == topics.SCENE_MARKERS:
                marker_sets |= {(m.ns, m.type) for m in msg.markers if m.action == 0}
            elif connection.topic == topics.ROBOT_DESCRIPTION:
                descriptions.append(msg.data)
            elif connection.topic == topics.machine(topics.JOINT_STATES):
                joints.append(msg)
            elif connection.topic == topics.machine(topics.ODOM):
                odom.append(msg)
    assert len(descriptions) == 1 and ET.fromstring(descriptions[0]).get("name") == "excavator"
    assert qos[topics.ROBOT_DESCRIPTION][0].durability.name == "TRANSIENT_LOCAL"
    assert {t.child_frame_id for t in static} == {"arm_base", "bucket_tip"}
    assert marker_sets == {("workspace", 4), ("waypoints", 7), ("planned_path", 4), ("reference", 2)}
    tip = _matrix(next(t.transform for t in static if t.child_frame_id == "bucket_tip"))
    model = ArmModel(config.plant.arm)
    assert len(joints) > 500
    worst = 0.0
    for msg in joints[::25]:
        frames = tf[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec]
        chain = np.eye(4)
        points = {}
        for child, name in (("boom", None), ("stick", "O2"), ("bucket", "O3")):
            parent, transform = frames[child]  # type: ignore[misc]
            chain = chain @ _matrix(transform)
            if name:
                points[name] = chain[:3, 3]
        points["O4"] = (chain @ tip)[:3, 3]
        expected = model.points(msg.position)
        for name in ("O3", "O4"):           # the arm plane (x, y) is the frames' (x, z)
            worst = max(worst, float(np.hypot(*(points[name][[0, 2]] - expected[name]))), abs(points[name][1]))
    print(f"forward kinematics from /tf against the arm model: worst {worst * 1e3:.6f} mm")
    assert worst < 1e-3
    for msg in odom[::10]:                  # odom -> base_link is the recorded pose
        _, transform = tf[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec]["base_link"]  # type: ignore[misc]
        assert transform.translation.x == pytest.approx(msg.pose.pose.position.x)
        assert transform.translation.y == pytest.approx(msg.pose.pose.position.y)
        assert math.atan2(transform.rotation.z, transform.rotation.w) * 2 == pytest.approx(
            2 * math.atan2(msg.pose.pose.orientation.z, msg.pose.pose.orientation.w), abs=1e-9)
