"""Channel models: per-packet delivery time or loss, one model per direction.

A channel model answers one question per packet: sent at ``send_time_s`` with ``size_bytes``,
when is it delivered (``float``, seconds on the same clock) or is it lost (``None``)? Models
are deterministic for a given seed and call sequence, so a batch run and a replay see the same
network. Models that need shared state across directions (a radio medium that the state and
control flows contend for, node mobility) implement this protocol per direction over one shared
object (:class:`network_emulator.manet.ManetNetwork`). Build models with
:mod:`network_emulator.factory`; a :class:`network_emulator.link.Link` owns one per direction.
"""

from __future__ import annotations

import math
import random
import statistics
from dataclasses import dataclass
from typing import Protocol


class ChannelConfigError(ValueError):
    """Raised for an unknown channel model or a parameter outside its valid range."""


class ChannelModel(Protocol):
    """One direction of a network link. ``needs_size``: whether delivery depends on the packet's
    size (a caller may pass 0 otherwise, without serializing the message first)."""

    needs_size: bool

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        """Delivery time [s] of a packet sent at ``send_time_s``, or ``None`` if it is lost."""
        ...

    def free_after(self, start_s: float) -> float:
        """When the sender may start its next packet, having just started one at ``start_s`` (a
        channel of unlimited capacity: at once)."""
        ...


def deliveries(channel: ChannelModel, send_time_s: float, size_bytes: int) -> list[float]:
    """Delivery times of every copy of one packet: [] if lost, two if the channel duplicated it.

    Channels that can duplicate implement ``transmit_copies``; for the others this is
    ``transmit``'s one outcome.
    """
    copies = getattr(channel, "transmit_copies", None)
    if copies is not None:
        return list(copies(send_time_s, size_bytes))
    delivery = channel.transmit(send_time_s, size_bytes)
    return [] if delivery is None else [delivery]


class IdealChannel:
    """Pass-through: every packet delivered at once."""

    needs_size = False

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        return send_time_s

    def free_after(self, start_s: float) -> float:
        return start_s


_DISTRIBUTIONS = ("uniform", "normal", "pareto")
_LOSS_MODELS = ("bernoulli", "gilbert_elliott")
_PARETO_SHAPE = 4.5  # heavy right tail (skewness about 5.5) with finite fourth moment
_NORMAL = statistics.NormalDist()


