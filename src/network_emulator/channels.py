"""Channel models: per-packet delivery time or loss, one model per direction.

A channel model answers one question per packet: sent at ``send_time_s`` with ``size_bytes``,
when is it delivered (``float``, seconds on the same clock) or is it lost (``None``)? Models
are deterministic for a given seed and call sequence, so a batch run and a replay see the same
network. Models that need shared state across directions (a radio medium that the state and
control flows contend for, node mobility) implement this protocol per direction over one shared
object; the emulator only ever calls :meth:`ChannelModel.transmit`.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any, Mapping, Protocol


class ChannelConfigError(ValueError):
    """Raised for an unknown channel model or a parameter outside its valid range."""


class ChannelModel(Protocol):
    """One direction of a network link."""

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        """Delivery time [s] of a packet sent at ``send_time_s``, or ``None`` if it is lost."""
        ...


class IdealChannel:
    """Pass-through: every packet delivered at once."""

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        return send_time_s


@dataclass(frozen=True)
class NetemParams:
    """netem-style parameters: ``delay +/- jitter`` (uniform), Bernoulli loss, seeded.

    ``allow_reorder=False`` holds a packet until the previous one is delivered (as a FIFO link
    does); ``True`` lets jitter reorder packets, as netem does by default.
    """

    delay_s: float = 0.005
    jitter_s: float = 0.0
    loss_probability: float = 0.0
    seed: int = 0
    allow_reorder: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0.0):
            raise ChannelConfigError(f"netem delay_s must be finite and >= 0, got {self.delay_s!r}")
        if not (math.isfinite(self.jitter_s) and 0.0 <= self.jitter_s <= self.delay_s):
            raise ChannelConfigError(f"netem jitter_s must be in [0, delay_s={self.delay_s}], "
                                     f"got {self.jitter_s!r}")
        if not (math.isfinite(self.loss_probability) and 0.0 <= self.loss_probability <= 1.0):
            raise ChannelConfigError(f"netem loss_probability must be in [0, 1], "
                                     f"got {self.loss_probability!r}")


class NetemChannel:
    """Fixed delay, uniform jitter and Bernoulli loss (a subset of Linux netem)."""

    def __init__(self, params: NetemParams) -> None:
        self.params = params
        self._rng = random.Random(params.seed)
        self._last_delivery_s = -math.inf

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        p = self.params
        # Draw both numbers for every packet so the loss pattern does not depend on jitter.
        lost = self._rng.random() < p.loss_probability
        jitter = (2.0 * self._rng.random() - 1.0) * p.jitter_s
        if lost:
            return None
        delivery = send_time_s + p.delay_s + jitter
        if not p.allow_reorder:
            delivery = max(delivery, self._last_delivery_s)
            self._last_delivery_s = delivery
        return delivery


_MODEL_PARAMETERS: dict[str, frozenset[str]] = {
    "ideal": frozenset(),
    "netem": frozenset(NetemParams.__dataclass_fields__),
    "trace": frozenset({"trace_file", "flow", "loop"}),   # see network_emulator.traces
}
MODEL_NAMES = tuple(_MODEL_PARAMETERS)


def make_channel(spec: Mapping[str, Any]) -> ChannelModel:
    """Build a channel from a mapping such as ``{"model": "netem", "delay_s": 0.005, ...}``.

    Parameters of the other known models are ignored (a parameter file overlay that switches
    the model cannot remove the previous model's values); unknown names are refused, so a typo
    never silently falls back to a default.
    """
    model = spec.get("model", "ideal")
    if model not in _MODEL_PARAMETERS:
        raise ChannelConfigError(f"unknown channel model {model!r}; choose one of {list(MODEL_NAMES)}")
    options = {k: v for k, v in spec.items() if k != "model"}
    every_known = frozenset().union(*_MODEL_PARAMETERS.values())
    unknown = sorted(set(options) - every_known)
    if unknown:
        raise ChannelConfigError(f"unknown {model} channel parameter(s) {unknown}; "
                                 f"known: {sorted(_MODEL_PARAMETERS[model])}")
    own = {k: v for k, v in options.items() if k in _MODEL_PARAMETERS[model]}
    if model == "netem":
        return NetemChannel(NetemParams(**own))
    if model == "trace":
        if "trace_file" not in own:
            raise ChannelConfigError("the trace channel needs trace_file (a trace CSV) and flow (state|control)")
        from network_emulator.traces import trace_channel  # traces builds on this module
        return trace_channel(**own)
    return IdealChannel()
