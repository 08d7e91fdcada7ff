"""The stack's nodes, each a :class:`StepperNode` around one stepper, and their entry points.

    excavator-plant                 PlantSide: base and arm in real time, samples on a clock
    excavator-camera                CameraSide: the cab's view as JPEG frames on a clock
    excavator-camera-receiver       CameraReceiver: what came through of them, reported back
    excavator-velocity-controller   VelocityLoop: the PI loop (14)-(19) behind its supervisor
    excavator-position-controller   PositionControllerSide: backstepping (20)-(22) per state packet
    excavator-arm-controller        ArmController: CTC (23) or RC (24)-(35) per joint sample

Each entry point imports only its own side (the remote side's trajectories need scipy, the
machine's plants numba): a node starts about 0.7 s of CPU sooner than with all of them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, TypeVar

from excavator_common import names, topics
from excavator_common.cli import node_command_line
from excavator_common.values import NS
from excavator_ros.runtime import (
    PRIORITY_CAMERA,
    PRIORITY_MACHINE_LOOP,
    PRIORITY_PLANNING,
    PRIORITY_PLANT,
    StartupError,
    exit_process,
    now_ns,
    restart_count,
    spin_node,
)
from excavator_ros.stepper_node import StepperNode

if TYPE_CHECKING:
    from excavator_sides.arm import ArmControllerConfig
    from excavator_sides.camera import CameraConfig, CameraReceiverConfig  # noqa: F401 - the string bases below
    from excavator_sides.machine import PlantConfig, VelocityLoopConfig  # noqa: F401 - PlantConfig: the string base below
    from excavator_sides.remote import PositionControllerConfig

C = TypeVar("C")


class PlantNode(StepperNode["PlantConfig"]):
    """The plant integrates in real time. One timer at the sample grid (the gcd of the sample
    periods) wakes it, and sampling starts on that timer's phase, so every wake-up falls on a
    sample instant (rcl timers keep their phase: call k is due at the first call plus k periods).
    Sampling starts once ``wait_for_subscribers`` readers of the pose have matched (or after
    ``start_timeout_s``), so the first sample reaches every consumer."""

    def __init__(self) -> None:
        from excavator_plant import arm_model, base_model
        from excavator_sides.machine import PlantConfig, PlantSide
        arm_model.warm_up()  # compile the plants' cores before anything is sampled
        base_model.warm_up()
        super().__init__(names.PLANT, PlantConfig, lambda config, log, started: PlantSide(config, log))
        self.plant: PlantSide = self.stepper  # type: ignore[assignment]
        self._pose_pub = self._outputs[topics.machine(topics.ODOM)]
        grid_ns = self.plant.sample_grid_ns
        self._timer = self.create_timer(grid_ns / NS, self._tick)
        if self._timer.timer_period_ns != grid_ns:   # a period the float seconds do not carry exactly
            self._timer.timer_period_ns = grid_ns
        s = self.config.plant
        if s.wait_for_subscribers:
            self.get_logger().info(f"waiting for {s.wait_for_subscribers} subscriber(s) of {self._pose_pub.topic_name} "
                                   f"(at most {s.start_timeout_s} s)")

    def _tick(self) -> None:
        t = now_ns(self)
        s = self.config.plant
        if not self.plant.started and (self._pose_pub.get_subscription_count() >= s.wait_for_subscribers
                                       or t - self.started_ns >= s.start_timeout_s * NS):
            self.plant.start(t, phase_ns=t + self._timer.time_until_next_call())
            matched = self._pose_pub.get_subscription_count()
            log = self.get_logger().info if matched >= s.wait_for_subscribers else self.get_logger().warning
            log(f"base plant running ({matched} subscriber(s) of the pose): {self.plant.describe()}")
        self.plant.tick(t)
        self.publish_outputs()


class CameraNode(StepperNode["CameraConfig"]):
    """The camera renders on its own clock: a timer at the frame period, the frames on its grid.
    Its renderer is tried once at start: one that cannot run here refuses to start, naming it."""

    def __init__(self) -> None:
        import time

        from excavator_camera.render import RendererError
        from excavator_camera.view import CameraError
        from excavator_sides.camera import CameraConfig, CameraSide

        def build(config: CameraConfig, log: Any, started: int) -> CameraSide:
            try:
                return CameraSide(config, log, clock=time.perf_counter)
            except (RendererError, CameraError, OSError, ValueError) as exc:
                raise StartupError(f"camera: {exc}") from exc
        super().__init__(names.CAMERA, CameraConfig, build)
        self.camera: CameraSide = self.stepper  # type: ignore[assignment]
        if not self.config.camera.enabled:
            self.ready("no frames: disabled by its configuration (camera.enabled: false)")
            return
        period_ns = round(NS / self.config.camera.rate_hz)
        self._timer = self.create_timer(period_ns / NS, self._tick)
        self._timer.timer_period_ns = period_ns
        t = now_ns(self)
        self.camera.start(t, first_ns=t + self._timer.time_until_next_call())   # the frames on the timer's phase
        self.ready(self.camera.describe())

    def _tick(self) -> None:
        try:
            self.camera.tick(now_ns(self))
        except Exception as exc:  # noqa: BLE001 - a frame that cannot be made must not stop the camera
            self._failed("making a camera frame", exc, "frame skipped")
        self.publish_outputs()


class CameraReceiverNode(StepperNode["CameraReceiverConfig"]):
    """The camera's receiver reports on a timer at its report period."""

    def __init__(self) -> None:
        from excavator_sides.camera import CameraReceiver, CameraReceiverConfig
        super().__init__(names.CAMERA_RECEIVER, CameraReceiverConfig,
                         lambda config, log, started: CameraReceiver(config, log))
        self.receiver: CameraReceiver = self.stepper  # type: ignore[assignment]
        period_ns = round(self.config.receiver.report_period_s * NS)
        self._timer = self.create_timer(period_ns / NS, self._tick)
        self._timer.timer_period_ns = period_ns
        self.receiver.start(now_ns(self))
        self.ready(self.receiver.describe())

    def _tick(self) -> None:
        self.receiver.tick(now_ns(self))
        self.publish_outputs()


