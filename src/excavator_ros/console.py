"""Operator console: send a waypoint mission or an arm goal, engage or release the e-stop.

    excavator-console mission config/missions/default.yaml --wait
    excavator-console mission --waypoints 2,0 3,1 --wait
    excavator-console dig --wait     # the default dig cycle for the arm
    excavator-console arm-goal config/arm/goal.yaml --wait
    excavator-console cancel         # cancel the running mission
    excavator-console estop          # latched at the machine until:
    excavator-console release
    excavator-console web            # the operator station in a browser: it prints its address and token
    excavator-console drive          # drive (and jog the arm) from this terminal, teleop_twist_keyboard keys
    excavator-console link uplink.channel.loss_probability=0.1   # reconfigure the network live

ROS arguments follow ``--ros-args`` (e.g. ``--params-file config/excavator.yaml`` for the
workspace bounds). A mission is validated completely before anything is sent; a bad one is
refused with a message naming the bad entry and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import ssl
import sys
import termios
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from excavator_arm_control.trajectory import ArmTrajectoryError
from excavator_base_control.mission import MissionError
from excavator_common import codec, names, topics
from excavator_common.cli import split_ros_args, subcommand
from excavator_common.values import ArmJog, Drive, Status
from excavator_ros import qos
from excavator_ros.runtime import StartupError, declare_config, exit_process, message_class, now_ns, spin_node
from excavator_ros.web_console import WebConsoleNode
from operator_console import core
from operator_console.access import AccessError, StationAccess, station_access
from operator_console.keyboard import HELP as KEYBOARD_HELP
from operator_console.keyboard import KeyboardTeleop
from operator_console.mission import Mission, load_arm_goal, load_mission, parse_waypoint_args

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class ConsoleError(RuntimeError):
    """The console could not do what was asked (nobody listening, timeout, mission aborted)."""


class RefusedError(ConsoleError):
    """The receiving node refused the request as invalid (exit code 2, like bad input)."""


def parse_settings(words: list[str]) -> dict[str, object]:
    """``NAME=VALUE`` words as a dict, values read as YAML scalars."""
    settings: dict[str, object] = {}
    for word in words:
        name, sep, text = word.partition("=")
        if not sep or not name:
            raise MissionError(f"setting {word!r} is not of the form NAME=VALUE")
        settings[name] = yaml.safe_load(text)
    return settings


def progress_line(status: dict[str, str]) -> str:
    """One progress line from a mission status; whatever a malformed status holds is shown as is."""
    try:
        return (f"  mission {status['mission_id']}: {status['state']}, {float(status['progress']) * 100:5.1f} %, "
                f"error {float(status['position_error_m']) * 1000:6.1f} mm")
    except (KeyError, ValueError):
        return f"  mission status (malformed): {status}"


class Operator:
    """A small blocking facade over the operator's topics."""

    def __init__(self) -> None:
        self.node = Node(names.OPERATOR_CONSOLE)
        # A persistent event-queue executor: rclpy.spin_once(node) adds the node to the global
        # wait-set executor and removes it again on every call, 25 ms of CPU a second while waiting.
        self._executor = EventsExecutor()
        self._executor.add_node(self.node)
        self.config = declare_config(self.node, core.ConsoleConfig)
        self.workspace = self.config.workspace
        self._mission_pub = self._publisher(topics.MISSION)
        self._estop_pub = self._publisher(topics.remote(topics.ESTOP))
        self._goal_pub = self._publisher(topics.remote(topics.ARM_GOAL))
        self._drive_pub = self._publisher(topics.DRIVE)
        self._jog_pub = self._publisher(topics.remote(topics.ARM_JOG))
        self.status: dict[str, str] = {}
        self.arm_status: dict[str, str] = {}
        self._goal_stamp = -1                 # stamp of the arm goal this console sent, if any
        self._arm_controller_alive = False    # an arm controller's status has been seen
        self.receivers: dict[str, object] = {}
        self._subscribe(topics.MISSION_STATUS, self._on_status)
        self._subscribe(topics.remote(topics.ARM_STATUS), self._on_arm_status)

    def _publisher(self, topic: str) -> Any:
        return self.node.create_publisher(message_class(topics.KNOWN_TYPES[topic]), topic, qos.for_topic(topic))

    def _subscribe(self, topic: str, callback: Callable[[Any], None]) -> None:
        def receive(data: bytes) -> None:
            try:
                callback(codec.decode(topic, data))
            except codec.MessageError:
                pass      # a malformed status is not the operator's concern; the next one will do
        self.receivers[topic] = receive
        self.node.create_subscription(message_class(topics.KNOWN_TYPES[topic]), topic, receive,
                                      qos.for_topic(topic), raw=True)

    @staticmethod
    def _first(status: Status) -> dict[str, str]:
        name, _, message, values = status.entries[0]
        return dict(values) | {"message": message}

    def _on_status(self, status: Status) -> None:
        if status.entries:
            self.status = self._first(status)

    def _on_arm_status(self, status: Status) -> None:
        self._arm_controller_alive = True
        if status.entries and self._first(status).get("goal_stamp_ns") == str(self._goal_stamp):
            self.arm_status = self._first(status)

    def send_arm_goal(self, key_poses: Sequence[tuple[float, Sequence[float]]], connect_timeout_s: float = 15.0) -> int:
        """Publish an arm goal (validated by the caller) once an arm controller has reported.

        The controller's latched status arrives directly (remote placement) or through the
        emulator (machine placement); either way the controller is up and will take the goal.
        """
        if not self._spin_until(lambda: self._arm_controller_alive, connect_timeout_s):
            raise ConsoleError(f"no arm controller has reported on {topics.remote(topics.ARM_STATUS)} after "
                               f"{connect_timeout_s:.0f} s: is it running (scripts/remote, or scripts/machine with "
                               f"ARM_CONTROLLER_AT=machine) with the same ROS_DOMAIN_ID?")
        self._spin_until(lambda: self._goal_pub.get_subscription_count() >= self.node.count_subscribers(
            self._goal_pub.topic_name), 3.0)
        stamp = now_ns(self.node)
        self._goal_stamp = stamp
        self._goal_pub.publish(codec.encode(topics.remote(topics.ARM_GOAL), core.arm_goal(stamp, key_poses)))
        return stamp

    def wait_for_arm_goal(self, timeout_s: float) -> dict[str, str]:
        if not self._spin_until(lambda: self.arm_status.get("state") in ("done", "refused"), timeout_s):
            raise ConsoleError(f"arm goal not finished after {timeout_s:.0f} s (last status: {self.arm_status or 'none'})")
        return self.arm_status

    def _spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                return False
            self._executor.spin_once(timeout_sec=0.05)
        return True

    def _wait_for_listener(self, publisher: Any, node_name: str, script: str, timeout_s: float) -> None:
        """Wait until ``node_name`` itself subscribes (a recorder's subscription does not count)."""
        topic = publisher.topic_name

        def matched() -> bool:
            infos = self.node.get_subscriptions_info_by_topic(topic)
            return any(i.node_name == node_name for i in infos) and publisher.get_subscription_count() > 0

        if not self._spin_until(matched, timeout_s):
            raise ConsoleError(f"no {node_name} is listening on {topic} after {timeout_s:.0f} s: is "
                               f"{script} running with the same ROS_DOMAIN_ID ({os.environ.get('ROS_DOMAIN_ID', '0')})?")

    def send_mission(self, mission: Mission, connect_timeout_s: float = 10.0) -> int:
        """Publish the mission; returns its stamp [ns] (the key of its status)."""
        self._wait_for_listener(self._mission_pub, names.POSITION_CONTROLLER, "scripts/remote", connect_timeout_s)
        stamp = now_ns(self.node)
        self._mission_pub.publish(codec.encode(topics.MISSION, core.mission(stamp, mission.waypoints)))
        return stamp

    def linger(self, timeout_s: float = 3.0) -> None:
        """Stay up until every discovered subscriber (e.g. a recorder) has the latched mission."""
        topic = self._mission_pub.topic_name
        self._spin_until(lambda: self._mission_pub.get_subscription_count() >= self.node.count_subscribers(topic),
                         timeout_s)

    def wait_for_mission(self, stamp: int, timeout_s: float) -> dict[str, str]:
        """Block until the mission sent with ``stamp`` is done or aborted; print progress."""
        last_print = 0.0

        def finished() -> bool:
            nonlocal last_print
            mine = self.status.get("mission_stamp_ns") == str(stamp)
            if mine and time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                print(progress_line(self.status), flush=True)
            return mine and self.status.get("state") in ("done", "aborted", "refused")

        if not self._spin_until(finished, timeout_s):
            raise ConsoleError(f"mission not finished after {timeout_s:.0f} s "
                               f"(last status: {self.status or 'none received'})")
        return self.status

    def reconfigure_link(self, settings: dict[str, object], timeout_s: float = 10.0) -> None:
        """Set emulator parameters, all in one change (a MANET must change both directions at once);
        raises ConsoleError with the emulator's reason if refused."""
        client = AsyncParameterClient(self.node, names.NETWORK_EMULATOR)
        if not client.wait_for_services(timeout_sec=timeout_s):
            raise ConsoleError(f"the network emulator's parameter services did not answer within {timeout_s:.0f} s: "
                               "is scripts/network running with the same ROS_DOMAIN_ID?")
        future = client.set_parameters_atomically([Parameter(k, value=v) for k, v in settings.items()])
        if not self._spin_until(future.done, timeout_s):
            raise ConsoleError("the network emulator did not answer the parameter change")
        result = future.result().result
        if not result.successful:
            raise RefusedError(f"the network emulator refused the change and keeps its channel: {result.reason}")

    def estop(self, engage: bool, repeat_s: float | None = None, connect_timeout_s: float = 10.0) -> None:
        """Engage or release the e-stop, sent again as the operator core's policy says (for
        ``repeat_s`` instead of its duration if given) against packet loss."""
        self._wait_for_listener(self._estop_pub, names.NETWORK_EMULATOR, "scripts/network", connect_timeout_s)
        if names.POSITION_CONTROLLER in self.node.get_node_names():   # it aborts the mission on an e-stop
            self._wait_for_listener(self._estop_pub, names.POSITION_CONTROLLER, "scripts/remote", connect_timeout_s)
        settings = self.config.operator if repeat_s is None else replace(self.config.operator, estop_repeat_s=repeat_s)
        start = time.monotonic()
        for offset_s in core.estop_offsets_s(settings):
            due = start + offset_s
            self._spin_until(lambda: time.monotonic() >= due, offset_s + 1.0)
            self._estop_pub.publish(codec.encode(topics.remote(topics.ESTOP), engage))
        self._spin_until(lambda: False, 1.0 / settings.estop_repeat_hz)


    def drive(self, connect_timeout_s: float = 10.0) -> None:
        """Drive from this terminal until Ctrl-C or the end of input (:mod:`operator_console.keyboard`)."""
        self._wait_for_listener(self._drive_pub, names.POSITION_CONTROLLER, "scripts/remote", connect_timeout_s)
        keys = KeyboardTeleop.for_config(self.config)
        print(KEYBOARD_HELP, flush=True)
        fd = sys.stdin.fileno()
        saved = termios.tcgetattr(fd) if os.isatty(fd) else None
        if saved is not None:
            tty.setcbreak(fd)                   # keys at once, unechoed; Ctrl-C still interrupts
        # Ctrl-C must reach this loop as KeyboardInterrupt, with the ROS context still up for the
        # final stop (rclpy's own handler would shut the context down first).
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            self._drive_loop(fd, keys)
        except KeyboardInterrupt:
            pass                                # Ctrl-C: the normal way out
        finally:
            signal.signal(signal.SIGINT, previous)
            stamp = now_ns(self.node)
            self._drive_pub.publish(codec.encode(topics.DRIVE, Drive(stamp, 0.0, 0.0)))
            self._jog_pub.publish(codec.encode(topics.remote(topics.ARM_JOG), ArmJog(stamp, (0.0, 0.0, 0.0))))
            if saved is not None:
                termios.tcsetattr(fd, termios.TCSADRAIN, saved)

    def _drive_loop(self, fd: int, keys: KeyboardTeleop) -> None:
        """Read keys and send their requests every 50 ms (and one stop after motion) until end of input."""
        moving = jogging = False
        shown = ""
        next_s = time.monotonic()
        while True:
            ready = select.select([fd], [], [], max(0.0, next_s - time.monotonic()))[0]
            now = time.monotonic()
            if ready:
                data = os.read(fd, 64)
                if not data:
                    break                   # end of input
                for key in data.decode(errors="ignore"):
                    keys.press(key, now)
            if now < next_s:
                continue
            next_s = now + 0.05
            v, omega, rates = keys.request(now)
            stamp = now_ns(self.node)
            if (v, omega) != (0.0, 0.0) or moving:
                self._drive_pub.publish(codec.encode(topics.DRIVE, Drive(stamp, v, omega)))
            if any(rates) or jogging:
                self._jog_pub.publish(codec.encode(topics.remote(topics.ARM_JOG), ArmJog(stamp, rates)))
            moving, jogging = (v, omega) != (0.0, 0.0), any(rates)
            line = (f"speed {keys.speed_m_s:.2f} m/s, turn {keys.turn_rad_s:.2f} rad/s: "
                    + (f"driving {v:+.2f} m/s {omega:+.2f} rad/s" if moving else "stopped")
                    + (f", jogging {rates}" if jogging else ""))
            if line != shown:
                print(line, flush=True)
                shown = line
            self._executor.spin_once(timeout_sec=0.0)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="excavator-console", description="Operator console of the excavator.")
    sub = parser.add_subparsers(dest="command", required=True)
    mission = subcommand(sub, "mission", "send a waypoint mission")
    mission.add_argument("file", nargs="?", type=Path, help="mission YAML file")
    mission.add_argument("--waypoints", nargs="+", metavar="X,Y", help="waypoints instead of a file")
    mission.add_argument("--wait", action="store_true", help="wait until the mission is done")
    mission.add_argument("--timeout", type=float, default=300.0, help="seconds to wait (default 300)")
    dig = subcommand(sub, "dig", "send the default dig cycle to the arm")
    goal = subcommand(sub, "arm-goal", "send arm key poses from a YAML file")
    goal.add_argument("file", type=Path, help="arm goal YAML file")
    for p in (dig, goal):
        p.add_argument("--wait", action="store_true", help="wait until the goal is done")
        p.add_argument("--timeout", type=float, default=120.0, help="seconds to wait (default 120)")
    link = subcommand(sub, "link", "reconfigure the network emulator's channels while it runs")
    link.add_argument("settings", nargs="+", metavar="NAME=VALUE",
                      help="e.g. uplink.channel.loss_probability=0.1 (values are YAML: 0.1, true, netem)")
    for name, text in (("estop", "engage the e-stop (latched)"), ("release", "release the e-stop")):
        p = subcommand(sub, name, text)
        p.add_argument("--repeat", type=float, help="seconds to keep sending (default: operator.estop_repeat_s, 1)")
    subcommand(sub, "cancel", "cancel the running mission (the base stops where it is)")
    subcommand(sub, "drive", "drive the base and jog the arm from this terminal (teleop_twist_keyboard keys)")
    web = subcommand(sub, "web", "serve the operator station to a browser (see SECURITY.md before exposing it)")
    web.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    web.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    web.add_argument("--token-file", type=Path, help="read the access token from this file (default: a new one at "
                                                     "every start, printed with the address)")
    web.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                     help="also accept pages from this origin (scheme://host[:port]), e.g. a reverse proxy's; repeatable")
    web.add_argument("--certfile", type=Path, help="TLS certificate (PEM): serve https:// and wss://")
    web.add_argument("--keyfile", type=Path, help="the certificate's private key (PEM)")
    return parser


