"""The real ns-3 as a network engine: it reproduces the packet-level reference, packet by packet."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from conftest import REFERENCE_TRACES
from network_emulator import ns3_engine, ns3_live, trace_cli
from network_emulator.channels import ChannelConfigError
from network_emulator.factory import make_channels, parameters
from network_emulator.traces import load_trace, read_trace_text

needs_ns3 = pytest.mark.skipif(not ns3_engine.available(), reason="ns-3 not installed: pip install '.[ns3]'")


def _overlay(tmp_path: Path, **channel: object) -> Path:
    lines = "".join(f"        {k}: {v}\n" for k, v in channel.items())
    path = tmp_path / "ns3.yaml"
    path.write_text("network_emulator:\n  ros__parameters:\n" + "".join(
        f"    {direction}:\n      channel:\n        model: ns3\n{lines}" for direction in ("uplink", "downlink")))
    return path


@needs_ns3
def test_the_engine_reproduces_the_reference_traces_packet_by_packet(tmp_path, capsys):
    # Mobile with fading, the hardest case (all 60 reference traces: bench/ns3_reference.py).
    stem = "mobile_ray_n3_arpstatic_r5.5_s{seed}"
    overlay = _overlay(tmp_path, data_rate_mbps=5.5, scenario="mobile", fading="rayleigh")
    out = tmp_path / (stem + ".csv")
    assert trace_cli.main(["record", "--params-file", str(overlay), "--seeds", "1-2", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "pooled:" in printed
    for seed in (1, 2):
        name = stem.format(seed=seed) + ".csv"
        ours = (tmp_path / name).read_text()
        assert ours == read_trace_text(REFERENCE_TRACES / f"{name}.gz"), f"{name} differs from the reference"
        assert len(load_trace(tmp_path / name).records) == 2400


def test_ns3_parameters_are_checked_before_anything_runs():
    with pytest.raises(ChannelConfigError, match="fixed_distance_m 300.0 does not fit the area"):
        parameters({"model": "ns3", "scenario": "fixed", "fixed_distance_m": 300.0})
    with pytest.raises(ChannelConfigError, match=r"ns-3's own MAC and DSR settings; \['retry_limit'\]"):
        parameters({"model": "ns3", "retry_limit": 4})
    with pytest.raises(ChannelConfigError, match="run number and must be >= 1"):
        parameters({"model": "ns3", "seed": 0})
    with pytest.raises(ChannelConfigError, match="unknown ns3 channel parameter"):
        parameters({"model": "ns3", "data_rate": 11})
    with pytest.raises(ChannelConfigError, match="one radio network for both directions"):
        make_channels({"model": "ns3"}, {"model": "ns3", "data_rate_mbps": 2.0})


def test_a_missing_ns3_is_refused_with_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(ns3_engine, "available", lambda: False)
    overlay = _overlay(tmp_path, data_rate_mbps=11.0)
    assert trace_cli.main(["record", "--params-file", str(overlay), "-o", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert "pip install '.[ns3]'" in err and not (tmp_path / "t.csv").exists()


def test_several_seeds_need_a_seed_placeholder(tmp_path, capsys):
    overlay = _overlay(tmp_path, data_rate_mbps=11.0)
    assert trace_cli.main(["record", "--params-file", str(overlay), "--seeds", "1-3", "-o", str(tmp_path / "t.csv")]) == 2
    assert "{seed}" in capsys.readouterr().err


@needs_ns3
def test_the_batch_runner_co_simulates_every_packet_through_ns3_deterministically():
    from excavator_batch.config import load_stack_config
    from excavator_batch.data_rates import manet_overrides
    from excavator_batch.runner import BatchRun, mission_done

    waypoints = [(1.5, 0.0), (2.5, 1.0)]
    overrides = manet_overrides(11.0, 1, "none", engine="ns3")
    for direction in ("uplink", "downlink"):      # one hop, 30 m, each message at its real size
        overrides["network_emulator"].update({f"{direction}.channel.scenario": "fixed",
                                              f"{direction}.channel.payload_bytes": 0})
    with ThreadPoolExecutor(2) as pool:           # two co-simulations side by side (each ns-3 is a process)
        first, second = pool.map(lambda _: BatchRun(load_stack_config(overrides=overrides), waypoints=waypoints).run(),
                                 range(2))
    assert mission_done(first), first.status
    assert first.position_errors_m == second.position_errors_m          # deterministic for a seed
    odom, cmd = first.flows["odom"], first.flows["cmd_vel"]
    assert odom.sent > 200 and odom.in_flight == 0 and cmd.delivered > 200
    # One 11 Mbps hop: an Odometry message (about 750 bytes) needs its air time (>= 0.7 ms with
    # the preamble, DIFS and backoff), and a clean link delivers it within a few milliseconds.
    delays = sorted(odom.delays_s())
    median = delays[len(delays) // 2]
    print(f"ns-3 co-simulation, one 11 Mbps hop: odom median {median * 1e3:.2f} ms, "
          f"max {delays[-1] * 1e3:.2f} ms, mean tracking error {first.mean_error_m * 1e3:.2f} mm")
    assert 0.7e-3 < median < 3e-3
    assert first.mean_error_m < 0.005


@needs_ns3
def test_the_machine_node_follows_the_base_in_ns3():
    # Two nodes 30 m apart, no relays, no fading: ns-3 carries every packet until the base drives
    # 60 m away (90 m, beyond the 79 m range), then none, and again once it is back.
    engine = ns3_engine.Ns3CoSimulation(ns3_engine.Ns3Params(
        scenario="fixed", nodes=2, fading="none", machine_follows_base=True, lost_after_s=1.0))
    fates: dict[str, list[bool]] = {"near": [], "far": [], "back": []}

    def reach(t_s: float) -> None:               # ns-3 stops at every delivery on the way
        while engine.now_s < t_s - 1e-9:
            engine.advance(t_s)
    try:
        t = 1.0
        for phase, x, seconds in (("near", 0.0, 2.0), ("far", -60.0, 2.0), ("back", 0.0, 20.0)):
            reach(t)
            engine.place_machine(t, x, 0.0)
            for _ in range(int(seconds / 0.05)):
                reach(t)
                engine.send(t, True, 700, lambda _, p=phase: fates[p].append(True), lambda p=phase: fates[p].append(False))
                t = round(t + 0.05, 9)
            t += 1.5
            reach(t)                             # every fate known (lost after 1 s)
        with pytest.raises(ns3_engine.Ns3Error, match="placed at"):
            engine.place_machine(t + 1.0, 0.0, 0.0)
    finally:
        engine.close()
    print({phase: f"{sum(f)} of {len(f)} delivered" for phase, f in fates.items()})
    assert all(fates["near"]) and len(fates["near"]) == 40
    assert not any(fates["far"]) and len(fates["far"]) == 40
    # DSR finds the route again with a later request of its discovery (its period doubles up to 10 s).
    assert fates["back"][-100:] == [True] * 100


@needs_ns3
def test_ns3_in_real_time_delivers_on_the_wall_clock_and_reports_its_lag():
    engine = ns3_live.Ns3RealTime(ns3_engine.Ns3Params(scenario="fixed", fading="none", data_rate_mbps=11.0))
    lock = threading.Lock()
    delays: list[float] = []
    lost: list[int] = []
    pump = threading.Thread(target=lambda: [None for _ in iter(lambda: engine.pump(lock), False)], daemon=True)
    pump.start()
    try:
        t0 = time.monotonic()
        for k in range(100):                       # both directions, 50 packets/s
            now = time.monotonic() - t0
            with lock:
                engine.send(now, k % 2 == 0, 700, lambda t, now=now: delays.append(t - now), lambda: lost.append(k))
            time.sleep(0.02)
        time.sleep(0.5)
        with lock:
            lag = engine.take_lag()
            assert engine.in_flight == 0
        # A big datagram is lost, as on a real network, without reaching ns-3.
        engine.send(0.0, True, 70_000, lambda t: delays.append(t), lambda: lost.append(-1))
    finally:
        engine.close()
    pump.join(timeout=5)
    median = sorted(delays)[len(delays) // 2]
    print(f"ns-3 in real time, one 11 Mbps hop, 700 bytes: wall delay median {median * 1e3:.2f} ms, "
          f"max {max(delays) * 1e3:.2f} ms; lag {lag}")
    assert len(delays) == 100 and lost == [-1]
    assert 0.6e-3 < median < 10e-3                   # the air time, plus the hand-over to ns-3 and back
    assert set(lag) == {"p50", "p99", "max"} and 0.0 <= lag["p50"] < 50.0
    assert not pump.is_alive() and engine.stopped is not None and not engine.pump()


def test_an_ns3_engine_that_cannot_start_is_refused_with_its_reason(monkeypatch):
    monkeypatch.setattr(ns3_live, "require_ns3", lambda: None)
    monkeypatch.setattr(ns3_live.sys, "executable", "/bin/false")
    with pytest.raises(ns3_engine.Ns3Error, match=r"did not start \(exit 1\)"):
        ns3_live.Ns3RealTime(ns3_engine.Ns3Params())


@needs_ns3
def test_the_recorded_movements_are_the_engines():
    """tests/data keeps ns-3's node movements of the reference runs for the fast model's tests and
    the sweeps on both engines, recorded past the missions' 600 s limit; the engine records them
    again, identical (mobility draws from streams of its own)."""
    from network_emulator.manet import read_recording
    kept, until_s = read_recording(Path(__file__).with_name("data") / "ns3-movements"
                                   / "fading-rayleigh_scenario-mobile_s2.json")
    assert until_s > 600.0
    params = ns3_engine.Ns3Params(fading="rayleigh", seed=2)
    assert [list(course) for course in ns3_engine.simulate_movements(params, until_s=until_s)] == \
        [list(course) for course in kept]


def _one_hop(data_rate_mbps: float, access_categories: bool) -> ns3_engine.Ns3Params:
    return ns3_engine.Ns3Params(data_rate_mbps=data_rate_mbps, scenario="fixed", fixed_distance_m=30.0, nodes=2,
                                payload_bytes=0, fading="none", access_categories=access_categories)


def _co_simulate(params: ns3_engine.Ns3Params, packets: list[tuple[float, int, str]], tail_s: float = 1.0):
    """Send ``packets`` (time [s], size [bytes], class; in time order) from the machine through a
    co-simulation of ``params``: each packet's delay [s] (None: not delivered within ``tail_s`` of
    the last send) and every node's MAC queue counts."""
    sim = ns3_engine.Ns3CoSimulation(params)
    delays: list[float | None] = [None] * len(packets)
    try:
        for k, (t, size, cls) in enumerate(packets):
            while sim.now_s < t - 1e-9:       # ns-3 keeps time in whole nanoseconds
                sim.advance(t)
            sent = sim.now_s
            sim.send(sent, True, size, lambda arrival, k=k, sent=sent: delays.__setitem__(k, arrival - sent),
                     lambda: None, cls)
        end = packets[-1][0] + tail_s
        while sim.now_s < end - 1e-9:
            sim.advance(end)
        return delays, sim.enqueued()
    finally:
        sim.close()