def velocity_node() -> StepperNode[VelocityLoopConfig]:
    from excavator_sides.machine import VelocityLoop, VelocityLoopConfig
    node = StepperNode(names.VELOCITY_CONTROLLER, VelocityLoopConfig,
                       lambda config, log, started: VelocityLoop(config, log, restarted=restart_count() > 0))
    node.ready(node.stepper.describe())
    return node


def _started(node: StepperNode[C]) -> StepperNode[C]:
    """Start a controller's stepper now, publish its first status and report it ready."""
    node.stepper.start(now_ns(node))  # type: ignore[attr-defined]
    node.publish_outputs()
    node.ready(node.stepper.describe())
    return node


def position_node() -> StepperNode[PositionControllerConfig]:
    from excavator_sides.remote import PositionControllerConfig, PositionControllerSide
    return _started(StepperNode(names.POSITION_CONTROLLER, PositionControllerConfig,
                                lambda config, log, started: PositionControllerSide(config, log, started)))


def arm_node() -> StepperNode[ArmControllerConfig]:
    from excavator_arm_control import laws
    from excavator_plant import arm_model
    from excavator_sides.arm import ArmController, ArmControllerConfig
    arm_model.warm_up()  # compile the arm's and the laws' cores before the first joint state arrives
    laws.warm_up()
    return _started(StepperNode(names.ARM_CONTROLLER, ArmControllerConfig,
                                lambda config, log, started: ArmController(config, log, started)))


def _command_line(prog: str, side: str, stepper: str, config: str, args: list[str] | None) -> list[str]:
    """A node's command line (``--help`` answered before anything starts), described by its stepper."""
    module = importlib.import_module(f"excavator_sides.{side}")
    return node_command_line(prog, getattr(module, stepper).__doc__, getattr(module, config), args)


def plant_main(args: list[str] | None = None) -> int:
    args = _command_line("excavator-plant", "machine", "PlantSide", "PlantConfig", args)
    return exit_process(spin_node(PlantNode, args, priority=PRIORITY_PLANT))


def camera_main(args: list[str] | None = None) -> int:
    args = _command_line("excavator-camera", "camera", "CameraSide", "CameraConfig", args)
    return exit_process(spin_node(CameraNode, args, priority=PRIORITY_CAMERA))


def camera_receiver_main(args: list[str] | None = None) -> int:
    args = _command_line("excavator-camera-receiver", "camera", "CameraReceiver", "CameraReceiverConfig", args)
    return exit_process(spin_node(CameraReceiverNode, args, priority=PRIORITY_CAMERA))


def velocity_main(args: list[str] | None = None) -> int:
    args = _command_line("excavator-velocity-controller", "machine", "VelocityLoop", "VelocityLoopConfig", args)
    return exit_process(spin_node(velocity_node, args, priority=PRIORITY_MACHINE_LOOP))


def position_main(args: list[str] | None = None) -> int:
    args = _command_line("excavator-position-controller", "remote", "PositionControllerSide",
                         "PositionControllerConfig", args)
    return exit_process(spin_node(position_node, args, priority=PRIORITY_PLANNING))


def arm_main(args: list[str] | None = None) -> int:
    args = _command_line("excavator-arm-controller", "arm", "ArmController", "ArmControllerConfig", args)
    return exit_process(spin_node(arm_node, args, priority=PRIORITY_MACHINE_LOOP))
