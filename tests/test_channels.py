"""Channel models: ideal pass-through and the netem-style delay/jitter/loss model."""

from __future__ import annotations

import numpy as np
import pytest

from network_emulator.channels import ChannelConfigError, IdealChannel, NetemChannel, NetemParams, make_channel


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
