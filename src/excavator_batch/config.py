"""The stack's configuration as the steppers' own config objects, from the very parameter files the
nodes read (later files override earlier ones; ``overrides`` are one more layer, by node name)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from excavator_bags.scene import Scene
from excavator_common import names
from excavator_common.params import ParameterFileError, coerce, from_parameters, load_parameter_files, node_parameters
from excavator_sides.arm import ArmControllerConfig
from excavator_sides.camera import CameraConfig, CameraReceiverConfig
from excavator_sides.machine import PlantConfig, VelocityLoopConfig
from excavator_sides.remote import PositionControllerConfig
from network_emulator.config import LinkSpec, link_specs

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_PARAMS = REPO_ROOT / "config" / "excavator.yaml"
DEFAULT_MISSION = REPO_ROOT / "config" / "missions" / "default.yaml"


@dataclass(frozen=True)
class StackConfig:
    plant: PlantConfig
    velocity: VelocityLoopConfig
    position: PositionControllerConfig
    arm: ArmControllerConfig
    camera: CameraConfig
    camera_receiver: CameraReceiverConfig
    uplink: LinkSpec
    downlink: LinkSpec
    statistics_period_s: float


def merged_parameters(param_files: Sequence[Path | str],
                      overrides: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, dict[str, Any]]:
    """Parameters per node section from the files, then ``{node: {dotted name: value}}`` overrides."""
    files = load_parameter_files(param_files)
    for node, values in (overrides or {}).items():
        files.setdefault(node, {}).update(values)
    return files


def load_stack_config(param_files: Sequence[Path | str] = (DEFAULT_PARAMS,),
                      overrides: Mapping[str, Mapping[str, Any]] | None = None) -> StackConfig:
    """Read parameter files into the steppers' configurations."""
    return stack_config(merged_parameters(param_files, overrides), ", ".join(map(str, param_files)))


def stack_config(files: Mapping[str, Mapping[str, Any]], source: str = "parameters") -> StackConfig:
    """The steppers' configurations from parameters by node section (as :func:`merged_parameters`
    gives them); ``source`` names where they came from in error messages."""

    def node(cls: type[Any], name: str) -> Any:
        return from_parameters(cls, node_parameters(files, name), source=f"{source} [{name}]")

    emulator = node_parameters(files, names.NETWORK_EMULATOR)
    uplink, downlink = link_specs(emulator, source)
    period = coerce("statistics_period_s", float, emulator.get("statistics_period_s", 1.0))
    if not period > 0.0:
        raise ParameterFileError(f"{source}: statistics_period_s must be > 0, got {period!r}")
    return StackConfig(plant=node(PlantConfig, names.PLANT), velocity=node(VelocityLoopConfig, names.VELOCITY_CONTROLLER),
                       position=node(PositionControllerConfig, names.POSITION_CONTROLLER),
                       arm=node(ArmControllerConfig, names.ARM_CONTROLLER), camera=node(CameraConfig, names.CAMERA),
                       camera_receiver=node(CameraReceiverConfig, names.CAMERA_RECEIVER), uplink=uplink, downlink=downlink,
                       statistics_period_s=period)


def scene_of(config: StackConfig) -> Scene:
    """The 3D scene of a run of this stack (its dimensions, joint limits and workspace) for bags."""
    return Scene(config.plant.arm, config.plant.base, config.plant.soil, config.arm.joint_limits,
                 config.position.workspace)