@dataclass(frozen=True)
class NetemParams:
    """netem-style parameters, all seeded; times in seconds, probabilities per packet.

    Delay: ``delay_s`` plus a zero-mean variation of spread ``jitter_s`` from
    ``delay_distribution``: ``uniform`` on [-jitter, +jitter]; ``normal`` with standard deviation
    ``jitter_s``; ``pareto`` a standardised Pareto (shape 4.5, heavy right tail) with standard
    deviation ``jitter_s``. Delays are clipped at zero. ``delay_correlation`` rho (0..1) drives the
    variations by an AR(1) Gaussian process mapped through the distribution's quantile function:
    the marginal distribution stays exactly as configured (unlike Linux netem, correlation does not
    shrink the spread) and successive delays have rank correlation (6/pi) asin(rho/2), about rho.

    Loss: ``bernoulli`` with ``loss_probability``, or ``gilbert_elliott``: a two-state chain moving
    good -> bad with ``ge_p`` and bad -> good with ``ge_r`` per packet, losing with
    ``ge_loss_good`` / ``ge_loss_bad`` in each state (netem's ``gemodel p r 1-h 1-k``); mean loss
    (p h_bad + r h_good) / (p + r), mean bad-state sojourn 1/r packets.

    ``duplicate_probability``: a delivered packet is also delivered a second time, the copy with
    its own delay draw (netem's ``duplicate``); see :meth:`NetemChannel.transmit_copies`.

    ``rate_bps`` > 0 serialises packets on a link of that rate, each ``size + overhead_bytes`` long
    (queueing behind earlier packets). ``outages_s`` = [start, end, start, end, ...] loses every
    packet sent inside those windows (channel clock). ``allow_reorder=False`` holds a packet until
    the previous one is delivered (as a FIFO link does); ``True`` lets jitter reorder packets.
    """

    delay_s: float = 0.005
    jitter_s: float = 0.0
    delay_distribution: str = "uniform"
    delay_correlation: float = 0.0
    loss_model: str = "bernoulli"
    loss_probability: float = 0.0
    ge_p: float = 0.0
    ge_r: float = 1.0
    ge_loss_good: float = 0.0
    ge_loss_bad: float = 1.0
    duplicate_probability: float = 0.0
    rate_bps: float = 0.0
    overhead_bytes: int = 0
    outages_s: tuple[float, ...] = ()
    seed: int = 0
    allow_reorder: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0.0):
            raise ChannelConfigError(f"netem delay_s must be finite and >= 0, got {self.delay_s!r}")
        if not (math.isfinite(self.jitter_s) and self.jitter_s >= 0.0):
            raise ChannelConfigError(f"netem jitter_s must be finite and >= 0, got {self.jitter_s!r}")
        if self.delay_distribution == "uniform" and self.jitter_s > self.delay_s:
            raise ChannelConfigError(f"netem jitter_s must be in [0, delay_s={self.delay_s}] for the uniform "
                                     f"distribution, got {self.jitter_s!r}")
        if self.delay_distribution not in _DISTRIBUTIONS:
            raise ChannelConfigError(f"netem delay_distribution must be one of {list(_DISTRIBUTIONS)}, "
                                     f"got {self.delay_distribution!r}")
        if self.loss_model not in _LOSS_MODELS:
            raise ChannelConfigError(f"netem loss_model must be one of {list(_LOSS_MODELS)}, got {self.loss_model!r}")
        for name in ("loss_probability", "ge_p", "ge_r", "ge_loss_good", "ge_loss_bad", "duplicate_probability"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ChannelConfigError(f"netem {name} must be in [0, 1], got {value!r}")
        if not (0.0 <= self.delay_correlation < 1.0):
            raise ChannelConfigError(f"netem delay_correlation must be in [0, 1), got {self.delay_correlation!r}")
        if not (math.isfinite(self.rate_bps) and self.rate_bps >= 0.0) or self.overhead_bytes < 0:
            raise ChannelConfigError("netem rate_bps and overhead_bytes must be >= 0 (rate 0 = unlimited)")
        windows = self.outages_s
        if len(windows) % 2 or any(not math.isfinite(w) for w in windows) or \
                any(windows[i] >= windows[i + 1] for i in range(0, len(windows), 2)):
            raise ChannelConfigError(f"netem outages_s must be [start, end, ...] pairs with start < end, "
                                     f"got {list(windows)!r}")


class NetemChannel:
    """A model of Linux netem: delay distributions with correlation, Bernoulli or
    Gilbert-Elliott loss, rate limit with overhead, scheduled outages, FIFO or reordering."""

    def __init__(self, params: NetemParams) -> None:
        self.params = params
        self.needs_size = params.rate_bps > 0.0
        self._rng = random.Random(params.seed)
        self._last_delivery_s = -math.inf
        self._link_free_s = -math.inf
        self._bad_state = False
        self._z = 0.0

    def _lost(self) -> bool:
        p, u = self.params, self._rng.random()
        if p.loss_model == "bernoulli":
            return u < p.loss_probability
        if self._rng.random() < (p.ge_r if self._bad_state else p.ge_p):
            self._bad_state = not self._bad_state
        return u < (p.ge_loss_bad if self._bad_state else p.ge_loss_good)

    def _variation(self) -> float:
        """Zero-mean delay variation [s] of the configured distribution and correlation."""
        p, u = self.params, self._rng.random()
        if p.delay_correlation > 0.0:
            rho = p.delay_correlation
            self._z = rho * self._z + math.sqrt(1.0 - rho * rho) * _NORMAL.inv_cdf(min(max(u, 1e-12), 1.0 - 1e-12))
            u = _NORMAL.cdf(self._z)
        if p.delay_distribution == "uniform":
            return (2.0 * u - 1.0) * p.jitter_s
        if p.delay_distribution == "normal":
            return float(_NORMAL.inv_cdf(min(max(u, 1e-12), 1.0 - 1e-12)) * p.jitter_s)
        a = _PARETO_SHAPE   # Pareto(a, x_m = 1): mean a/(a-1), std sqrt(a / ((a-1)^2 (a-2)))
        z = float((1.0 - u) ** (-1.0 / a))
        return (z - a / (a - 1.0)) / math.sqrt(a / ((a - 1.0) ** 2 * (a - 2.0))) * p.jitter_s

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        p = self.params
        # The same draws for every packet, so the loss pattern does not depend on the delays.
        lost = self._lost()
        variation = self._variation()
        if lost or any(p.outages_s[i] <= send_time_s < p.outages_s[i + 1] for i in range(0, len(p.outages_s), 2)):
            return None
        departure = send_time_s
        if p.rate_bps > 0.0:
            departure = max(send_time_s, self._link_free_s) + (size_bytes + p.overhead_bytes) * 8.0 / p.rate_bps
            self._link_free_s = departure
        delivery = departure + max(0.0, p.delay_s + variation)
        if not p.allow_reorder:
            delivery = max(delivery, self._last_delivery_s)
            self._last_delivery_s = delivery
        return delivery

    def free_after(self, start_s: float) -> float:
        """With a rate limit, when the last packet has been serialised; else at once."""
        return max(start_s, self._link_free_s) if self.params.rate_bps > 0.0 else start_s

    def transmit_copies(self, send_time_s: float, size_bytes: int) -> list[float]:
        """Delivery times of the packet and, with ``duplicate_probability``, of its duplicate."""
        first = self.transmit(send_time_s, size_bytes)
        if first is None:
            return []
        if self.params.duplicate_probability <= 0.0 or self._rng.random() >= self.params.duplicate_probability:
            return [first]
        copy = send_time_s + max(0.0, self.params.delay_s + self._variation())
        if not self.params.allow_reorder:
            copy = max(copy, self._last_delivery_s)
            self._last_delivery_s = copy
        return [first, copy]
