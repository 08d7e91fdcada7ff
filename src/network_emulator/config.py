"""The emulator's configuration: per direction, the topics it carries, its channel, rate limits,
allowed senders and queueing, from the emulator's parameters (the same files for the node and the
batch)::

    uplink.topics: [odom, joint_states, ...]       uplink.channel: {model: netem, delay_s: ...}
    uplink.rate_limit_hz.odom: 200.0               uplink.senders.odom: [excavator_plant]
    uplink.scheduling: priority                    uplink.classes.odom: state
    uplink.queue_limits.video: 2
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from excavator_common import topics
from excavator_common.params import ParameterFileError, coerce, sub_mapping
from network_emulator.factory import DIRECTIONS, make_channels
from network_emulator.link import Link
from network_emulator.queues import QueueConfigError, QueueSpec

DEFAULT_TOPICS = {"uplink": topics.UPLINK, "downlink": topics.DOWNLINK}


@dataclass(frozen=True)
class LinkSpec:
    """One direction as configured."""

    direction: str
    topics: tuple[str, ...]
    channel: dict[str, Any] = field(default_factory=dict)
    rate_limits_hz: dict[str, float] = field(default_factory=dict)
    senders: dict[str, tuple[str, ...]] = field(default_factory=dict)
    queue: QueueSpec = field(default_factory=QueueSpec)


def link_spec(params: Mapping[str, Any], direction: str, source: str = "parameters") -> LinkSpec:
    """A direction's :class:`LinkSpec` from the emulator's flat parameters."""
    names = coerce(f"{direction}.topics", tuple[str, ...], params.get(f"{direction}.topics",
                                                                       list(DEFAULT_TOPICS[direction])))
    rates = {k: coerce(f"{direction}.rate_limit_hz.{k}", float, v)
             for k, v in sub_mapping(params, f"{direction}.rate_limit_hz").items()}
    senders = {k: coerce(f"{direction}.senders.{k}", tuple[str, ...], v)
               for k, v in sub_mapping(params, f"{direction}.senders").items()}
    queue = queue_spec(params, direction, source)
    for key in (*rates, *senders, *queue.classes):
        if key not in names:
            raise ParameterFileError(f"{source}: {direction} settings name {key!r}, which is not among "
                                     f"{direction}.topics {list(names)}")
    return LinkSpec(direction, names, sub_mapping(params, f"{direction}.channel"), rates, senders, queue)


def queue_spec(params: Mapping[str, Any], direction: str, source: str = "parameters") -> QueueSpec:
    """A direction's queueing from ``<direction>.scheduling``, ``.classes.*`` and ``.queue_limits.*``;
    a bad name or limit is refused naming it."""
    classes = {k: coerce(f"{direction}.classes.{k}", str, v) for k, v in sub_mapping(params, f"{direction}.classes").items()}
    limits = {k: coerce(f"{direction}.queue_limits.{k}", int, v)
              for k, v in sub_mapping(params, f"{direction}.queue_limits").items()}
    try:
        return QueueSpec(coerce(f"{direction}.scheduling", str, params.get(f"{direction}.scheduling", "priority")),
                         classes, limits)
    except QueueConfigError as exc:
        raise ParameterFileError(f"{source}: {direction}.{exc}") from exc


def link_specs(params: Mapping[str, Any], source: str = "parameters") -> tuple[LinkSpec, LinkSpec]:
    up, down = (link_spec(params, d, source) for d in DIRECTIONS)
    return up, down


def make_links(uplink: LinkSpec, downlink: LinkSpec, *, simulated_time: bool = False) -> tuple[Link, Link]:
    """Both directions' links, their channels built together (one network for a MANET;
    ``simulated_time``: see :func:`~network_emulator.factory.make_channels`)."""
    up, down = make_channels(uplink.channel, downlink.channel, simulated_time=simulated_time)
    return (Link("uplink", up, uplink.topics, rate_limits_hz=uplink.rate_limits_hz, senders=uplink.senders,
                 queue=uplink.queue),
            Link("downlink", down, downlink.topics, rate_limits_hz=downlink.rate_limits_hz,
                 senders=downlink.senders, queue=downlink.queue))
