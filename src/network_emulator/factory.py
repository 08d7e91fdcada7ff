"""The one factory of channel models: ``{"model": ..., parameters}`` to a channel per direction.

Models: ``ideal``; ``netem`` (:class:`NetemParams`); ``trace`` (replay a reference-format trace);
``manet`` (the paper's 802.11b/DSR network, :class:`ManetParams`); ``ns3`` (the same network in
the real ns-3: in simulated time, :mod:`network_emulator.ns3_engine`, the batch runner
co-simulates with it and ``excavator-trace record`` records traces from it; live, in the
emulator node, :mod:`network_emulator.ns3_live` runs it in real time). A parameter of another known
model is ignored (a parameter file overlay that switches the model cannot remove the previous
model's values); a name no model knows is refused, so a typo never silently falls back to a
default. A MANET is one radio network carrying both directions: :func:`make_channels` builds the
one :class:`ManetNetwork` both directions' channels share, and refuses directions that describe
different networks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from excavator_common.params import ParameterFileError, from_parameters
from network_emulator.channels import ChannelConfigError, ChannelModel, IdealChannel, NetemChannel, NetemParams
from network_emulator.manet import CONTROLLER, MACHINE, ManetChannel, ManetNetwork, ManetParams
from network_emulator.ns3_engine import EngineChannel, Ns3CoSimulation, Ns3Params
from network_emulator.ns3_live import Ns3RealTime
from network_emulator.traces import trace_channel

DIRECTIONS = ("uplink", "downlink")


@dataclass(frozen=True)
class TraceParams:
    """Replay of one flow of a trace file (see :mod:`network_emulator.traces`)."""

    trace_file: str = ""
    flow: str = "state"        # 'state' on the uplink, 'control' on the downlink
    loop: bool = True


@dataclass(frozen=True)
class IdealParams:
    """No parameters: every packet delivered at once."""


MODELS: dict[str, type[Any]] = {"ideal": IdealParams, "netem": NetemParams, "trace": TraceParams,
                                "manet": ManetParams, "ns3": Ns3Params}


def parameters(spec: Mapping[str, Any]) -> Any:
    """The parameter dataclass of a channel spec, checked (unknown names and bad values refused)."""
    model = spec.get("model", "ideal")
    if model not in MODELS:
        raise ChannelConfigError(f"unknown channel model {model!r}; choose one of {list(MODELS)}")
    cls = MODELS[model]
    own = set(cls.__dataclass_fields__)
    every = set().union(*(c.__dataclass_fields__ for c in MODELS.values()))
    options = {k: v for k, v in spec.items() if k != "model"}
    unknown = sorted(set(options) - every)
    if unknown:
        raise ChannelConfigError(f"unknown {model} channel parameter(s) {unknown}; known: {sorted(own)}")
    try:
        return from_parameters(cls, {k: v for k, v in options.items() if k in own}, source=f"{model} channel")
    except ParameterFileError as exc:
        raise ChannelConfigError(str(exc)) from exc


def _channel(params: Any, direction: str, network: ManetNetwork | None) -> ChannelModel:
    if isinstance(params, Ns3Params):
        raise ChannelConfigError("model ns3 is one radio network for both directions; build it with make_channels")
    if isinstance(params, NetemParams):
        return NetemChannel(params)
    if isinstance(params, TraceParams):
        if not params.trace_file:
            raise ChannelConfigError("the trace channel needs trace_file (a trace CSV) and flow (state|control)")
        return trace_channel(params.trace_file, params.flow, params.loop)
    if isinstance(params, ManetParams):
        assert network is not None
        ends = (MACHINE, CONTROLLER) if direction == "uplink" else (CONTROLLER, MACHINE)
        return ManetChannel(network, *ends)
    return IdealChannel()


def radio_network(up: Any, down: Any) -> ManetParams | None:
    """The parameters of the one radio network (``manet`` or ``ns3``) that both directions'
    parameters describe, None if neither does; refused when the two differ."""
    if not (isinstance(up, ManetParams) or isinstance(down, ManetParams)):
        return None
    if up != down:
        differ = ("the models" if type(up) is not type(down) else ", ".join(
            f"{k} ({getattr(up, k)!r} vs {getattr(down, k)!r})" for k in ManetParams.__dataclass_fields__
            if getattr(up, k) != getattr(down, k)))
        raise ChannelConfigError(f"a {'ns3' if isinstance(up, Ns3Params) else 'manet'} channel is one radio network "
                                 "for both directions: give the uplink and the downlink the same model and parameters "
                                 f"(they differ in {differ})")
    assert isinstance(up, ManetParams)
    return up


def _network(params: Any) -> ManetNetwork | None:
    """The fast model's network for ``manet`` parameters (ns-3 builds its own)."""
    return ManetNetwork(params) if isinstance(params, ManetParams) and not isinstance(params, Ns3Params) else None


def make_channels(uplink: Mapping[str, Any], downlink: Mapping[str, Any], *,
                  simulated_time: bool = False) -> tuple[ChannelModel, ChannelModel]:
    """The uplink and downlink channels of two specs (one shared network for a MANET). ``ns3``
    gives the two directions of one :class:`~network_emulator.ns3_engine.Ns3CoSimulation` with
    ``simulated_time`` (the batch runner), else of one
    :class:`~network_emulator.ns3_live.Ns3RealTime` (the live emulator; it starts ns-3 and waits
    until it runs, 10-20 s)."""
    up, down = parameters(uplink), parameters(downlink)
    shared = radio_network(up, down)
    if isinstance(shared, Ns3Params):
        engine = Ns3CoSimulation(shared) if simulated_time else Ns3RealTime(shared)
        return EngineChannel(engine, True), EngineChannel(engine, False)
    network = _network(shared)
    return _channel(up, "uplink", network), _channel(down, "downlink", network)


def make_channel(spec: Mapping[str, Any], direction: str = "uplink") -> ChannelModel:
    """One direction's channel on its own (a MANET of its own: for tests and single flows)."""
    if direction not in DIRECTIONS:
        raise ChannelConfigError(f"direction must be one of {list(DIRECTIONS)}, got {direction!r}")
    params = parameters(spec)
    return _channel(params, direction, _network(params))
