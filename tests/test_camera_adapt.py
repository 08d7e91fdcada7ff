"""The camera that gives way to the link: its ladder, its rule, the receiver's reports, the size model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from excavator_camera.adapt import Adapter, AdaptSettings, ReceiverReport, ladder
from excavator_camera.render import RasterRenderer, encode_jpeg
from excavator_camera.sizes import MEAN_FRAME_BYTES, frame_bytes, placeholder
from excavator_camera.view import CameraSettings, MachineView
from excavator_common import names, topics
from excavator_common.guards import Source
from excavator_common.values import NS, ImageFrame, PoseSample, Status, entry
from excavator_plant.arm_model import ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_sides.camera import (
    CameraConfig,
    CameraReceiver,
    CameraReceiverConfig,
    CameraSide,
    read_report,
    report_status,
)

EMULATOR = Source.fixed(names.NETWORK_EMULATOR)
MS = 1_000_000


def test_the_ladder_lowers_quality_then_resolution_then_rate():
    rungs = ladder(320, 240, 70)
    assert rungs[0].width_px == 320 and rungs[0].jpeg_quality == 70 and rungs[0].divisor == 1
    rates = [r.bitrate_bps(10.0) for r in rungs]
    assert rates == sorted(rates, reverse=True) and rates[0] / rates[-1] > 20
    kinds = []
    for a, b in zip(rungs, rungs[1:]):
        kinds.append("quality" if b.width_px == a.width_px and b.divisor == a.divisor else
                     "resolution" if b.divisor == a.divisor else "rate")
    # quality to 30, half the resolution (and at it the lowest quality), then a half and a fifth of the rate
    assert kinds == ["quality", "quality", "resolution", "quality", "rate", "rate"]


def _report(t_ns: int, p95_s: float, newest_ns: int, total: int, frames: int = 10) -> ReceiverReport:
    return ReceiverReport(t_ns, frames, frames * 5000, p95_s / 2, p95_s, newest_ns, total)


def test_the_adapter_climbs_while_the_link_keeps_up_and_steps_down_when_frames_are_late():
    adapter = Adapter(ladder(320, 240, 70), AdaptSettings())
    bottom = len(adapter.levels) - 1
    assert adapter.index == bottom                          # starts at the lowest setting
    adapter.start(0)
    t, total = 0, 0
    for _ in range(40):                                     # 10 s of good reports, 4 a second
        t += 250 * MS
        total += 2
        adapter.on_report(t, _report(t, 0.03, t - 20 * MS, total), [t - 20 * MS], total)
    assert adapter.index == 0 and adapter.steps_up == bottom
    t += 250 * MS
    assert adapter.on_report(t, _report(t, 0.35, t - 300 * MS, total + 2), [t - 20 * MS], total + 2)
    assert adapter.index == 1
    t += 100 * MS                                            # late again within hold_s: no second step yet
    assert not adapter.on_report(t, _report(t, 0.35, t - 300 * MS, total + 4), [], total + 4)
    t += 600 * MS
    assert adapter.on_report(t, _report(t, 0.35, t - 300 * MS, total + 6), [], total + 6) and adapter.index == 2


def test_overdue_and_lost_frames_are_congestion_too():
    settings = AdaptSettings()
    adapter = Adapter(ladder(320, 240, 70), settings)
    t = 10 * NS
    sent = [t - k * 100 * MS for k in range(10)][::-1]      # a frame every 100 ms up to now
    # nothing newer than 1 s ago arrived, latencies of what did arrive were fine: overdue
    assert adapter.congested(_report(t, 0.05, t - NS, 20), sent, 30)
    fresh = Adapter(ladder(320, 240, 70), settings)
    assert not fresh.congested(_report(t, 0.05, t - 50 * MS, 100), sent, 100)
    # half of what was sent since the last report is missing (the newest did arrive)
    assert not fresh.congested(_report(t + 250 * MS, 0.05, t + 200 * MS, 100), [t + 200 * MS], 100)
    assert fresh.congested(_report(t + 500 * MS, 0.05, t + 450 * MS, 104), [t + 450 * MS], 110)


def test_a_failed_probe_doubles_the_wait_and_no_reports_mean_the_lowest_setting():
    adapter = Adapter(ladder(320, 240, 70), AdaptSettings(raise_after_s=1.0))
    adapter.start(0)
    t, total = 0, 0

    def good(until_ns: int) -> None:
        nonlocal t, total
        while t < until_ns:
            t += 250 * MS
            total += 2
            adapter.on_report(t, _report(t, 0.03, t - 20 * MS, total), [t - 20 * MS], total)

    good(3 * NS)
    climbed = adapter.steps_up
    t += 250 * MS                                            # the step up it just took was too much
    adapter.on_report(t, _report(t, 0.5, t - 600 * MS, total), [], total)
    assert adapter.steps_down == 1
    before = adapter.steps_up
    good(t + 1_600 * MS)                                     # 1.6 s later: the first wait was 1 s, now 2 s
    assert adapter.steps_up == before
    good(t + 1_000 * MS)
    assert adapter.steps_up == before + 1 and climbed >= 2
    assert adapter.tick(t + 1_100 * MS) is True and adapter.index == len(adapter.levels) - 1   # reports stopped


def test_reports_cross_as_statuses_and_bad_ones_are_refused():
    report = ReceiverReport(5 * NS, 9, 45_000, 0.031, 0.052, 4_950 * MS, 120)
    back = read_report(report_status(report))
    assert back == ReceiverReport(5 * NS, 9, 45_000, pytest.approx(0.031), pytest.approx(0.052), 4_950 * MS, 120)
    empty = read_report(report_status(ReceiverReport(5 * NS, 0, 0, math.nan, math.nan, 0, 0)))
    assert empty.frames == 0 and math.isnan(empty.latency_p95_s)
    for values in ({"frames": "x", "bytes": "0", "newest_stamp_ns": "0", "total": "0"},
                   {"frames": "-1", "bytes": "0", "newest_stamp_ns": "0", "total": "0"},
                   {"frames": "3", "bytes": "10", "newest_stamp_ns": "0", "total": "3"},          # no latencies
                   {"frames": "3", "bytes": "10", "newest_stamp_ns": "0", "total": "3", "latency_p50_ms": "1",
                    "latency_p95_ms": "nan"}):
        with pytest.raises(ValueError):
            read_report(Status(NS, (entry("camera_receiver", 0, "", values),)))
    with pytest.raises(ValueError, match="no 'camera_receiver' line"):
        read_report(Status(NS, ()))
    camera = CameraSide(CameraConfig(camera=CameraSettings(renderer="sized")))
    camera.on_report(NS, Status(NS, (entry("camera_receiver", 0, "", {"frames": "x"}),)), EMULATOR)
    camera.on_report(NS, report_status(report), Source.fixed("intruder"))
    assert camera.reports == 0 and camera.refusals.counts == {"malformed": 1, "unauthorized": 1}


def test_the_receiver_reports_its_window_of_frames_and_refuses_what_it_must():
    receiver = CameraReceiver(CameraReceiverConfig())
    receiver.start(0)
    for k in range(1, 31):                                   # 3 s of frames at 10 Hz, 40 ms late each
        receiver.on_frame(k * 100 * MS + 40 * MS, ImageFrame(k * 100 * MS, "jpeg", bytes(1000)), EMULATOR)
    receiver.on_frame(3_000 * MS, ImageFrame(9 * NS, "jpeg", b"x"), EMULATOR)             # from the future
    receiver.on_frame(3_000 * MS, ImageFrame(3 * NS, "jpeg", b"x"), Source.fixed("intruder"))
    receiver.tick(3_040 * MS)
    ((topic, status),) = [o for o in receiver.take_outputs() if o[0] != topics.DIAGNOSTICS]
    report = read_report(status)
    assert topic == topics.remote(topics.CAMERA_FEEDBACK)
    assert report.frames == 10 and report.bytes == 10_000 and report.total == 30     # the last second's
    assert report.latency_p95_s == pytest.approx(0.04) and report.newest_stamp_ns == 3 * NS
    assert receiver.refusals.counts == {"malformed": 1, "unauthorized": 1}


def test_the_size_model_is_the_renderer_within_15_percent():
    """Frames the size model was not measured on (another dig and turn than the table's): their
    mean JPEG size at each resolution and two qualities against the model."""
    arm, base, soil = ArmParams(), BaseParams(), SoilParams()
    errors = {}
    for (w, h) in MEAN_FRAME_BYTES:
        settings = CameraSettings(width_px=w, height_px=h)
        view, renderer = MachineView(settings, arm, base, soil), RasterRenderer(settings)
        for quality in (35, 75):
            sizes = []
            for k in range(40):
                s = k / 40
                q = (0.5 + 0.5 * math.sin(2 * math.pi * s), -1.8 - 0.6 * s, -0.4 + 0.8 * s)
                pose = (2.0 * s, 0.5 * s, 0.7 * math.sin(math.pi * s))
                view.observe(pose, q)
                sizes.append(len(encode_jpeg(renderer.draw(view.frame(pose, q, ((8.0, 3.0), (15.0, -4.0)))), quality)))
            errors[(w, h, quality)] = frame_bytes(w, h, quality) / float(np.mean(sizes)) - 1.0
    assert max(abs(e) for e in errors.values()) < 0.15, errors
    assert frame_bytes(240, 180, 70) == pytest.approx(
        math.sqrt(frame_bytes(160, 120, 70) * frame_bytes(320, 240, 70)), rel=0.2)   # between, in pixels
    data = placeholder(frame_bytes(320, 240, 70))
    assert len(data) == frame_bytes(320, 240, 70) and data[:2] == b"\xff\xd8" and data[-2:] == b"\xff\xd9"


def test_a_sized_camera_sends_the_models_bytes_at_its_rung():
    camera = CameraSide(CameraConfig(camera=CameraSettings(renderer="sized")))
    camera.start(0)
    camera.on_pose(0, PoseSample(0, 0.0, 0.0, 0.0, 0.0, 0.0), Source.fixed(names.PLANT))
    for k in range(1, 11):
        camera.tick(k * 100 * MS)
    images = [v for t, v in camera.take_outputs() if t == topics.machine(topics.CAMERA_IMAGE)]
    lowest = camera.level                                  # no reports: the lowest rung, every fifth frame
    assert lowest == camera.adapter.levels[-1] and lowest.divisor == 5      # type: ignore[union-attr]
    assert len(images) == 2 and {len(i.data) for i in images} == {frame_bytes(lowest.width_px, lowest.height_px,
                                                                               lowest.jpeg_quality)}
