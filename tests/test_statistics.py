"""Per-flow link statistics as the emulator publishes them."""

from __future__ import annotations

import pytest

from network_emulator.statistics import FlowStatistics, flow_status_entry


def test_counters_percentiles_and_release_lateness():
    flow = FlowStatistics(window=1000)
    for k in range(100):
        flow.on_sent()
        if k % 10 == 0:
            flow.on_dropped()
        elif k < 95:
            flow.on_delivered(0.001 * (k % 10))
            flow.on_released_late(0.0001 * (k % 10))
    s = flow.summary()
    assert (s["sent"], s["delivered"], s["dropped"], s["in_flight"]) == (100, 85, 10, 5)
    assert float(s["delay_max_ms"]) == pytest.approx(9.0)
    assert float(s["delay_p50_ms"]) == pytest.approx(5.0)
    assert float(s["release_late_max_ms"]) == pytest.approx(0.9)
    name, level, direction, values = flow_status_entry("odom", "uplink", flow)
    assert (name, level, direction) == ("link odom", 0, "uplink") and dict(values) == {k: str(v) for k, v in s.items()}


def test_delay_window_keeps_the_latest_samples():
    flow = FlowStatistics(window=10)
    for k in range(100):
        flow.on_sent()
        flow.on_delivered(float(k))
    assert flow.delivered == 100 and float(flow.summary()["delay_max_ms"]) == pytest.approx(99000.0)
    assert float(flow.summary()["delay_p50_ms"]) == pytest.approx(94500.0)     # of 90..99 s only
    assert "release_late_p50_ms" not in flow.summary()
