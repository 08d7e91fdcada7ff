"""Trace channels: exact replay of reference traces, recording from any model, bad traces refused."""

from __future__ import annotations

import hashlib

import pytest

from conftest import REFERENCE_TRACES
from excavator_base_control.mission import Workspace
from excavator_base_control.position_controller import MissionState
from excavator_batch.config import load_stack_config
from excavator_batch.runner import BatchRun
from network_emulator.channels import NetemChannel, NetemParams
from network_emulator.factory import make_channel
from network_emulator.traces import TraceError, load_trace, read_trace_text, record_trace, write_trace
from operator_console.mission import load_mission


@pytest.fixture
def reference():
    return REFERENCE_TRACES


def test_the_reference_traces_are_the_ones_ns3_wrote():
    digests = dict(line.split()[::-1] for line in (REFERENCE_TRACES / "SHA256SUMS").read_text().splitlines())
    assert len(digests) == 60
    for name, digest in digests.items():
        text = read_trace_text(REFERENCE_TRACES / f"{name}.gz")
        assert hashlib.sha256(text.encode()).hexdigest() == digest, name


@pytest.mark.parametrize("name", ["mobile_ray_n3_arpstatic_r11_s1", "mobile_ld_n3_arpstatic_r2_s3",
                                  "fixed30_ray_n3_arpstatic_r1_s2"])
def test_replay_reproduces_a_reference_trace_exactly(reference, name):
    path = reference / f"{name}.csv.gz"
    trace = load_trace(path)
    up = make_channel({"model": "trace", "trace_file": str(path), "flow": "state", "loop": False})
    down = make_channel({"model": "trace", "trace_file": str(path), "flow": "control", "loop": False})
    for r in trace.records:                      # the reference protocol, packet by packet
        arrived = up.transmit(r.state_send, 98)
        assert (arrived is None) == (r.state_recv is None)
        if arrived is None:
            assert r.ctrl_send is None
            continue
        assert arrived == pytest.approx(r.state_recv, abs=1e-12)
        answered = down.transmit(arrived, 98)
        assert (answered is None) == (r.ctrl_recv is None)
        if answered is not None:
            assert answered == pytest.approx(r.ctrl_recv, abs=1e-12)


def test_record_then_replay_is_the_same_network(tmp_path):
    def netem(seed):
        return NetemChannel(NetemParams(delay_s=0.004, jitter_s=0.002, loss_probability=0.1, seed=seed))
    original = record_trace(netem(1), netem(2), packets=500)
    write_trace(original, tmp_path / "t.csv")
    replayed = record_trace(make_channel({"model": "trace", "trace_file": str(tmp_path / "t.csv"), "flow": "state"}),
                            make_channel({"model": "trace", "trace_file": str(tmp_path / "t.csv"), "flow": "control"}),
                            packets=500)
    for a, b in zip(original.records, replayed.records):
        for field in ("state_recv", "ctrl_send", "ctrl_recv"):
            x, y = getattr(a, field), getattr(b, field)
            assert (x is None) == (y is None) and (x is None or abs(x - y) < 1e-9)
    assert sum(r.state_recv is None for r in original.records) > 20


def test_trace_loops_or_loses_after_its_end(tmp_path):
    write_trace(record_trace(make_channel({"model": "ideal"}), make_channel({"model": "ideal"}), packets=3),
                tmp_path / "t.csv")
    looping = make_channel({"model": "trace", "trace_file": str(tmp_path / "t.csv")})
    once = make_channel({"model": "trace", "trace_file": str(tmp_path / "t.csv"), "loop": False})
    assert [looping.transmit(t, 1) for t in range(5)] == [0, 1, 2, 3, 4]
    assert [once.transmit(t, 1) for t in range(5)] == [0, 1, 2, None, None]


def test_base_mission_over_a_reference_trace(repo, reference):
    path = str(reference / "fixed30_ray_n3_arpstatic_r11_s1.csv.gz")
    config = load_stack_config([repo / "config" / "excavator.yaml"], {"network_emulator": {
        "uplink.topics": ["odom"], "downlink.topics": ["cmd_vel"],
        "uplink.channel.model": "trace", "uplink.channel.trace_file": path, "uplink.channel.flow": "state",
        "downlink.channel.model": "trace", "downlink.channel.trace_file": path, "downlink.channel.flow": "control"}})
    waypoints = load_mission(repo / "config" / "missions" / "short.yaml", Workspace()).waypoints
    result = BatchRun(config, waypoints=waypoints).run()
    assert result.status.state is MissionState.DONE and result.mean_error_m < 0.005


@pytest.mark.parametrize("body, message", [
    ("", "expected a header"),
    ("seq,a,b\n", "expected a header"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n", "no packets"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n0,1.0,x,1.0,1.1\n", ":2: state_recv = 'x' is not a number"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n0,1.0,0.9,0.9,1.0\n", "is before state_send"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n0,1.0,-1,-1,1.2\n", "never sent"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n1,1.0,1.1,1.1,1.2\n1,1.05,1.1,1.1,1.2\n",
     ":3: seq 1 does not follow 1"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n0,1.0,-2,1.1,1.2\n", "must be a time >= 0 s or -1"),
    ("seq,state_send,state_recv,ctrl_send,ctrl_recv\n0,1.0,1.1\n", "expected at least 5 columns"),
])
def test_malformed_traces_are_refused_naming_the_line(tmp_path, body, message):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(TraceError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_trace(path)


def test_trace_channel_spec_errors(tmp_path):
    with pytest.raises(TraceError, match="cannot read trace"):
        make_channel({"model": "trace", "trace_file": str(tmp_path / "missing.csv")})
    with pytest.raises(TraceError, match="flow must be 'state'"):
        make_channel({"model": "trace", "trace_file": str(tmp_path / "x.csv"), "flow": "sideways"})
    with pytest.raises(Exception, match="needs trace_file"):
        make_channel({"model": "trace"})
