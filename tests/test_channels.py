"""Channel models: ideal pass-through and the netem-style delay/jitter/loss model."""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from network_emulator.channels import ChannelConfigError, IdealChannel, NetemChannel, NetemParams
from network_emulator.factory import make_channel


def _run(channel, n=20000, period=0.01):
    sends = np.arange(n) * period
    out = [channel.transmit(t, 98) for t in sends]
    delivered = np.array([d is not None for d in out])
    delays = np.array([d - t for d, t in zip(out, sends) if d is not None])
    return delivered, delays, [d for d in out if d is not None]


def test_ideal_channel_is_pass_through():
    assert IdealChannel().transmit(1.25, 100) == 1.25


def test_switching_model_ignores_the_other_models_parameters():
    """An overlay file sets model: ideal but cannot remove the base file's netem values."""
    channel = make_channel({"model": "ideal", "delay_s": 0.005, "loss_probability": 0.5})
    assert isinstance(channel, IdealChannel)


def test_netem_delay_jitter_and_loss_statistics():
    delivered, delays, _ = _run(NetemChannel(NetemParams(delay_s=0.005, jitter_s=0.002,
                                                         loss_probability=0.02, seed=7)))
    assert 1 - delivered.mean() == pytest.approx(0.02, abs=0.004)     # 20000 draws: sd 0.001
    assert delays.min() >= 0.003 - 1e-12 and delays.max() <= 0.007 + 1e-12
    assert delays.mean() == pytest.approx(0.005, abs=1e-4)
    # Uniform on [3, 7] ms: standard deviation 4 ms / sqrt(12).
    assert delays.std() == pytest.approx(0.004 / np.sqrt(12), rel=0.05)


def test_netem_fifo_unless_reordering_allowed():
    params = dict(delay_s=0.02, jitter_s=0.02, seed=3)
    _, _, fifo = _run(NetemChannel(NetemParams(**params)), n=2000, period=0.001)
    _, _, free = _run(NetemChannel(NetemParams(**params, allow_reorder=True)), n=2000, period=0.001)
    assert all(b >= a for a, b in zip(fifo, fifo[1:]))
    assert any(b < a for a, b in zip(free, free[1:]))


def test_netem_same_seed_same_outcome_and_loss_independent_of_jitter():
    a = [NetemChannel(NetemParams(loss_probability=0.3, seed=11)).transmit(t * 0.05, 98) for t in range(500)]
    b = [NetemChannel(NetemParams(loss_probability=0.3, seed=11)).transmit(t * 0.05, 98) for t in range(500)]
    c = [NetemChannel(NetemParams(loss_probability=0.3, jitter_s=0.004, seed=11)).transmit(t * 0.05, 98)
         for t in range(500)]
    assert a == b
    assert [x is None for x in a] == [x is None for x in c]


@pytest.mark.parametrize("spec, message", [
    ({"model": "wifi"}, "unknown channel model 'wifi'"),
    ({"model": "netem", "delay_s": -0.001}, "delay_s must be finite and >= 0"),
    ({"model": "netem", "loss_probability": 1.5}, r"loss_probability must be in \[0, 1\]"),
    ({"model": "netem", "delay_s": 0.001, "jitter_s": 0.002}, "jitter_s must be in"),
    ({"model": "netem", "dealy_s": 0.001}, r"unknown netem channel parameter\(s\) \['dealy_s'\]"),
    ({"model": "ideal", "dealy_s": 0.001}, r"unknown ideal channel parameter\(s\) \['dealy_s'\]"),
])
def test_bad_channel_specs_are_refused_with_the_reason(spec, message):
    with pytest.raises(ChannelConfigError, match=message):
        make_channel(spec)


def _delays(params: NetemParams, n: int = 40000) -> np.ndarray:
    channel = NetemChannel(params)
    return np.array([channel.transmit(k * 0.01, 98) - k * 0.01 for k in range(n)])


@pytest.mark.parametrize("distribution", ["uniform", "normal", "pareto"])
def test_delay_distributions_have_the_configured_mean_and_spread(distribution):
    jitter = 0.002 if distribution == "uniform" else 0.001
    d = _delays(NetemParams(delay_s=0.010, jitter_s=jitter, delay_distribution=distribution, seed=5,
                            allow_reorder=True))
    expected_std = jitter / np.sqrt(3) if distribution == "uniform" else jitter
    assert d.mean() == pytest.approx(0.010, abs=3 * expected_std / np.sqrt(len(d)) + 2e-5)
    assert d.std() == pytest.approx(expected_std, rel=0.05 if distribution == "pareto" else 0.02)
    skew = ((d - d.mean()) ** 3).mean() / d.std() ** 3
    if distribution == "pareto":
        assert skew > 2.0 and d.min() >= 0.010 - 0.75 * jitter     # heavy right tail, short left one
    else:
        assert abs(skew) < 0.05


@pytest.mark.parametrize("distribution", ["uniform", "normal", "pareto"])
def test_delay_correlation_without_shrinking_the_spread(distribution):
    free = _delays(NetemParams(delay_s=0.010, jitter_s=0.001, delay_distribution=distribution, seed=5,
                               allow_reorder=True))
    corr = _delays(NetemParams(delay_s=0.010, jitter_s=0.001, delay_distribution=distribution, seed=5,
                               delay_correlation=0.8, allow_reorder=True))
    def rank_lag1(x):
        ranks = np.argsort(np.argsort(x))
        return np.corrcoef(ranks[:-1], ranks[1:])[0, 1]
    assert abs(rank_lag1(free)) < 0.02
    assert rank_lag1(corr) == pytest.approx(6 / np.pi * np.arcsin(0.8 / 2), abs=0.02)   # 0.786
    assert corr.std() == pytest.approx(free.std(), rel=0.1)


