"""The web console node: the operator station in a browser (``excavator-console web``).

Serves one page (``operator_console/static``: every asset in the package, nothing from a CDN)
and a WebSocket at ``/ws`` from an asyncio thread (the ``websockets`` library: one small,
well-kept dependency for both the page and the socket), over TLS when given a certificate.
Every request passes :class:`~operator_console.access.StationAccess` first (Host, and for the
socket Origin and token): a refused one gets HTTP 403 with the reason, before any upgrade.

The node subscribes to what the remote side sees, sends each browser a frame of it
(:class:`~operator_console.web.LiveState`) at 15 Hz, and turns the checked requests of the
browser that has control into the same messages the CLI console sends: a mission (an empty one
cancels), an e-stop engage or release, the dig cycle, and live driving requests. When the
browser that drives goes away, a zero drive request goes out at once (and the remote side's
deadman would stop the base anyway).
"""

from __future__ import annotations

import asyncio
import itertools
import json
import ssl
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.node import Node
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request as HttpRequest
from websockets.http11 import Response

import operator_console
from excavator_base_control.mission import MAX_WAYPOINTS
from excavator_common import codec, names, topics
from excavator_common.guards import Refusals, TokenBucket
from excavator_common.values import ArmJog, Drive, ImageFrame
from excavator_ros import qos
from excavator_ros.runtime import StartupError, declare_config, log_sink, message_class, now_ns
from operator_console import core
from operator_console.access import StationAccess
from operator_console.web import FRAME_RATE_HZ, MESSAGES_PER_S, BadRequest, Control, LiveState, Request, parse

STATIC = Path(operator_console.__file__).resolve().parent / "static"
PAGES = {"/": ("index.html", "text/html; charset=utf-8"), "/app.js": ("app.js", "text/javascript; charset=utf-8"),
         "/style.css": ("style.css", "text/css; charset=utf-8")}
# Sent with every response: no other site may frame the station (a click on a hidden station page
# would be a click on its e-stop or release), load its scripts or learn its address (the token).
SECURITY_HEADERS = (("Content-Security-Policy", "default-src 'self'; img-src 'self' blob: data:; "
                     "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"),
                    ("X-Frame-Options", "DENY"), ("X-Content-Type-Options", "nosniff"),
                    ("Referrer-Policy", "no-referrer"), ("Cache-Control", "no-store"))