def _station_access(options: argparse.Namespace) -> tuple[StationAccess, ssl.SSLContext | None]:
    """The web station's access checks and TLS context from its options; AccessError names a bad one."""
    if not 0 < options.port < 65536:
        raise AccessError(f"--port must be in 1..65535, got {options.port}")
    if (options.certfile is None) != (options.keyfile is None):
        raise AccessError("TLS needs both --certfile and --keyfile")
    tls = None
    if options.certfile is not None:
        tls = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        try:
            tls.load_cert_chain(options.certfile, options.keyfile)
        except (OSError, ssl.SSLError) as exc:
            raise AccessError(f"--certfile {options.certfile} / --keyfile {options.keyfile}: cannot load them "
                              f"({getattr(exc, 'strerror', None) or exc})") from exc
    access, warnings = station_access(options.port, options.host, token_file=options.token_file, tls=tls is not None,
                                      allow_origins=options.allow_origin)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return access, tls


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    options = _parser().parse_args(own)
    if options.command == "mission" and (options.file is None) == (options.waypoints is None):
        print("error: give a mission file or --waypoints, not both or neither", file=sys.stderr)
        return EXIT_BAD_INPUT
    if options.command == "web":
        try:
            access, tls = _station_access(options)
        except AccessError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return exit_process(spin_node(lambda: WebConsoleNode(access, tls), [argv[0], *ros_args]))
    rclpy.init(args=[argv[0], *ros_args])
    operator: Operator | None = None
    try:
        operator = Operator()
        if options.command == "mission":
            ws = operator.workspace
            mission = load_mission(options.file, ws) if options.file else parse_waypoint_args(options.waypoints, ws)
            stamp = operator.send_mission(mission)
            print(f"sent mission '{mission.name}' with {len(mission.waypoints)} waypoints", flush=True)
            if options.wait:
                status = operator.wait_for_mission(stamp, options.timeout)
                print(f"mission {status['mission_id']} {status['state']}: {status['message']}")
                return EXIT_OK if status["state"] == "done" else EXIT_FAILED
            operator.linger()
        elif options.command == "drive":
            operator.drive()
            print("stopped")
        elif options.command == "cancel":
            operator.send_mission(Mission((), "cancel"))
            print("mission cancelled")
            operator.linger()
        elif options.command == "link":
            operator.reconfigure_link(parse_settings(options.settings))
            print("network emulator reconfigured")
        elif options.command in ("dig", "arm-goal"):
            config = operator.config
            key_poses = core.dig_key_poses(config) if options.command == "dig" else \
                core.checked_key_poses(config, load_arm_goal(options.file))
            operator.send_arm_goal(key_poses)
            print(f"sent arm goal with {len(key_poses)} key poses over {key_poses[-1][0]:.1f} s", flush=True)
            if options.wait:
                status = operator.wait_for_arm_goal(options.timeout)
                print(f"arm goal {status['goal_id']} {status['state']}: {status['message']}")
                return EXIT_OK if status["state"] == "done" else EXIT_FAILED
            operator.linger()
        else:
            operator.estop(options.command == "estop", options.repeat)
            print("e-stop engaged" if options.command == "estop" else "e-stop released")
        return EXIT_OK
    except (MissionError, StartupError, ArmTrajectoryError) as exc:
        print(f"error: {exc}; nothing was sent", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RefusedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ConsoleError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except (KeyboardInterrupt, ExternalShutdownException):     # Ctrl-C or SIGTERM while waiting: no traceback
        return EXIT_FAILED
    finally:
        if operator is not None:
            operator.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