def test_gilbert_elliott_loss_rate_and_burst_length():
    p, r = 0.01, 0.25
    channel = NetemChannel(NetemParams(loss_model="gilbert_elliott", ge_p=p, ge_r=r, ge_loss_good=0.0,
                                       ge_loss_bad=1.0, seed=8))
    lost = np.array([channel.transmit(k * 0.01, 98) is None for k in range(200000)])
    assert lost.mean() == pytest.approx(p / (p + r), rel=0.05)                # about 3.8 %
    edges = np.flatnonzero(np.diff(np.concatenate(([0], lost.astype(int), [0]))))
    bursts = edges[1::2] - edges[::2]
    assert bursts.mean() == pytest.approx(1.0 / r, rel=0.05)                  # mean burst 4 packets
    bernoulli = NetemChannel(NetemParams(loss_probability=p / (p + r), seed=8))
    b = np.array([bernoulli.transmit(k * 0.01, 98) is None for k in range(200000)])
    edges_b = np.flatnonzero(np.diff(np.concatenate(([0], b.astype(int), [0]))))
    assert (edges_b[1::2] - edges_b[::2]).mean() < 1.1                        # independent losses


def test_rate_limit_serialises_packets_with_overhead():
    channel = NetemChannel(NetemParams(delay_s=0.002, rate_bps=1e6, overhead_bytes=27))
    deliveries = [channel.transmit(0.0, 98) for _ in range(5)]                # a burst at t = 0
    tx = (98 + 27) * 8 / 1e6                                                   # 1 ms per packet
    assert deliveries == pytest.approx([0.002 + (k + 1) * tx for k in range(5)])
    assert channel.transmit(1.0, 98) == pytest.approx(1.0 + tx + 0.002)         # idle link again


def test_scheduled_outages_lose_exactly_the_packets_inside():
    channel = NetemChannel(NetemParams(delay_s=0.001, outages_s=(1.0, 1.5, 3.0, 3.2)))
    sent = np.arange(0.0, 4.0, 0.05)
    lost = {round(t, 2) for t in sent if channel.transmit(t, 98) is None}
    assert lost == {round(t, 2) for t in sent if 1.0 <= t < 1.5 or 3.0 <= t < 3.2}


@pytest.mark.parametrize("spec, message", [
    ({"model": "netem", "delay_distribution": "lognormal"}, "delay_distribution must be one of"),
    ({"model": "netem", "loss_model": "markov"}, "loss_model must be one of"),
    ({"model": "netem", "loss_model": "gilbert_elliott", "ge_p": 1.2}, r"ge_p must be in \[0, 1\]"),
    ({"model": "netem", "delay_correlation": 1.0}, r"delay_correlation must be in \[0, 1\)"),
    ({"model": "netem", "outages_s": [2.0, 1.0]}, "start < end"),
    ({"model": "netem", "outages_s": [1.0]}, "pairs"),
    ({"model": "netem", "rate_bps": -5.0}, "must be >= 0"),
    ({"model": "netem", "duplicate_probability": 1.5}, r"duplicate_probability must be in \[0, 1\]"),
])
def test_bad_netem_controls_are_refused(spec, message):
    with pytest.raises(ChannelConfigError, match=message):
        make_channel(spec)


def test_duplication_delivers_a_second_copy_with_its_own_delay():
    from network_emulator.channels import deliveries
    channel = NetemChannel(NetemParams(delay_s=0.010, jitter_s=0.004, duplicate_probability=0.2,
                                       loss_probability=0.1, allow_reorder=True, seed=9))
    outcomes = [deliveries(channel, 0.01 * k, 100) for k in range(20000)]
    lost = sum(not o for o in outcomes) / len(outcomes)
    doubled = [o for o in outcomes if len(o) == 2]
    assert lost == pytest.approx(0.1, abs=0.01)
    assert len(doubled) / (len(outcomes) * 0.9) == pytest.approx(0.2, abs=0.015)
    assert all(len(o) <= 2 for o in outcomes)
    copy_delays = [o[1] - 0.01 * k for k, o in enumerate(outcomes) if len(o) == 2]
    assert statistics.mean(copy_delays) == pytest.approx(0.010, abs=3e-4)
    assert statistics.pstdev(copy_delays) == pytest.approx(0.004 / 3 ** 0.5, rel=0.08)   # uniform +/- 4 ms
    assert sum(a == b for a, b in doubled) == 0                                             # independent draws


def test_batch_counts_duplicates(repo):
    from excavator_batch.config import load_stack_config
    from excavator_batch.runner import BatchRun
    spec = {"model": "netem", "delay_s": 0.004, "duplicate_probability": 0.3, "seed": 3}
    config = load_stack_config([repo / "config" / "excavator.yaml"], {"network_emulator": {
        "uplink.channel.model": "netem", **{f"uplink.channel.{k}": v for k, v in spec.items()}}})
    result = BatchRun(config, waypoints=[(1.0, 0.0), (1.5, 0.5)]).run()
    odom = result.flows["odom"]
    assert result.status.state.value == "done"
    assert odom.duplicated == pytest.approx(0.3 * odom.sent, rel=0.25)
    assert odom.delivered == odom.sent - odom.dropped + odom.duplicated - odom.in_flight