class WebConsoleNode(Node):
    """The station's server; ``tls``: the context that makes it ``https://`` and ``wss://``."""

    def __init__(self, access: StationAccess, tls: ssl.SSLContext | None = None) -> None:
        super().__init__(names.WEB_CONSOLE)
        self.access = access
        self.refusals = Refusals(log_sink(self), "browser request")
        self.config = declare_config(self, core.ConsoleConfig)
        self.lock = threading.Lock()
        self.state = LiveState(arm=self.config.arm, workspace=self.config.workspace, operator=self.config.operator)
        self.control = Control()
        self._driving: int | None = None           # the client whose drive (or jog) request was not zero
        self._jogging: int | None = None
        self._pubs = {topic: self.create_publisher(message_class(topics.KNOWN_TYPES[topic]), topic,
                                                   qos.for_topic(topic))
                      for topic in (topics.MISSION, topics.remote(topics.ESTOP), topics.DRIVE,
                                    topics.remote(topics.ARM_GOAL), topics.remote(topics.ARM_JOG))}
        s = self.state
        for topic, handler in ((topics.remote(topics.ODOM), s.on_pose), (topics.BASE_REFERENCE, s.on_reference),
                               (topics.PLANNED_PATH, lambda p: s.on_path(p, mission=False)),
                               (topics.MISSION, lambda p: s.on_path(p, mission=True)),
                               (topics.MISSION_STATUS, s.on_mission_status),
                               (topics.remote(topics.BASE_STATUS_NAME), s.on_machine_status),
                               (topics.remote(topics.ARM_STATUS), s.on_arm_status),
                               (topics.NETWORK_STATISTICS, s.on_network),
                               (topics.remote(topics.JOINT_STATES), s.on_joints),
                               (topics.remote(topics.BUCKET_WRENCH), s.on_wrench),
                               (topics.remote(topics.CAMERA_IMAGE), self._on_image)):
            self._subscribe(topic, handler)
        self._pages = {path: ((STATIC / name).read_bytes(), kind) for path, (name, kind) in PAGES.items()}
        self._browsers: dict[int, ServerConnection] = {}
        self._sending_image: dict[int, asyncio.Future[None]] = {}
        self._ids = itertools.count(1)
        self._loop = asyncio.new_event_loop()
        self._server: Server | None = None
        started = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._serve, args=(access.host, access.port, tls, started),
                                        name="web-console", daemon=True)
        self._thread.start()
        started.wait(10.0)
        if self._error is not None or self._server is None:
            raise StartupError(f"the web console cannot listen on {access.host}:{access.port}: {self._error}; "
                               "choose another address with --host/--port")
        # Printed, as notebook servers print theirs: the token is what lets the operator's page in.
        print(f"operator station: {access.url()}", flush=True)
        self.get_logger().info(f"web console at {access.scheme}://{access.host}:{access.port}/ (open the address "
                               "with the token printed above; control: the first browser to connect)")

    # -- ROS side -----------------------------------------------------------------------------------
    def _subscribe(self, topic: str, handler: Callable[[Any], None]) -> None:
        def receive(data: bytes) -> None:
            try:
                value = codec.decode(topic, data)
            except codec.MessageError as exc:
                self.refusals(now_ns(self), exc.kind, f"{topic}: {exc}")
                return
            with self.lock:
                handler(value)
        self.create_subscription(message_class(topics.KNOWN_TYPES[topic]), topic, receive, qos.for_topic(topic),
                                 raw=True)

    def _on_image(self, image: ImageFrame) -> None:
        """A camera frame that came through: checked, then to every browser at once (under the lock)."""
        reason = self.state.on_image(image)
        if reason is not None:
            self.refusals(now_ns(self), "malformed", f"{topics.remote(topics.CAMERA_IMAGE)}: {reason}")
            return
        head = json.dumps({"stamp_ns": image.stamp_ns, "received_ns": now_ns(self)}).encode()
        self._loop.call_soon_threadsafe(self._push_image, len(head).to_bytes(4, "big") + head + image.data)

    def _push_image(self, payload: bytes) -> None:
        """A frame to every browser not still busy with the one before (a late frame is worth nothing)."""
        for client, connection in list(self._browsers.items()):
            if client in self._sending_image and not self._sending_image[client].done():
                continue
            self._sending_image[client] = asyncio.ensure_future(self._send(connection, payload))

    def _publish(self, topic: str, value: Any) -> None:
        self._pubs[topic].publish(codec.encode(topic, value))

    def _execute(self, client: int, request: Request) -> str | None:
        """Do what a checked request asks; an answer for the browser if it was not done."""
        if not self.control.allows(client, request.op):
            return "watching: take control first"
        stamp = now_ns(self)
        stale = self.state.freshness.stale(stamp) if request.moves else None
        if stale is not None:                # the page sends none while stale; a second line here
            return f"not sent: {stale}"
        if request.op == "mission":
            self._publish(topics.MISSION, core.mission(stamp, request.waypoints))
        elif request.op == "cancel":
            self._publish(topics.MISSION, core.mission(stamp, ()))
        elif request.op in ("estop", "release"):
            engage = request.op == "estop"
            for offset_s in core.estop_offsets_s(self.config.operator):
                self._loop.call_later(offset_s, self._publish, topics.remote(topics.ESTOP), engage)
        elif request.op == "drive":
            self._driving = client if request.moves else None
            self._publish(topics.DRIVE, core.drive_request(self.config, stamp, request.forward, request.turn,
                                                           request.turbo))
        elif request.op == "jog":
            self._jogging = client if request.moves else None
            self._publish(topics.remote(topics.ARM_JOG),
                          ArmJog(stamp, core.jog_request(self.config, request.axes, request.turbo)))
        elif request.op == "dig":
            self._publish(topics.remote(topics.ARM_GOAL), core.arm_goal(stamp, core.dig_key_poses(self.config)))
        elif request.op == "take_control":
            previous = self.control.take(client)
            if previous is not None and previous in (self._driving, self._jogging):
                self._stop_driving()
            self.get_logger().info(f"browser {client} took control" + (f" from browser {previous}" if previous else ""))
        return None

    def _stop_driving(self) -> None:
        """Stop the base and the arm's jog of whoever drove (a browser left or lost control)."""
        if self._driving is not None:
            self._publish(topics.DRIVE, Drive(now_ns(self), 0.0, 0.0))
        if self._jogging is not None:
            self._publish(topics.remote(topics.ARM_JOG), ArmJog(now_ns(self), (0.0, 0.0, 0.0)))
        self._driving = self._jogging = None

    # -- browser side -------------------------------------------------------------------------------
    def _serve(self, host: str, port: int, tls: ssl.SSLContext | None, started: threading.Event) -> None:
        asyncio.set_event_loop(self._loop)

        async def main() -> None:
            try:
                self._server = await serve(self._connection, host, port, process_request=self._http,
                                           max_size=2 * 8192, max_queue=8, ssl=tls)
            except OSError as exc:
                self._error = exc
                started.set()
                return
            started.set()
            frames = asyncio.ensure_future(self._frames())
            await self._server.wait_closed()
            frames.cancel()

        self._loop.run_until_complete(main())

    def _http(self, connection: ServerConnection, request: HttpRequest) -> Response | None:
        """Every request's checks first (Host; for the socket also Origin and token), then the page."""
        path = request.path.split("?")[0]
        reason = (self.access.refuse_socket(request.path, request.headers) if path == "/ws"
                  else self.access.refuse_host(request.headers.get("Host")))
        if reason is not None:
            self.refusals(now_ns(self), "forbidden", f"{path[:40]} from {connection.remote_address[0]}: {reason}")
            return self._response(403, "Forbidden", f"refused: {reason}\n".encode(), "text/plain; charset=utf-8")
        if path == "/ws":
            return None                               # the WebSocket handshake goes on
        page = self._pages.get(path)
        if page is None:
            return self._response(404, "Not Found", b"not found\n", "text/plain; charset=utf-8")
        return self._response(200, "OK", *page)

    @staticmethod
    def _response(status: int, reason: str, body: bytes, kind: str) -> Response:
        return Response(status, reason, Headers([("Content-Type", kind), ("Content-Length", str(len(body))),
                                                 *SECURITY_HEADERS]), body)

    async def _connection(self, connection: ServerConnection) -> None:
        client = next(self._ids)
        with self.lock:
            self.control.connected(client)
        self._browsers[client] = connection
        self.get_logger().info(f"browser {client} connected from {connection.remote_address[0]}")
        bucket = TokenBucket(MESSAGES_PER_S, MESSAGES_PER_S)
        try:
            await connection.send(json.dumps({"settings": core.page_settings(self.config)}))   # the first frame
            async for text in connection:
                if not bucket.take(time.monotonic_ns()):
                    self.get_logger().warning(f"browser {client}: more than {MESSAGES_PER_S:g} messages/s; disconnected")
                    await connection.close(1008, "too many messages")
                    break
                try:
                    request = parse(text, self.config, MAX_WAYPOINTS)
                except BadRequest as exc:
                    self.get_logger().warning(f"browser {client} sent a bad message and is disconnected: {exc}")
                    await connection.close(1008, str(exc)[:120])
                    break
                with self.lock:
                    answer = self._execute(client, request)
                if answer is not None:
                    await connection.send(json.dumps({"notice": answer}))
        except ConnectionClosed:
            pass
        finally:
            self._browsers.pop(client, None)
            self._sending_image.pop(client, None)
            with self.lock:
                had_control = self.control.disconnected(client)
                if client in (self._driving, self._jogging):
                    self._stop_driving()
            self.get_logger().info(f"browser {client} left" + (" (it had control)" if had_control else ""))

    async def _frames(self) -> None:
        """Every browser's frame at FRAME_RATE_HZ; a browser that cannot keep up misses frames."""
        period = 1.0 / FRAME_RATE_HZ
        sending: dict[int, asyncio.Future[None]] = {}
        while True:
            await asyncio.sleep(period)
            for client, connection in list(self._browsers.items()):
                if client in sending and not sending[client].done():
                    continue
                with self.lock:
                    frame = self.state.frame(now_ns(self), {"you": client, "holder": self.control.holder})
                sending[client] = asyncio.ensure_future(self._send(connection, frame))

    @staticmethod
    async def _send(connection: ServerConnection, frame: str | bytes) -> None:
        try:
            await connection.send(frame)
        except ConnectionClosed:
            pass

    def close(self) -> None:
        """Stop driving, close the browsers' connections and the server."""
        with self.lock:
            self._stop_driving()
        if self._server is not None:
            self._loop.call_soon_threadsafe(self._server.close)
        self._thread.join(timeout=3.0)
