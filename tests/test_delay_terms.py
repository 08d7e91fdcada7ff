"""The delay breakdown: a packet's one-way delay split into route, queue, access, retry, air,
relay and maintenance from its MAC and PHY events, for the fast model and for ns-3's events."""

from __future__ import annotations

import math

import pytest

from network_emulator.delay_terms import (
    EVENT_DECODED,
    EVENT_OTHER_FRAME,
    LOSSES,
    OTHER_FRAMES,
    OVERLAPS,
    TERMS,
    Airtime,
    fast_terms,
    frame_airtime_s,
    ns3_terms,
    packet_terms,
    reception_probability,
    reference_frame_bytes,
    shared_air,
    term_figures,
    where_lost,
)
from network_emulator.manet import ManetChannel, ManetNetwork, ManetParams
from network_emulator.manet_core import DIFS_S, EVENT_ATTEMPT, EVENT_DROPPED, EVENT_QUEUED, EVENT_RECEIVED
from network_emulator.traces import record_trace

NOBODY = Airtime([])


def named(terms: tuple[float, ...]) -> dict[str, float]:
    return {name: pytest.approx(value, abs=1e-12) for name, value in zip(TERMS, terms, strict=True)}


def test_two_hops_with_a_route_search_and_a_retry():
    events = [(EVENT_QUEUED, 0, 1.010, -1), (EVENT_ATTEMPT, 0, 1.012, 2), (EVENT_ATTEMPT, 0, 1.015, 2),
              (EVENT_RECEIVED, 2, 1.0167, -1), (EVENT_QUEUED, 2, 1.0168, -1), (EVENT_ATTEMPT, 2, 1.0171, 1),
              (EVENT_RECEIVED, 1, 1.0188, -1), (EVENT_RECEIVED, 1, 1.0300, -1)]
    got = packet_terms(1.0, events, 1, NOBODY)
    assert got is not None
    assert got.hops == 2
    assert got.delay_s == pytest.approx(0.0188)
    assert named(got.terms) == {"route": 0.010, "queue": 0.0, "access": 0.002 + 0.0003, "retry": 0.003,
                                "air": 0.0017 + 0.0017, "relay": 0.0001, "maintenance": 0.0}
    assert sum(got.terms) == pytest.approx(got.delay_s)


def test_waiting_behind_the_nodes_own_frames_is_queue_the_rest_access():
    """Node 0 began another frame 1 ms after this one was queued; it lasted 2 ms."""
    airtime = Airtime([(0, 1.001, 1.003), (3, 1.0005, 1.004)])     # node 3's frame is not node 0's queue
    events = [(EVENT_QUEUED, 0, 1.0, -1), (EVENT_ATTEMPT, 0, 1.0035, 1), (EVENT_RECEIVED, 1, 1.005, -1)]
    got = packet_terms(1.0, events, 1, airtime)
    assert got is not None
    assert named(got.terms)["queue"] == pytest.approx(0.003)
    assert named(got.terms)["access"] == pytest.approx(0.0005)
    # its own attempts are not something it waits behind
    own = Airtime([(0, 1.0035, 1.005)])
    again = packet_terms(1.0, events, 1, own)
    assert again is not None and again.terms[TERMS.index("queue")] == 0.0


def test_after_the_mac_gives_up_dsr_resending_is_maintenance():
    events = [(EVENT_QUEUED, 0, 1.0, -1), (EVENT_ATTEMPT, 0, 1.0001, 1), (EVENT_ATTEMPT, 0, 1.003, 1),
              (EVENT_QUEUED, 0, 1.5, -1), (EVENT_ATTEMPT, 0, 1.5001, 1), (EVENT_RECEIVED, 1, 1.5018, -1)]
    got = packet_terms(1.0, events, 1, NOBODY)
    assert got is not None
    terms = dict(zip(TERMS, got.terms, strict=True))
    assert terms["maintenance"] == pytest.approx(1.5001 - 1.003)
    assert terms["retry"] == pytest.approx(0.0029)
    assert sum(got.terms) == pytest.approx(got.delay_s)
    dropped = [(EVENT_QUEUED, 0, 1.0, -1), (EVENT_DROPPED, 0, 1.5, -1), (EVENT_QUEUED, 0, 2.0, -1),
               (EVENT_ATTEMPT, 0, 2.0001, 1), (EVENT_RECEIVED, 1, 2.0018, -1)]
    got = packet_terms(1.0, dropped, 1, NOBODY)
    assert got is not None and got.terms[TERMS.index("maintenance")] == pytest.approx(1.0001)


