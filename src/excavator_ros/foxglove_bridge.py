"""``excavator-foxglove``: the live stack in Foxglove, through the official Foxglove SDK's
WebSocket server (``foxglove-sdk``; open ``ws://127.0.0.1:8765`` in Foxglove, or load
``config/foxglove/excavator.json`` as the layout).

Every topic of the stack that is published (the machine side's and the remote side's copies,
the network statistics) is forwarded as it arrives, in its own CDR encoding with its ros2msg
schema, so Foxglove decodes it as it decodes a bag. No node can publish ``/tf`` (the TF message
package is not installable here), so the bridge derives the 3D scene from the streams as the bag
writer does (:class:`~excavator_bags.scene.Scene`): ``/robot_description``, ``/tf_static``,
``/tf`` and the scene markers. The model, the fixed frames and the markers are sent again every
``LATCH_PERIOD_S``, so that a client that connects later has them.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import foxglove
from rclpy.node import Node

from excavator_bags.scene import Record, Scene
from excavator_batch.config import load_stack_config, scene_of
from excavator_common import names, topics
from excavator_common.cli import description, split_ros_args
from excavator_common.codec import STORE
from excavator_common.params import ParameterFileError
from excavator_ros import qos
from excavator_ros.runtime import StartupError, exit_process, message_class, spin_node

LATCH_PERIOD_S = 2.0
FORWARDED = tuple(sorted(t for t in topics.KNOWN_TYPES if t not in (topics.TF, topics.TF_STATIC)))


class FoxgloveBridgeNode(Node):
    def __init__(self, scene: Scene, host: str = "127.0.0.1", port: int = 8765) -> None:
        super().__init__(names.FOXGLOVE_BRIDGE)
        self.scene = scene
        self.lock = threading.Lock()
        self._channels: dict[str, foxglove.Channel] = {}
        self._latched: dict[str, Record] = {}
        try:
            self.server = foxglove.start_server(name="excavator", host=host, port=port)
        except RuntimeError as exc:          # the SDK's FoxgloveError, e.g. the port is in use
            raise StartupError(f"the Foxglove server cannot listen on {host}:{port}: {exc}; choose another "
                               "address with --host/--port") from exc
        for topic in FORWARDED:
            self.create_subscription(message_class(topics.KNOWN_TYPES[topic]), topic, self._receiver(topic),
                                     qos.for_topic(topic), raw=True)
        self.create_timer(LATCH_PERIOD_S, self._relatch)
        self.get_logger().info(f"Foxglove server at ws://{host}:{self.server.port} ({len(FORWARDED)} topics and the "
                               "3D scene)")

    def _channel(self, topic: str, msgtype: str) -> foxglove.Channel:
        channel = self._channels.get(topic)
        if channel is None:
            text, _ = STORE.generate_msgdef(msgtype, ros_version=2)
            channel = foxglove.Channel(topic, schema=foxglove.Schema(name=msgtype, encoding="ros2msg",
                                                                     data=text.encode()), message_encoding="cdr")
            self._channels[topic] = channel
        return channel

    def _log(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        self._channel(topic, msgtype).log(data, log_time=t_ns)
        if topic in topics.LATCHED_TOPICS:
            self._latched[topic] = (topic, msgtype, t_ns, data)

    def _receiver(self, topic: str) -> Callable[[bytes], None]:
        return lambda data: self._on_message(topic, bytes(data))

    def _on_message(self, topic: str, data: bytes) -> None:
        t_ns = self.get_clock().now().nanoseconds
        with self.lock:
            self._log(topic, topics.KNOWN_TYPES[topic], t_ns, data)
            for derived in self.scene.derive(topic, t_ns, data):
                self._log(*derived)

    def _relatch(self) -> None:
        """The latched messages again, stamped now, for clients that connected since."""
        t_ns = self.get_clock().now().nanoseconds
        with self.lock:
            for topic, msgtype, _, data in list(self._latched.values()):
                self._channel(topic, msgtype).log(data, log_time=t_ns)

    def close(self) -> None:
        self.server.stop()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog="excavator-foxglove", description=description(__doc__))
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=8765, help="port (default 8765, Foxglove's default)")
    parser.add_argument("--params-file", type=Path, action="append", default=[],
                        help="the stack's parameter files, for the model's dimensions (default: the paper's)")
    options = parser.parse_args(own)
    try:
        scene = scene_of(load_stack_config(options.params_file)) if options.params_file else Scene()
    except ParameterFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return exit_process(spin_node(lambda: FoxgloveBridgeNode(scene, options.host, options.port), [argv[0], *ros_args]))


if __name__ == "__main__":
    raise SystemExit(main())