@needs_ns3
def test_the_engine_puts_each_class_in_its_access_category():
    """The co-simulation's QoS MAC: a packet of each traffic class goes to its 802.11e access category
    at the sending node (asserted from every node's MAC queue counters); without access categories
    everything goes to the one DCF queue."""
    classes = ("control", "state", "status", "video")
    packets = [(1.0 + k * 0.01, 300, classes[k % 4]) for k in range(40)]
    counts = {}
    for qos in (True, False):
        delays, counts[qos] = _co_simulate(_one_hop(11.0, qos), packets, tail_s=0.5)
        assert all(d is not None for d in delays)
    qos, dcf = counts[True], counts[False]
    assert (qos["VO"], qos["VI"], qos["BK"]) == (10, 10, 10) and qos["BE"] >= 10 and qos["DCF"] == 0, qos
    assert dcf["DCF"] >= 40 and dcf["VO"] == dcf["VI"] == dcf["BK"] == dcf["BE"] == 0, dcf


@needs_ns3
def test_the_engine_names_the_dsr_option_of_every_other_frame():
    """The events' other frames carry the type of their first DSR option, read after DSR's 8-byte
    fixed header: the broadcasts are route requests (1); the unicasts replies (2), errors (3) or
    acknowledgements (32). (The recorder read the destination id's low byte before.)"""
    run = ns3_engine.simulate(ns3_engine.Ns3Params(data_rate_mbps=1.0, fading="rayleigh", seed=1), packets=300,
                              events=True)
    other = [(int(option), peer) for option, size, kind, _, _, peer in run.events if kind == 4 and size > 14]
    unicast = {option for option, peer in other if peer != -1}
    assert {option for option, peer in other if peer == -1} == {1}
    assert unicast and unicast <= {2, 3, 32}, unicast