def test_a_packet_that_never_reached_the_destination_has_no_terms_but_a_place_of_loss():
    events = [(EVENT_QUEUED, 0, 1.0, -1), (EVENT_ATTEMPT, 0, 1.0001, 2), (EVENT_RECEIVED, 2, 1.0018, -1)]
    assert packet_terms(1.0, events, 1, NOBODY) is None
    assert LOSSES[where_lost(events, 0, 1)] == "at a relay"
    assert LOSSES[where_lost(events[:2], 0, 1)] == "at the source"
    assert LOSSES[where_lost([], 0, 1)] == "never at a MAC"
    assert where_lost([*events, (EVENT_RECEIVED, 1, 1.01, -1)], 0, 1) is None
    assert term_figures([]).packets == 0


def test_a_packet_later_than_the_traces_allow_is_lost_too_late_not_delivered():
    """As the traces' figures count it: a packet that reaches the destination more than 3 s after
    it was sent (e.g. held in DSR's send buffer through an outage) adds nothing to the terms."""
    late = [(0, 0, EVENT_QUEUED, 0, 31.0, -1), (0, 0, EVENT_ATTEMPT, 0, 31.0001, 1), (0, 0, EVENT_RECEIVED, 1, 31.0018, -1),
            (1, 0, EVENT_QUEUED, 0, 1.05, -1), (1, 0, EVENT_ATTEMPT, 0, 1.0501, 1), (1, 0, EVENT_RECEIVED, 1, 1.0518, -1)]
    run = ns3_terms(late, [1.0, 1.05], 11e6)
    assert [round(p.delay_s, 4) for p in run.delivered] == [0.0018]
    assert run.lost == [0, 0, 0, 1] and LOSSES[3] == "too late"
    assert ns3_terms(late, [1.0, 1.05], 11e6, lost_after_s=40.0).lost == [0, 0, 0, 0]


def test_one_clean_hop_in_the_fast_model_is_difs_and_air_time():
    network = ManetNetwork(ManetParams(scenario="fixed", fixed_distance_m=30.0, fading="none", data_rate_mbps=1.0))
    run = fast_terms(network, packets=50)
    got = run.delivered
    assert len(got) == 50 and run.lost == [0, 0, 0, 0]
    assert got[0].terms[TERMS.index("route")] > 0.0                # the first one waits for route discovery
    air = frame_airtime_s(reference_frame_bytes(hops=1), 1e6)
    for packet in got[1:]:
        terms = dict(zip(TERMS, packet.terms, strict=True))
        assert packet.hops == 1
        assert terms["access"] == pytest.approx(DIFS_S, abs=1e-9)
        assert terms["air"] == pytest.approx(air, abs=1e-6)          # and 30 m of propagation
        assert terms["route"] == terms["retry"] == terms["queue"] == 0.0


def test_fast_model_terms_add_up_to_the_delays_of_its_trace():
    """Mobile with fading: every delivered state packet's terms sum to its delay, and the delays are
    those the same network gives without keeping events (keeping them changes nothing)."""
    params = ManetParams(data_rate_mbps=2.0, fading="rayleigh", seed=5)
    run = fast_terms(ManetNetwork(params), packets=600)
    got = run.delivered
    trace = record_trace(*(lambda n: (ManetChannel(n, 0, 1), ManetChannel(n, 1, 0)))(ManetNetwork(params)),
                         packets=600)
    delivered = [r.state_recv - r.state_send for r in trace.records if r.state_recv is not None]
    assert [p.delay_s for p in got] == pytest.approx(delivered, abs=1e-12)
    for packet in got:
        assert sum(packet.terms) == pytest.approx(packet.delay_s, abs=1e-9)
    assert sum(run.lost) == 600 - len(delivered)
    figures = term_figures([run])
    assert figures.hops > 1.0                                        # relays carry some
    assert figures.mean_ms[TERMS.index("retry")] > 0.0               # fading makes retries


