"""The live stack in Foxglove: the bridge serves the topics and the derived 3D scene over the
Foxglove WebSocket protocol, checked with a plain WebSocket client and an independent decoder."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import time

import rclpy
from nav_msgs.msg import Odometry
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from websockets.sync.client import connect

from conftest import REPO
from excavator_common import codec, topics
from excavator_common.values import JointSample, PoseSample
from excavator_ros import qos

STORE = get_typestore(Stores.ROS2_JAZZY)
BIN = REPO / ".venv" / "bin"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_foxglove_receives_the_topics_and_the_machine_in_3d(ros, tmp_path):
    node, env = ros
    port = _free_port()
    log = open(tmp_path / "bridge.log", "wb")
    bridge = subprocess.Popen([str(BIN / "excavator-foxglove"), "--port", str(port)], env=env, stdout=log,
                              stderr=subprocess.STDOUT)
    odom = node.create_publisher(Odometry, topics.machine(topics.ODOM), qos.stream())
    joints = node.create_publisher(JointState, topics.machine(topics.JOINT_STATES), qos.stream())
    try:
        deadline = time.monotonic() + 30
        while "Foxglove server at" not in (tmp_path / "bridge.log").read_text():
            assert time.monotonic() < deadline and bridge.poll() is None, (tmp_path / "bridge.log").read_text()
            time.sleep(0.1)
        while odom.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)

        def publish(k: int) -> None:
            t = node.get_clock().now().nanoseconds
            odom.publish(codec.encode(topics.machine(topics.ODOM), PoseSample(t, 1.0 + 0.01 * k, 2.0, 0.5, 0.1, 0.0)))
            joints.publish(codec.encode(topics.machine(topics.JOINT_STATES),
                                        JointSample(t, (0.3, -1.2, -0.8), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))))

        for k in range(5):                   # the bridge advertises a channel at its first message
            publish(k)
            time.sleep(0.05)
        protocols = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
        with connect(f"ws://127.0.0.1:{port}", subprotocols=protocols, open_timeout=10) as ws:  # type: ignore[arg-type]
            channels: dict[int, str] = {}
            subscribed: dict[int, str] = {}
            received: dict[str, list[bytes]] = {}
            end = time.monotonic() + 10
            k, next_publish = 5, 0.0
            while time.monotonic() < end and not {"/tf", "/robot_description", "/machine/odom"} <= set(received):
                if time.monotonic() >= next_publish:           # the stack's own rate, 20 Hz
                    publish(k)
                    k, next_publish = k + 1, time.monotonic() + 0.05
                try:
                    frame = ws.recv(timeout=0.05)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get("op") == "advertise":
                        for channel in message["channels"]:
                            channels[channel["id"]] = channel["topic"]
                            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
                        wanted = [c for c, t in channels.items() if c not in subscribed.values()
                                  and t in ("/tf", "/robot_description", "/machine/odom", "/tf_static")]
                        subs = [{"id": len(subscribed) + i + 1, "channelId": c} for i, c in enumerate(wanted)]
                        subscribed.update({s["id"]: channels[s["channelId"]] for s in subs})
                        if subs:
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    opcode, sub_id, _stamp = struct.unpack_from("<BIQ", frame)
                    assert opcode == 1
                    received.setdefault(subscribed[sub_id], []).append(frame[13:])
    finally:
        bridge.terminate()
        bridge.wait(timeout=10)
        log.close()
    assert {"/tf", "/robot_description", "/machine/odom"} <= set(received), (set(channels.values()), set(received))
    frames = [STORE.deserialize_cdr(data, "tf2_msgs/msg/TFMessage") for data in received["/tf"]]
    base = [t for f in frames for t in f.transforms if t.child_frame_id == "base_link"]
    arm = {t.child_frame_id for f in frames for t in f.transforms}
    assert base and base[-1].header.frame_id == "odom" and abs(base[-1].transform.translation.y - 2.0) < 1e-12
    assert {"boom", "stick", "bucket"} <= arm
    urdf = STORE.deserialize_cdr(received["/robot_description"][-1], "std_msgs/msg/String").data
    assert "<robot name=\"excavator\">" in urdf and "boom_joint" in urdf


def test_the_layout_shows_topics_the_stack_publishes():
    """Every topic the shipped Foxglove layout names is one the stack publishes, the camera's among them."""
    import json
    import re

    from excavator_common import topics
    layout = json.loads((REPO / "config" / "foxglove" / "excavator.json").read_text())
    named = set(re.findall(r'"(/(?:machine|remote|network)/[^".\[]+)', json.dumps(layout)))
    assert topics.remote(topics.CAMERA_IMAGE) in named and named <= set(topics.KNOWN_TYPES), named - set(topics.KNOWN_TYPES)
    assert layout["configById"]["Image!camera"]["imageMode"]["imageTopic"] == topics.remote(topics.CAMERA_IMAGE)
