"""The batch runner's CDR encoders decode to exactly the messages the nodes build."""

from __future__ import annotations

import array
import dataclasses
import random

import numpy as np

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from excavator_bags.bag import typestore
from excavator_common import cdr
from excavator_common import messages as m


def _same(data: bytes, msg) -> None:
    """``data`` decodes to ``msg`` with rclpy, and with rosbags' strict decoder to the same fields.

    Raw bytes are not compared with rclpy's: rclpy leaves padding uninitialised and, for empty
    sequences, appends slack bytes (which rosbags refuses as a size mismatch).
    """
    assert data[:4] == b"\x00\x01\x00\x00"
    assert deserialize_message(data, type(msg)) == deserialize_message(serialize_message(msg), type(msg))
    assert _plain(typestore().deserialize_cdr(data, m.type_name(msg))) == _plain(msg)


def _plain(obj):
    """A message (rclpy or rosbags) as nested dicts and lists of plain values."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("_") and not f.name.isupper()}
    if hasattr(obj, "get_fields_and_field_types"):
        return {name: _plain(getattr(obj, name)) for name in obj.get_fields_and_field_types()}
    if isinstance(obj, bytes) and len(obj) == 1:
        return obj[0]
    if isinstance(obj, (list, tuple, np.ndarray, array.array)):
        return [_plain(x) for x in obj]
    return obj


@pytest.mark.parametrize("seed", range(20))
def test_encoders_match_rclpy(seed):
    rng = random.Random(seed)
    t = rng.randrange(0, 2 ** 41)
    pose = (rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-3, 3))
    _same(cdr.odometry(t, pose, 0.3, -0.2, m.ODOM_FRAME, m.BASE_FRAME), m.odometry(t, pose, 0.3, -0.2))
    _same(cdr.twist_stamped(t, pose[0], pose[1], m.BASE_FRAME), m.twist_stamped(t, pose[0], pose[1]))
    names = ["j" * rng.randrange(1, 9) for _ in range(rng.randrange(0, 4))]
    vals = [rng.uniform(-1, 1) for _ in names]
    _same(cdr.joint_state(t, names, vals, vals, vals), m.joint_state(t, names, vals, vals, vals))
    _same(cdr.joint_state(t, names, effort=vals), m.joint_state(t, names, effort=vals))
    points = [(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)) for _ in range(rng.randrange(0, 5))]
    _same(cdr.path(t, points, m.ODOM_FRAME), m.path(t, points))
    statuses = [("n" * rng.randrange(0, 6), rng.randrange(0, 3), "msg" * rng.randrange(0, 3),
                 {f"k{i}": "v" * i for i in range(rng.randrange(0, 4))}) for _ in range(rng.randrange(0, 3))]
    _same(cdr.diagnostics(t, statuses), m.diagnostics(t, statuses))


def test_encoders_are_deterministic_where_rclpy_is_not():
    """rclpy leaves alignment padding uninitialised; the encoders zero it."""
    a = cdr.odometry(123456789012, (1.0, 2.0, 0.5), 0.3, -0.2, m.ODOM_FRAME, m.BASE_FRAME)
    assert a == cdr.odometry(123456789012, (1.0, 2.0, 0.5), 0.3, -0.2, m.ODOM_FRAME, m.BASE_FRAME)
    assert a[21:24] == b"\x00\x00\x00"  # padding after the 'odom' frame id