def test_ns3_events_name_the_state_packets_and_the_other_frames():
    """ns-3's events as the engine reports them: a state packet over two hops, its answer (ignored:
    only the state packets' terms), a route reply of node 2 queued ahead of it, an ACK."""
    events = [(0, 0, EVENT_QUEUED, 0, 1.0, -1), (0, 0, EVENT_ATTEMPT, 0, 1.0001, 2),
              (-1, 14, 4, 2, 1.0019, 0),                              # node 2's ACK: part of the exchange
              (0, 0, EVENT_RECEIVED, 2, 1.0018, -1), (0, 0, EVENT_QUEUED, 2, 1.0018, -1),
              (2, 80, 4, 2, 1.0025, 0),                               # node 2's route reply, 80 bytes at 11 Mbps
              (0, 0, 5, 3, 1.0036, 2),                                # node 3 overhears it: a PHY's decode
              (0, 0, EVENT_ATTEMPT, 2, 1.0040, 1), (0, 0, 5, 1, 1.0045, 1), (0, 0, EVENT_RECEIVED, 1, 1.0045, -1),
              (0, 1, EVENT_QUEUED, 1, 1.0045, -1)]
    run = ns3_terms(events, [1.0, 1.05, 1.1], 11e6)
    got = run.delivered
    assert len(got) == 1
    assert run.lost == [2, 0, 0, 0]                                  # the other two never reached a MAC
    terms = dict(zip(TERMS, got[0].terms, strict=True))
    behind = 1.0025 + frame_airtime_s(80, 11e6) - 1.0018
    assert terms["queue"] == pytest.approx(behind)
    assert terms["access"] == pytest.approx(1.0040 - 1.0018 - behind + 0.0001)
    assert got[0].hops == 2
    assert terms["air"] == pytest.approx(0.0017 + 0.0005) and terms["retry"] == 0.0


def test_shared_air_classes_each_attempt_by_what_else_is_on_the_air():
    """Three attempts over 60 m hops in ns-3's event form (seq, answer, kind, node, t, peer): one
    alone and decoded; one met by another packet's frame from a third node and lost; one sent while
    its addressee already forwards the same packet (its ACK lost) and lost, the next hop's ACK on
    the air too. The 30 m hops (node 3 to 4, node 2 to 1) each meet another node's frame."""
    params = ManetParams(data_rate_mbps=1.0, fading="rayleigh", payload_bytes=98)
    places = {0: (0.0, 0.0), 2: (60.0, 0.0), 5: (120.0, 0.0), 1: (90.0, 0.0), 3: (60.0, 60.0), 4: (60.0, 30.0)}
    air = frame_airtime_s(reference_frame_bytes(98, 2), 1e6)     # both packets go two hops
    events = [
        (0, 0, EVENT_ATTEMPT, 0, 1.000, 2), (0, 0, EVENT_DECODED, 2, 1.000 + air, 2),       # alone, decoded
        (0, 0, EVENT_ATTEMPT, 2, 1.100, 5),                                                 # met by node 3's
        (7, 0, EVENT_ATTEMPT, 3, 1.0995, 4),
        (1, 0, EVENT_ATTEMPT, 2, 1.1995, 1), (1, 0, EVENT_DECODED, 1, 1.1995 + air, 1),     # node 2 sends it on
        (-1, 14, EVENT_OTHER_FRAME, 1, 1.1995 + air + 10e-6, 2),                            # node 1's ACK
        (1, 0, EVENT_ATTEMPT, 0, 1.200, 2),                                                 # node 0 retries
    ]
    got = shared_air(events, lambda node, t: places[node], params)
    assert got.attempts == (1, 1, 1)
    assert got.decoded == (1, 0, 0)
    p60 = reception_probability(params, 60.0)
    assert got.expected == pytest.approx((p60, p60, p60))
    assert dict(zip(OTHER_FRAMES, got.met, strict=True)) == {"the same round trip's": 1, "another packet's": 1,
                                                              "an ACK": 1, "DSR's own": 0}
    assert len(OVERLAPS) == len(got.attempts)
    assert shared_air(events, lambda node, t: places[node], params, span_m=(20.0, 40.0)).attempts == (0, 2, 0)


def test_reception_probability_is_the_models_radio():
    """Without fading the threshold decides (about 79 m at 15 dBm and -82 dBm); with Rayleigh fading
    the chance is exp(-needed/mean power), Nakagami with m = 1 the same."""
    plain = ManetParams(fading="none")
    assert reception_probability(plain, 78.0) == 1.0 and reception_probability(plain, 80.0) == 0.0
    rayleigh = ManetParams(fading="rayleigh")
    mean_dbm = 15.0 - 40.05 - 30.0 * math.log10(60.0)
    assert reception_probability(rayleigh, 60.0) == pytest.approx(math.exp(-10 ** ((-82.0 - mean_dbm) / 10)))
    assert reception_probability(ManetParams(fading="nakagami", nakagami_m=1.0), 60.0) == \
        pytest.approx(reception_probability(rayleigh, 60.0))
    assert reception_probability(ManetParams(fading="nakagami", nakagami_m=3.0), 40.0) > \
        reception_probability(rayleigh, 40.0)
