"""A camera that gives way to the link: a ladder of settings and the rule that climbs it.

The remote side reports what it received (:class:`ReceiverReport`: frames and bytes in its
window, the frames' latency by the machine's stamps, the newest frame's stamp and the frames
received in all) a few times a second. The camera's :class:`Adapter` steps down its
:func:`ladder` (JPEG quality first, then resolution, then frame rate) while the frames are late
(latency p95 above ``latency_target_s``), overdue (sent more than the target ago and newer than
anything received: queued or lost) or lost (fewer received since the last report than were sent
up to the newest received, by more than ``max_loss``), and steps up again after the link
has kept the target with room to spare for ``raise_after_s``; a step up that has to be taken back
within ``probe_window_s`` doubles the wait before the next one (up to ``max_raise_after_s``), so a
link at its capacity is probed ever more rarely. Without reports for ``report_timeout_s`` (the
remote side is gone, or the link is down) the camera falls to the bottom of the ladder. It starts
there too, and climbs as reports arrive.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from excavator_camera.sizes import frame_bytes
from excavator_common.params import require_positive
from excavator_common.values import NS

QUALITY_STEPS = (50, 30)            # JPEG qualities below the configured one, at full resolution
LOWEST_QUALITY = 15                 # the quality of the lowest rungs, at half resolution
RATE_DIVISORS = (2, 5)              # frame rates below the configured one: rate / 2, rate / 5
HEADROOM = 0.5                      # step up only while the latency p95 is below this share of the target
OVERDUE_FRAMES = 2                  # this many overdue frames in one report is congestion
MIN_LOSS_FRAMES = 3                 # a loss share is judged over at least this many frames sent


@dataclass(frozen=True)
class Level:
    """One rung of the ladder: image size [px], every ``divisor``-th frame of the clock, JPEG quality."""

    width_px: int
    height_px: int
    divisor: int
    jpeg_quality: int

    def bitrate_bps(self, rate_hz: float) -> float:
        """The rung's mean bit rate [bit/s] at the camera's clock ``rate_hz``, by the size model."""
        return 8.0 * frame_bytes(self.width_px, self.height_px, self.jpeg_quality) * rate_hz / self.divisor

    def describe(self, rate_hz: float) -> str:
        return f"{self.width_px} x {self.height_px} px, {rate_hz / self.divisor:g} Hz, quality {self.jpeg_quality}"


def ladder(width_px: int, height_px: int, jpeg_quality: int) -> tuple[Level, ...]:
    """The rungs from the configured setting (index 0) down: lower JPEG qualities (to 30), then half
    the resolution (at that quality, then 15), then a half and a fifth of the frame rate."""
    levels = [Level(width_px, height_px, 1, jpeg_quality)]
    levels += [Level(width_px, height_px, 1, q) for q in QUALITY_STEPS if q < jpeg_quality]
    small = (max(16, width_px // 2), max(16, height_px // 2))
    if small != (width_px, height_px):
        quality = levels[-1].jpeg_quality
        levels += [Level(*small, 1, q) for q in dict.fromkeys((quality, min(quality, LOWEST_QUALITY)))]
    last = levels[-1]
    levels += [Level(last.width_px, last.height_px, d, last.jpeg_quality) for d in RATE_DIVISORS]
    return tuple(levels)


@dataclass(frozen=True)
class ReceiverReport:
    """What the remote side received in its window [ns, bytes, s]: ``newest_stamp_ns`` is the stamp
    of the newest frame it ever received (0: none yet), ``total`` the frames it received in all;
    latencies are NaN without frames."""

    stamp_ns: int
    frames: int
    bytes: int
    latency_p50_s: float
    latency_p95_s: float
    newest_stamp_ns: int
    total: int


@dataclass(frozen=True)
class AdaptSettings:
    """The adaptation's settings [s]; ``enabled`` false sends the configured setting whatever the
    reports say (a fixed camera)."""

    enabled: bool = True
    latency_target_s: float = 0.2
    report_timeout_s: float = 1.0
    hold_s: float = 0.5               # at least this long on a rung before stepping down again
    raise_after_s: float = 1.0        # this long within the target, with headroom, before stepping up
    max_raise_after_s: float = 16.0
    probe_window_s: float = 5.0
    max_loss: float = 0.2             # share of frames lost between two reports that is congestion

    def __post_init__(self) -> None:
        require_positive(self, "latency_target_s", "report_timeout_s", "hold_s", "raise_after_s", "probe_window_s")
        if not 0.0 < self.max_loss < 1.0:
            raise ValueError(f"max_loss must be in (0, 1), got {self.max_loss!r}")
        if not self.max_raise_after_s >= self.raise_after_s:
            raise ValueError(f"max_raise_after_s must be >= raise_after_s ({self.raise_after_s}), "
                             f"got {self.max_raise_after_s!r}")


class Adapter:
    """Which rung of ``levels`` the camera sends at: :meth:`on_report` with each report and the
    stamps of the frames sent, :meth:`tick` for the report timeout. ``index`` 0 is the top."""

    def __init__(self, levels: Sequence[Level], settings: AdaptSettings) -> None:
        if not levels:
            raise ValueError("the ladder has no rungs")
        self.levels = tuple(levels)
        self.settings = settings
        self.index = len(self.levels) - 1
        self.steps_down = 0
        self.steps_up = 0
        self._changed_ns: int | None = None
        self._raised_ns: int | None = None
        self._good_since_ns: int | None = None
        self._last_report_ns: int | None = None
        self._raise_after_s = settings.raise_after_s
        self._counted: tuple[int, int] | None = None     # (sent up to the newest received, received) at the last report

    @property
    def level(self) -> Level:
        return self.levels[self.index]

    def start(self, now_ns: int) -> None:
        self._last_report_ns = now_ns      # the timeout runs from the start

    def _lost_share(self, report: ReceiverReport, sent_up_to_newest: int) -> float:
        """The share of the frames sent since the last report's newest that did not arrive."""
        previous, self._counted = self._counted, (sent_up_to_newest, report.total)
        if previous is None:
            return 0.0
        sent, received = sent_up_to_newest - previous[0], report.total - previous[1]
        return 0.0 if sent < MIN_LOSS_FRAMES else max(0.0, 1.0 - received / sent)

    def congested(self, report: ReceiverReport, sent_stamps_ns: Sequence[int], sent_total: int) -> bool:
        """Whether the report says the frames are late (latency p95 above the target), overdue (sent
        more than the target before the report and newer than anything received) or lost.
        ``sent_stamps_ns``: the stamps of the latest frames sent; ``sent_total``: all frames sent."""
        target_ns = round(self.settings.latency_target_s * NS)
        overdue = sum(1 for t in sent_stamps_ns if report.newest_stamp_ns < t <= report.stamp_ns - target_ns)
        newer = sum(1 for t in sent_stamps_ns if t > report.newest_stamp_ns)
        lost = self._lost_share(report, sent_total - newer) > self.settings.max_loss
        late = math.isfinite(report.latency_p95_s) and report.latency_p95_s > self.settings.latency_target_s
        return late or lost or overdue >= OVERDUE_FRAMES

    def on_report(self, now_ns: int, report: ReceiverReport, sent_stamps_ns: Sequence[int], sent_total: int) -> bool:
        """Step on this report (``sent_stamps_ns``: the stamps of the frames sent lately,
        ``sent_total`` all frames sent); whether the rung changed."""
        self._last_report_ns = now_ns
        s = self.settings
        since_change = math.inf if self._changed_ns is None else (now_ns - self._changed_ns) / NS
        if self.congested(report, sent_stamps_ns, sent_total):
            self._good_since_ns = None
            if self.index == len(self.levels) - 1 or since_change < s.hold_s:
                return False
            if self._raised_ns is not None and (now_ns - self._raised_ns) / NS < s.probe_window_s:
                self._raise_after_s = min(2.0 * self._raise_after_s, s.max_raise_after_s)   # a failed probe
            self._step(now_ns, +1)
            self.steps_down += 1
            return True
        roomy = not math.isfinite(report.latency_p95_s) or report.latency_p95_s < HEADROOM * s.latency_target_s
        if not roomy or report.frames == 0:
            self._good_since_ns = None
            return False
        if self._good_since_ns is None:
            self._good_since_ns = now_ns
        if self.index == 0 or (now_ns - self._good_since_ns) / NS < self._raise_after_s \
                or since_change < self._raise_after_s:
            return False
        self._step(now_ns, -1)
        self._raised_ns = now_ns
        self.steps_up += 1
        return True

    def tick(self, now_ns: int) -> bool:
        """Fall to the bottom without reports for ``report_timeout_s``; whether the rung changed."""
        if self._last_report_ns is None or (now_ns - self._last_report_ns) / NS < self.settings.report_timeout_s:
            return False
        if self.index == len(self.levels) - 1:
            return False
        self._step(now_ns, len(self.levels) - 1 - self.index)
        return True

    def _step(self, now_ns: int, by: int) -> None:
        self.index = min(max(self.index + by, 0), len(self.levels) - 1)
        self._changed_ns = now_ns
        self._good_since_ns = None
