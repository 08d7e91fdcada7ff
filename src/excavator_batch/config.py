"""The stack's configuration as core objects, built from the same parameter files the nodes read."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from excavator_base_control.backstepping import BacksteppingGains
from excavator_base_control.position_controller import MissionSettings
from excavator_base_control.trajectory import MotionLimits
from excavator_base_control.velocity_pi import VelocityGains, VelocityLoopSettings
from excavator_common import names
from excavator_common.params import (ParameterFileError, dataclass_from_parameters,
                                     load_parameter_files, node_parameters, sub_mapping)
from excavator_plant.base_model import BaseParams
from excavator_plant.sampling import PlantSettings
from operator_console.mission import Mission, Workspace, load_mission

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_PARAMS = REPO_ROOT / "config" / "excavator.yaml"


@dataclass(frozen=True)
class LinkConfig:
    """One direction of the emulated link: the topics it carries and its channel spec."""

    topics: tuple[str, ...]
    channel: dict[str, Any]


@dataclass(frozen=True)
class StackConfig:
    base: BaseParams
    plant: PlantSettings
    velocity_gains: VelocityGains
    velocity_loop: VelocityLoopSettings
    backstepping: BacksteppingGains
    limits: MotionLimits
    mission: MissionSettings
    uplink: LinkConfig
    downlink: LinkConfig
    statistics_period_s: float


def _link(params: dict[str, Any], direction: str, source: str) -> LinkConfig:
    topics = params.get(f"{direction}.topics", [])
    if not isinstance(topics, list) or not all(isinstance(t, str) for t in topics):
        raise ParameterFileError(f"{source}: {direction}.topics must be a list of topic names")
    return LinkConfig(tuple(topics), sub_mapping(params, f"{direction}.channel"))


def load_mission_setup(param_files: Sequence[Path | str], mission_file: Path) -> tuple[StackConfig, Mission]:
    """The stack's configuration and a mission file checked against the console's workspace."""
    config = load_stack_config(param_files)
    console = node_parameters(load_parameter_files(param_files), names.OPERATOR_CONSOLE)
    workspace = dataclass_from_parameters(Workspace, console, "workspace", ", ".join(map(str, param_files)))
    return config, load_mission(mission_file, workspace)


def load_stack_config(param_files: Sequence[Path | str] = (DEFAULT_PARAMS,)) -> StackConfig:
    """Read parameter files (later ones override) into the cores' settings."""
    files = load_parameter_files(param_files)
    source = ", ".join(map(str, param_files))
    plant = node_parameters(files, names.PLANT)
    velocity = node_parameters(files, names.VELOCITY_CONTROLLER)
    position = node_parameters(files, names.POSITION_CONTROLLER)
    emulator = node_parameters(files, names.NETWORK_EMULATOR)
    return StackConfig(
        base=dataclass_from_parameters(BaseParams, plant, "base", source),
        plant=dataclass_from_parameters(PlantSettings, plant, "plant", source),
        velocity_gains=dataclass_from_parameters(VelocityGains, velocity, "gains", source),
        velocity_loop=dataclass_from_parameters(VelocityLoopSettings, velocity, "loop", source),
        backstepping=dataclass_from_parameters(BacksteppingGains, position, "gains", source),
        limits=dataclass_from_parameters(MotionLimits, position, "limits", source),
        mission=dataclass_from_parameters(MissionSettings, position, "mission", source),
        uplink=_link(emulator, "uplink", source),
        downlink=_link(emulator, "downlink", source),
        statistics_period_s=float(emulator.get("statistics_period_s", 1.0)),
    )
