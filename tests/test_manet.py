"""The 802.11b/DSR MANET channel model against the packet-level reference figures of the paper's
scenario (the ns-3 runs in tests/data/ns3-traces), plus its mechanics and its input checks."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from conftest import REFERENCE_TRACES
from excavator_batch.data_rates import manet_overrides, run_rates, table
from network_emulator.channels import ChannelConfigError
from network_emulator.factory import make_channel, make_channels
from network_emulator.manet import (
    CONTROLLER,
    MACHINE,
    ManetChannel,
    ManetNetwork,
    ManetParams,
    Movements,
    RandomWaypoint,
    Track,
    paper_scenario,
    read_movements,
    read_recording,
    write_movements,
)
from network_emulator.manet_core import DIFS_S, EVENT_ATTEMPT, EVENT_QUEUED, EVENT_RECEIVED, PLCP_S, SIFS_S
from network_emulator.traces import load_trace, record_trace, trace_figures

SEEDS = range(1, 6)
# The reference table (5 seeds pooled): state one-way (min, median) [ms], round-trip min [ms],
# round-trip loss [%].
REFERENCE = {
    ("mobile", "rayleigh", 1.0): ((1.70, 4.16), 3.71, 23.2),
    ("mobile", "rayleigh", 2.0): ((0.97, 3.20), 2.20, 9.9),
    ("mobile", "rayleigh", 5.5): ((0.51, 2.26), 1.24, 11.5),
    ("mobile", "rayleigh", 11.0): ((0.37, 1.57), 0.96, 28.7),
    ("mobile", "none", 1.0): ((1.70, 3.77), 3.71, 1.7),
    ("mobile", "none", 2.0): ((0.97, 2.23), 2.20, 1.6),
    ("mobile", "none", 5.5): ((0.51, 1.25), 1.24, 1.6),
    ("mobile", "none", 11.0): ((0.38, 0.97), 0.96, 1.6),
    ("fixed", "rayleigh", 1.0): ((1.70, 1.70), 3.71, 0.0),
    ("fixed", "rayleigh", 11.0): ((0.38, 0.38), 0.96, 0.0),
}
REFERENCE_NO_FADING_P95 = {1.0: 5.91, 2.0: 3.52, 5.5: 2.00, 11.0: 1.57}   # state one-way p95 [ms], mobile


MOVEMENTS = Path(__file__).with_name("data") / "ns3-movements"


def ns3_movements(scenario: str, fading: str, seed: int) -> Movements:
    """ns-3's node movements of the reference runs (``ns3_engine.simulate_movements``; the
    reference's seeds, kept in tests/data so that these tests need neither ns-3 nor the traces)."""
    where = "_fixed_distance_m-30.0" if scenario == "fixed" else ""
    return read_movements(MOVEMENTS / f"fading-{fading}{where}_scenario-{scenario}_s{seed}.json")


def scenario_figures(scenario: str, fading: str, rate: float):
    """The reference protocol over the fast model, its nodes moving as in the reference runs."""
    traces = []
    for seed in SEEDS:
        network = ManetNetwork(paper_scenario(rate, fading=fading, scenario=scenario, seed=seed),
                               ns3_movements(scenario, fading, seed))
        traces.append(record_trace(ManetChannel(network, 0, 1), ManetChannel(network, 1, 0), packets=2400))
    return trace_figures(traces)


@pytest.fixture(scope="module")
def figures():
    return {key: scenario_figures(*key) for key in REFERENCE}


@pytest.mark.parametrize("key", list(REFERENCE), ids=lambda k: "-".join(map(str, k)))
def test_per_hop_delay_floor_matches_the_reference_within_15_percent(figures, key):
    (state_min, _), round_trip_min, _ = REFERENCE[key]
    got = figures[key]
    assert got.state_ms[0] == pytest.approx(state_min, rel=0.15)
    # the answer defers to the ACK the controller's radio is still sending: the round trip floor
    assert got.round_trip_ms[0] == pytest.approx(round_trip_min, rel=0.15)


@pytest.mark.parametrize("rate", [1.0, 11.0])
def test_one_hop_fixed30_median_matches_the_reference_and_loses_nothing(figures, rate):
    got = figures[("fixed", "rayleigh", rate)]
    assert got.state_ms[1] == pytest.approx(REFERENCE[("fixed", "rayleigh", rate)][0][1], rel=0.15)
    assert got.round_trip_loss_pct == 0.0
    assert got.state_ms[3] < 3 * got.state_ms[1] + 3.0       # fading retries: a short tail, no outage


@pytest.mark.parametrize("rate", [1.0, 2.0, 5.5, 11.0])
def test_round_trip_loss_without_fading_within_a_factor_of_two(figures, rate):
    reference = REFERENCE[("mobile", "none", rate)][2]
    assert reference / 2 <= figures[("mobile", "none", rate)].round_trip_loss_pct <= 2 * reference


@pytest.mark.parametrize("rate", [1.0, 11.0])
def test_fading_makes_the_tail(figures, rate):
    """Route repairs and retries far above the floor (the loss with fading against ns-3's is in
    tests/test_manet_calibration.py, over ten seeds: five decide little where a run may lose its
    route for good)."""
    got = figures[("mobile", "rayleigh", rate)]
    assert got.state_ms[2] > 5 * got.state_ms[0]


@pytest.mark.parametrize("rate", [1.0, 2.0, 5.5, 11.0])
def test_without_fading_the_median_and_p95_match_the_reference(figures, rate):
    """On the reference runs' own node movements the routes are the reference's: the state
    one-way median and p95 within 2 % (the reference's p95 [ms] in the comment)."""
    got = figures[("mobile", "none", rate)]
    assert got.state_ms[1] == pytest.approx(REFERENCE[("mobile", "none", rate)][0][1], rel=0.02)
    assert got.state_ms[2] == pytest.approx(REFERENCE_NO_FADING_P95[rate], rel=0.02)


def test_the_data_rate_sets_the_floor_but_barely_changes_loss(figures):
    floors = [figures[("mobile", "none", r)].state_ms[0] for r in (1.0, 2.0, 5.5, 11.0)]
    assert floors == sorted(floors, reverse=True)
    losses = [figures[("mobile", "none", r)].round_trip_loss_pct for r in (1.0, 2.0, 5.5, 11.0)]
    assert max(losses) - min(losses) < 1.5


def test_floor_is_difs_preamble_and_frame():
    network = ManetNetwork(paper_scenario(1.0, fading="none", scenario="fixed"))
    sent = 10.0
    arrived = network.send(0, 1, sent, 98)
    frame_bytes = 98 + 28 + 8 + 28 + 12 + 4 * 2          # UDP/IP, LLC, MAC, DSR with a two-address route
    expected = DIFS_S + PLCP_S + frame_bytes * 8 / 1e6
    # the first packet needs a route: discovery first, then the packet
    later = network.send(0, 1, sent + 1.0, 98)
    assert arrived is not None and arrived > sent + expected
    assert later - (sent + 1.0) == pytest.approx(expected, abs=1e-6)
    answer = network.send(1, 0, later, 98)
    assert answer - later == pytest.approx(SIFS_S + PLCP_S + 14 * 8 / 1e6 + expected, abs=1e-6)


def test_a_packet_handed_down_while_the_last_one_is_held_is_lost_as_in_ns3():
    """ns-3's DSR hands a packet to the MAC only once its previous one for that next hop has
    reached it: a second packet 1 ms after a first that needs 1.7 ms of air time is lost; one that
    comes after the first arrived goes through. Without the hold both arrive, the second queued
    behind the first."""
    def two(hold: bool, gap_s: float) -> tuple[float | None, float | None]:
        network = ManetNetwork(dataclasses.replace(paper_scenario(1.0, fading="none", scenario="fixed"),
                                                   hold_until_received=hold))
        network.send(0, 1, 5.0, 98)                      # the route, found once
        return network.send(0, 1, 10.0, 98), network.send(0, 1, 10.0 + gap_s, 98)
    first, second = two(True, 0.001)
    assert first is not None and second is None
    first, second = two(True, 0.002)
    assert first is not None and second is not None and second > first
    first, second = two(False, 0.001)
    assert first is not None and second is not None and second - first == pytest.approx(
        SIFS_S + PLCP_S + 14 * 8 / 1e6 + first - 10.0, abs=1e-6)     # the first's ACK, then DIFS and air time


def test_a_frame_waits_until_its_nodes_mac_is_done_with_the_one_before():
    """802.11 keeps one queue per node: a packet handed to a MAC that is still retrying an earlier
    one goes on the air once that one is acknowledged or given up, not in the back-off gap between
    two of its attempts, though the medium is idle then."""
    params = dataclasses.replace(paper_scenario(1.0, fading="rayleigh", scenario="fixed"), nodes=2,
                                 fixed_distance_m=55.0, hold_until_received=False)

    def attempts(events):
        return [t for kind, node, t, _ in events if kind == EVENT_ATTEMPT and node == 0]

    def run(upto: int, second_at: float | None = None) -> tuple[list[float], list[float]]:
        network = ManetNetwork(params)
        network.keep_events()
        for k in range(upto + 1):
            network.send(0, 1, 5.0 + 0.05 * k, 98)
        first = attempts(network.last_events())
        if second_at is None:
            return first, []
        network.send(0, 1, second_at, 98)
        return first, attempts(network.last_events())

    frame_s = PLCP_S + (98 + 28 + 8 + 28 + 12 + 4 * 2) * 8 / 1e6
    searched = ManetNetwork(params)
    searched.keep_events()
    for k in range(400):                  # a packet with a retry after a long back-off
        searched.send(0, 1, 5.0 + 0.05 * k, 98)
        tries = attempts(searched.last_events())
        gaps = [i for i in range(len(tries) - 1) if tries[i + 1] - tries[i] > frame_s + 2e-3]
        if gaps:
            break
    else:
        pytest.fail("no packet with a long back-off before a retry in 400")
    handed = tries[gaps[0]] + frame_s + 1e-3             # the medium is idle until the retry
    first, second = run(k, handed)
    assert first == tries and second
    assert second[0] > first[-1] + frame_s, (first, second)


def test_dsr_sends_a_hop_again_only_when_the_next_hop_never_got_it():
    """Route maintenance as ns-3's DSR: when the MAC gives up on a hop (every one of its 7
    attempts without an ACK), the hop goes down again after the maintenance timeout (100 ms) only
    if the next hop never received the frame; one whose frame got through though every ACK was
    lost is not sent again, and the link stays in use (the next packet goes straight to the MAC
    without a route discovery). One hop at 70 m with Rayleigh fading: about half the frames and
    half the ACKs are lost, so both cases come up."""
    params = dataclasses.replace(paper_scenario(11.0, fading="rayleigh", scenario="fixed"), nodes=2,
                                 fixed_distance_m=70.0)
    network = ManetNetwork(params)
    network.keep_events()
    cases = {"got it": 0, "never got it": 0}
    t = 5.0
    for _ in range(4000):
        t += 0.05
        network.send(0, 1, t, 98)
        events = network.last_events()
        handed = [e_t for kind, node, e_t, _ in events if kind == EVENT_QUEUED and node == 0]
        first_try = [e_t for kind, node, e_t, _ in events if kind == EVENT_ATTEMPT and node == 0][:7]
        if len(handed) == 0 or len(first_try) < 7:
            continue                      # dropped above the MAC, or acknowledged within 7 attempts
        got = any(kind == EVENT_RECEIVED and node == 1 and e_t < first_try[-1] + 0.01 for kind, node, e_t, _ in events)
        if got:
            cases["got it"] += 1
            assert handed == [handed[0]], events                        # not handed down again
            t = max(e_t for _, _, e_t, _ in events) + 0.01
            network.send(0, 1, t, 98)                                   # the link is still in use
            assert [kind for kind, *_ in network.last_events()][:2] == [EVENT_QUEUED, EVENT_ATTEMPT]
        else:
            cases["never got it"] += 1
            assert len(handed) >= 2 and handed[1] == pytest.approx(handed[0] + 0.1, abs=0.05), events
        if min(cases.values()) >= 5:
            break
    assert min(cases.values()) >= 5, cases


def test_a_broken_hop_is_sent_again_once_then_its_packet_is_salvaged_over_another_cached_route():
    """As ns-3's traces show it: a hop whose next hop never got the frame goes down once more
    100 ms later (or once the MAC is done with it), never a third time to the same next hop; when
    that fails too, the link is broken and the node sends the packet on over another route from
    its own cache another 100 ms on (ns-3's salvage). Without salvage the packet is dropped there.
    Mobile network with fading at 1 Mbps, the reference protocol's state packets of two seeds."""
    def handed_downs(salvage: bool, seed: int) -> list[list[tuple[float, set[int]]]]:
        network = ManetNetwork(dataclasses.replace(paper_scenario(1.0, fading="rayleigh", scenario="mobile"),
                                                   seed=seed, salvage_packets=salvage))
        network.keep_events()
        found = []
        for seq in range(2400):
            sent = 1.0 + 0.05 * seq
            arrived = network.send(MACHINE, CONTROLLER, sent, 98)
            events = sorted(network.last_events(), key=lambda e: e[2])
            at_source = [t for kind, node, t, _ in events if kind == EVENT_QUEUED and node == MACHINE]
            if len(at_source) >= 2:
                found.append([(t, {peer for kind, node, e_t, peer in events if kind == EVENT_ATTEMPT
                                   and node == MACHINE and t <= e_t < (at_source + [math.inf])[k + 1]})
                              for k, t in enumerate(at_source)])
            if arrived is not None:
                network.send(CONTROLLER, MACHINE, arrived, 98)
        return found

    salvaged = 0
    for hands in handed_downs(True, 5) + handed_downs(True, 7):
        assert hands[1][0] >= hands[0][0] + 0.1 - 1e-9                       # the re-send, 100 ms on or later
        assert hands[1][1] == hands[0][1]
        if len(hands) > 2:                                                   # salvaged: another next hop
            salvaged += 1
            assert hands[2][0] >= max(hands[0][0] + 0.2 - 1e-9, hands[1][0])
            assert not hands[2][1] & hands[0][1], hands
    assert salvaged >= 2
    assert all(len(hands) == 2 for hands in handed_downs(False, 5) + handed_downs(False, 7))


def test_a_relay_that_overhears_an_earlier_hop_shortens_the_route_and_the_destination_never_does():
    """Automatic route shortening as ns-3's DSR: a relay further along the route than the next
    hop that overhears the sender sends the source a gratuitous reply, which cuts out the nodes in
    between; the destination itself never does, so a two-hop route stays two hops even when the
    destination comes within the source's range. (No fading: the range is 79.3 m.)"""
    def hops(courses: list[list[tuple[float, float, float, float, float]]]) -> dict[str, set[int]]:
        network = ManetNetwork(ManetParams(nodes=len(courses), fading="none", seed=1), courses)
        network.keep_events()
        seen: dict[str, set[int]] = {"before": set(), "after": set()}
        for k in range(800):
            t = 1.0 + 0.05 * k
            if network.send(0, 1, t, 98) is not None and not 19.0 <= t < 22.0:
                seen["before" if t < 19.0 else "after"].add(
                    sum(1 for kind, *_ in network.last_events() if kind == EVENT_RECEIVED))
        return seen

    def still(x: float) -> list[tuple[float, float, float, float, float]]:
        return [(0.0, x, 0.0, 0.0, 0.0)]

    def moves(x0: float, x1: float) -> list[tuple[float, float, float, float, float]]:   # in the 20th second
        return [(0.0, x0, 0.0, 0.0, 0.0), (19.0, x0, 0.0, x1 - x0, 0.0), (20.0, x1, 0.0, 0.0, 0.0)]

    # 0 -> 2 -> 3 -> 1 (70, 70 and 10 m); then relay 3 comes within 75 m of both ends: 0 -> 3 -> 1.
    assert hops([still(0.0), still(150.0), still(70.0), moves(140.0, 75.0)]) == {"before": {3}, "after": {2}}
    # 0 -> 2 -> 1 (70 and 70 m); then the destination comes within 75 m of the source: still 0 -> 2 -> 1.
    assert hops([still(0.0), moves(140.0, 75.0), still(70.0)]) == {"before": {2}, "after": {2}}


def test_a_relay_sends_its_gratuitous_reply_straight_to_the_source_once_while_it_overhears():
    """As ns-3's DSR, whose forwarded packets keep the source's IP address: a relay that overhears
    a later hop replies to the source itself, so one beyond the source's range never shortens the
    route; and every frame it overhears renews its hold-off, so while it keeps overhearing it does
    not reply again. 0 -> 2 -> 3 -> 4 -> 1 (70 m hops); in the 20th second relay 4 comes within
    72 m of relay 2, 136 m from the source, and the destination follows it: the route stays four
    hops (a reply back through 2 would have made it 0 -> 2 -> 4 -> 1). In the 30th second relay 4
    comes within 78 m of the source, still overhearing 2 and the source: still four hops (a reply
    a second after the last, as the model once sent, would have made it 0 -> 4 -> 1). (No fading:
    the range is 79.3 m.)"""
    def course(*legs: tuple[float, float]) -> list[tuple[float, float, float, float, float]]:
        """Standing at legs[0], then moving to each next one over the 20th, 30th ... second."""
        rows = [(0.0, legs[0][0], legs[0][1], 0.0, 0.0)]
        for k, ((x0, y0), (x1, y1)) in enumerate(zip(legs, legs[1:])):
            rows += [(19.0 + 10 * k, x0, y0, x1 - x0, y1 - y0), (20.0 + 10 * k, x1, y1, 0.0, 0.0)]
        return rows

    courses = [course((0.0, 0.0)), course((280.0, 0.0), (190.0, 60.0), (120.0, 90.0)), course((70.0, 0.0)),
               course((140.0, 0.0), (140.0, 0.0), (100.0, 40.0)), course((210.0, 0.0), (130.0, 40.0), (60.0, 50.0))]
    network = ManetNetwork(ManetParams(nodes=5, fading="none", seed=1), courses)
    assert network.distance(2, 4, 25.0) < 79.3 < network.distance(0, 4, 25.0)
    assert network.distance(0, 4, 35.0) < 79.3 and network.distance(2, 4, 35.0) < 79.3
    network.keep_events()
    seen: dict[str, set[tuple[int, ...]]] = {"before": set(), "away": set(), "near": set()}
    for k in range(1000):
        t = 1.0 + 0.05 * k
        if network.send(0, 1, t, 98) is not None and not (19.0 <= t < 25.0 or 29.0 <= t < 35.0):
            path = [0]
            for kind, node, *_ in network.last_events():
                if kind == EVENT_RECEIVED and node not in path:
                    path.append(node)
            seen["before" if t < 19.0 else "away" if t < 29.0 else "near"].add(tuple(path))
    assert seen == {"before": {(0, 2, 3, 4, 1)}, "away": {(0, 2, 3, 4, 1)}, "near": {(0, 2, 3, 4, 1)}}, seen


def test_same_seed_same_outcome_different_seed_different():
    def outcomes(seed):
        network = ManetNetwork(paper_scenario(11.0, seed=seed))
        return [record.state_recv for record in
                record_trace(ManetChannel(network, 0, 1), ManetChannel(network, 1, 0), packets=600).records]
    assert outcomes(3) == outcomes(3)
    assert outcomes(3) != outcomes(4)


@pytest.mark.parametrize("spec", [{"scenario": "mobile", "fading": "rayleigh", "seed": 2},
                                  {"scenario": "mobile", "fading": "none", "data_rate_mbps": 11.0},
                                  {"scenario": "fixed", "fixed_distance_m": 110.0, "fading": "rayleigh", "seed": 4},
                                  {"scenario": "mobile", "fading": "rayleigh", "payload_bytes": 0, "seed": 5,
                                   "speed_min_mps": 300.0, "speed_max_mps": 900.0, "pause_s": 0.0}])
def test_the_reference_protocol_in_the_core_gives_the_packets_sent_one_by_one(spec):
    """record_trace runs the protocol through one MANET in a single compiled call: every packet's
    fate, time and distance as when each is sent through its channel, also across the stops where
    the way-point rows run out and grow."""
    def trace(in_core):
        network = ManetNetwork(ManetParams(**spec))
        rows_before = network._motion.motion.shape[1]
        recorded = record_trace(ManetChannel(network, MACHINE, CONTROLLER), ManetChannel(network, CONTROLLER, MACHINE),
                                packets=2400, size_bytes=700, in_core=in_core)
        return recorded, network._motion.motion.shape[1] > rows_before
    whole, grew = trace(True)
    one_by_one, _ = trace(False)
    assert whole == one_by_one
    assert 0 < sum(r.ctrl_recv is not None for r in whole.records) < 2400     # some lost, some not
    assert grew                                                                  # the core stopped and went on


def test_out_of_range_without_relays_loses_everything_and_relays_carry_it():
    far = ManetParams(nodes=2, scenario="fixed", fixed_distance_m=120.0, send_buffer_timeout_s=2.0)
    assert far.range_m == pytest.approx(79.3, abs=0.2)
    alone = ManetNetwork(far)
    assert all(alone.send(0, 1, 1.0 + 0.05 * k, 98) is None for k in range(20))
    # A discovery gives up after request_retries requests; a new one starts with the next packet.
    quick = dataclasses.replace(far, nodes=13, seed=2, request_retries=3, max_request_period_s=2.0)
    relayed = ManetNetwork(quick)

    def connected(t):                                     # a multi-hop path exists in the range graph
        reached, frontier = {0}, [0]
        while frontier:
            a = frontier.pop()
            for b in set(range(13)) - reached:
                if relayed.distance(a, b, t) <= far.range_m:
                    reached.add(b)
                    frontier.append(b)
        return 1 in reached
    times = [1.0 + 0.05 * k for k in range(600)]
    delivered = {t: relayed.send(0, 1, t, 98) for t in times}
    reachable = [t for t in times if connected(t)]
    assert 100 < len(reachable) < len(times)              # this seed starts partitioned, then connects
    # The retries of the discovery under way when the network connects are dropped as duplicates
    # by the nodes that forwarded its first request; the next discovery (at most its three
    # requests, 0.5 + 1 + 2 s, later) finds the route, and from then on the relays carry the packets.
    first_delivered = min(t for t in times if delivered[t] is not None)
    assert reachable[0] < first_delivered <= reachable[0] + 3.5 + 0.1
    after = [t for t in reachable if t >= first_delivered]
    assert len(after) > 100 and sum(delivered[t] is not None for t in after) > 0.9 * len(after)
    # With DSR's 16 requests per discovery (about two minutes of them), it never recovers in
    # these 30 s, as ns-3 at 110 m delivers nothing in three seeds of five.
    stuck = ManetNetwork(dataclasses.replace(far, nodes=13, seed=2))
    assert all(stuck.send(0, 1, t, 98) is None for t in times)
    assert min(delivered[t] - t for t in reachable if delivered[t] is not None) > 2 * 0.37e-3   # >= two hops


def test_random_waypoint_stays_in_the_area_at_the_configured_speeds():
    import random
    params = ManetParams()
    node = RandomWaypoint(params, random.Random(5))
    points = [node.position(0.1 * k) for k in range(20000)]
    assert all(0.0 <= x <= params.area_m and 0.0 <= y <= params.area_m for x, y in points)
    speeds = [math.dist(a, b) / 0.1 for a, b in zip(points, points[1:])]
    assert max(speeds) <= params.speed_max_mps + 1e-9
    assert sum(s == 0.0 for s in speeds) > 0               # pauses


def test_channels_built_together_share_one_network():
    spec = {"model": "manet", "data_rate_mbps": 2.0, "seed": 4}
    up, down = make_channels(spec, spec)
    assert up.network is down.network and (up.source, up.destination) == (0, 1) == (down.destination, down.source)
    with pytest.raises(ChannelConfigError, match="one radio network for both directions"):
        make_channels(spec, dict(spec, seed=5))
    with pytest.raises(ChannelConfigError, match="one radio network for both directions"):
        make_channels(spec, {"model": "ideal"})


@pytest.mark.parametrize("spec, words", [
    ({"data_rate_mbps": 3.0}, "data_rate_mbps"),
    ({"fading": "rician"}, "fading"),
    ({"scenario": "static"}, "scenario"),
    ({"pause_s": -1.0}, "pause_s"),
    ({"speed_min_mps": 3.0}, "speed_min_mps"),
    ({"data_rate_mbps": "fast"}, "data_rate_mbps"),
    ({"retry_limit": 0}, "retry_limit"),
    ({"lost_after_s": math.inf}, "lost_after_s"),
    ({"hops": 3}, "hops"),
    ({"machine_follows_base": "yes"}, "machine_follows_base must be true or false"),
])
def test_bad_manet_parameters_are_refused_naming_the_field(spec, words):
    with pytest.raises(ChannelConfigError, match=words):
        make_channel({"model": "manet", **spec}, "uplink")


def test_the_machine_node_follows_the_simulated_base():
    from excavator_batch.config import load_stack_config
    from excavator_batch.runner import BatchRun, mission_done
    from network_emulator.link import Link

    # Two nodes 30 m apart, no relays: the machine's node stands at its end plus the base's
    # odometry, and a base driven out of range (79 m) loses every packet until it comes back.
    spec = {"model": "manet", "scenario": "fixed", "nodes": 2, "fading": "none", "machine_follows_base": True}
    up, down = make_channels(spec, spec)
    uplink = Link("uplink", up, ["odom", "joint_states"])
    assert uplink.carries_machine_position("odom") and not uplink.carries_machine_position("joint_states")
    network = up.network
    assert network.distance(0, 1, 0.5) == pytest.approx(30.0)            # at the origin until placed
    uplink.place_machine(1.0, 10.0, 0.0)
    uplink.place_machine(2.0, -60.0, 0.0)
    uplink.place_machine(3.0, math.nan, 5.0)                               # not finite: stays
    uplink.place_machine(4.0, 0.0, 0.0)
    assert [network.distance(0, 1, t) for t in (0.9, 1.5, 2.5, 3.5, 4.5)] == pytest.approx([30, 20, 90, 90, 30])
    with pytest.raises(ValueError, match="placed at"):
        up.place_machine(3.0, 0.0, 0.0)                                    # placements in time order
    assert up.transmit(1.5, 98) is not None and up.transmit(2.5, 98) is None and down.transmit(2.6, 98) is None
    # Without the setting, the node moves by itself and nothing places it.
    plain = Link("uplink", make_channel({**spec, "machine_follows_base": False}), ["odom"])
    assert not plain.carries_machine_position("odom")
    assert not Link("uplink", make_channel({"model": "netem"}), ["odom"]).carries_machine_position("odom")

    # In the batch runner the base's odometry places the node: the distance the network sees at
    # the end is the fixed end's plus where the mission left the base.
    overrides = manet_overrides(11.0, 1, "none")
    overrides["network_emulator"].update({f"{d}.channel.{k}": v for d in ("uplink", "downlink") for k, v in spec.items()})
    run = BatchRun(load_stack_config(overrides=overrides), waypoints=[(1.5, 0.0), (2.5, 1.0)])
    result = run.run()
    assert mission_done(result), result.status
    channel = run.uplink.channel
    x, y = channel.network.base.position(math.inf)
    assert (x - channel.network.base.origin[0], y - channel.network.base.origin[1]) == pytest.approx((2.5, 1.0), abs=0.05)


def test_unknown_direction_is_refused():
    with pytest.raises(ChannelConfigError, match="direction"):
        make_channel({"model": "ideal"}, "sideways")


def test_data_rate_experiment_runs_the_mission_at_every_rate(repo):
    from excavator_base_control.mission import Workspace
    from operator_console.mission import load_mission
    mission = load_mission(repo / "config" / "missions" / "short.yaml", Workspace())
    runs = run_rates([repo / "config" / "excavator.yaml"], mission.waypoints, [1.0, 11.0], [1, 2], progress=False)
    assert [r.result.status.state.value for r in runs] == ["done"] * 4
    for r in runs:
        assert r.result.mean_error_m < 0.01
        assert r.result.flows["odom"].sent > 100
    slow, fast = (sorted(r.metrics()["uplink"]["delay_ms"]["p50"] for r in runs if r.rate_mbps == rate)
                  for rate in (1.0, 11.0))
    assert min(slow) > max(fast)                          # the rate sets the delay
    assert table(runs).count("\n") == 4
    assert manet_overrides(2.0, 7, "none")["network_emulator"]["uplink.channel.seed"] == 7




def test_the_reference_figures_above_are_the_reference_traces():
    stems = {("mobile", "rayleigh"): "mobile_ray", ("mobile", "none"): "mobile_ld", ("fixed", "rayleigh"): "fixed30_ray"}
    for (scenario, fading, rate), ((state_min, median), round_trip_min, loss) in REFERENCE.items():
        traces = [load_trace(REFERENCE_TRACES / f"{stems[scenario, fading]}_n3_arpstatic_r{rate:g}_s{seed}.csv.gz")
                  for seed in SEEDS]
        got = trace_figures(traces)
        assert (round(got.state_ms[0], 2), round(got.state_ms[1], 2)) == pytest.approx((state_min, median), abs=0.011)
        assert got.round_trip_ms[0] == pytest.approx(round_trip_min, abs=0.011)
        assert got.round_trip_loss_pct == pytest.approx(loss, abs=0.051)
        if (scenario, fading) == ("mobile", "none"):
            assert got.state_ms[2] == pytest.approx(REFERENCE_NO_FADING_P95[rate], abs=0.011)


def test_a_track_moves_in_straight_lines_between_its_course_changes(tmp_path):
    track = Track([(0.0, 10.0, 20.0, 0.0, 0.0), (1.0, 10.0, 20.0, 2.0, -1.0), (3.0, 14.0, 18.0, 0.0, 0.0)])
    assert track.position(0.5) == (10.0, 20.0)
    assert track.position(2.0) == (12.0, 19.0)
    assert track.position(50.0) == (14.0, 18.0)
    movements = ns3_movements("mobile", "rayleigh", 1)
    write_movements(movements, tmp_path / "m.json")
    assert read_movements(tmp_path / "m.json") == movements


@pytest.mark.parametrize("stem, scenario, fading", [("mobile_ray", "mobile", "rayleigh"), ("mobile_ld", "mobile", "none")])
def test_replayed_movements_give_the_reference_runs_distances(stem, scenario, fading):
    for seed in SEEDS:
        network = ManetNetwork(paper_scenario(11.0, fading=fading, scenario=scenario, seed=seed),
                               ns3_movements(scenario, fading, seed))
        records = load_trace(REFERENCE_TRACES / f"{stem}_n3_arpstatic_r11_s{seed}.csv.gz").records
        assert max(abs(network.distance(0, 1, r.state_send) - r.dist_m) for r in records) < 1e-3


def test_bad_movements_are_refused_naming_the_problem(tmp_path):
    movements = ns3_movements("mobile", "none", 2)
    with pytest.raises(ChannelConfigError, match="12 courses for 13 nodes"):
        ManetNetwork(ManetParams(), movements[:12])
    with pytest.raises(ChannelConfigError, match="in time order"):
        ManetNetwork(ManetParams(), [*movements[:12], [(0.0, 1.0, 1.0, 0.0, 0.0), (-1.0, 1.0, 1.0, 0.0, 0.0)]])
    (tmp_path / "bad.json").write_text('[[["t", 1, 2]]]')
    with pytest.raises(ChannelConfigError, match="movements .*bad.json"):
        read_movements(tmp_path / "bad.json")


def test_a_movements_file_replays_the_courses_of_its_seed_through_the_channel_spec():
    """``movements_file`` (with ``{seed}``) gives the network of that seed's recorded courses: the
    packets of a network handed those courses, and the reference run's distances."""
    spec = {"model": "manet", "fading": "rayleigh", "data_rate_mbps": 11.0, "seed": 3,
            "movements_file": str(MOVEMENTS / "fading-rayleigh_scenario-mobile_s{seed}.json")}
    up, down = make_channels(spec, spec)
    replayed = record_trace(up, down, packets=600)
    given = ManetNetwork(paper_scenario(11.0, seed=3), ns3_movements("mobile", "rayleigh", 3))
    assert replayed == record_trace(ManetChannel(given, 0, 1), ManetChannel(given, 1, 0), packets=600)
    reference = load_trace(REFERENCE_TRACES / "mobile_ray_n3_arpstatic_r11_s3.csv.gz").records[:600]
    assert max(abs(a.dist_m - b.dist_m) for a, b in zip(replayed.records, reference, strict=True)) < 1e-3
    own = ManetNetwork(paper_scenario(11.0, seed=3))           # its own way-points: another geometry
    assert abs(own.distance(0, 1, 20.0) - given.distance(0, 1, 20.0)) > 1.0


def test_a_missing_or_malformed_movements_file_is_refused_naming_it(tmp_path):
    with pytest.raises(ChannelConfigError, match=r"movements_file '.*nowhere_s7.json': no such file .*--same-movements"):
        ManetParams(seed=7, movements_file=str(tmp_path / "nowhere_s{seed}.json"))
    with pytest.raises(ChannelConfigError, match=r"only \{seed\} may stand in braces"):
        ManetParams(movements_file=str(tmp_path / "m_{run}.json"))
    with pytest.raises(ChannelConfigError, match="must be a path"):
        ManetParams(movements_file=3)  # type: ignore[arg-type]
    (tmp_path / "m.json").write_text("[]")
    with pytest.raises(ChannelConfigError, match="0 courses for 13 nodes"):
        ManetNetwork(ManetParams(movements_file=str(tmp_path / "m.json")))
    from network_emulator.ns3_engine import Ns3Error, Ns3Params
    with pytest.raises(Ns3Error, match="movements_file"):
        Ns3Params(movements_file=str(tmp_path / "m.json"))


def test_a_network_refuses_packets_past_the_end_of_its_recorded_movements(tmp_path):
    """A movements file says how long it was recorded; past that the courses would run on in
    straight lines out of the area, so a packet sent later is refused, naming the file and the
    times, and so is a reference protocol that would run past it. A bare list of courses has no
    end. Both forms read back as written."""
    movements = ns3_movements("mobile", "rayleigh", 1)
    write_movements(movements, tmp_path / "m_s1.json", until_s=40.0)
    movements_back, until_s = read_recording(tmp_path / "m_s1.json")
    assert (movements_back, until_s) == (movements, 40.0)
    params = ManetParams(fading="rayleigh", seed=1, movements_file=str(tmp_path / "m_s{seed}.json"))
    network = ManetNetwork(params)
    network.send(MACHINE, CONTROLLER, 39.9, 98)             # within the recording: carried or lost
    with pytest.raises(ChannelConfigError, match=r"m_s1.json' was recorded up to 40 s; the run reached 40.500 s"):
        network.send(MACHINE, CONTROLLER, 40.5, 98)
    with pytest.raises(ChannelConfigError, match="recorded up to 40 s"):
        ManetNetwork(params).reference_protocol(MACHINE, CONTROLLER, 800, 0.05, 1.0, 98)
    assert ManetNetwork(params).reference_protocol(MACHINE, CONTROLLER, 600, 0.05, 1.0, 98).shape == (600, 3)
    write_movements(movements, tmp_path / "m_s1.json")
    assert read_recording(tmp_path / "m_s1.json") == (movements, math.inf)
    ManetNetwork(params).send(MACHINE, CONTROLLER, 500.0, 98)   # no end: any time
    (tmp_path / "m_s1.json").write_text('{"until_s": 0, "courses": []}')
    with pytest.raises(ChannelConfigError, match="until_s must be > 0"):
        ManetNetwork(params)
    (tmp_path / "m_s1.json").write_text('{"courses": []}')
    with pytest.raises(ChannelConfigError, match="not {until_s, courses}"):
        ManetNetwork(params)


def test_the_target_answers_only_the_first_copy_of_a_flood():
    """As ns-3's DSR: the target records the request's id with its first propagating copy and
    drops the later ones, and the retries, as duplicates; a non-propagating request (TTL 0) it
    answers whenever it hears one."""
    import numpy as np

    from network_emulator import manet_core

    def flood(network: ManetNetwork, t: float, propagate: bool, heard: np.ndarray) -> list[list[int]]:
        """The copies node 1 answers of a request from node 0 at ``t``, as paths."""
        n = network.params.nodes
        copies, arrivals = np.zeros((n, n + 1), np.int64), np.zeros(n)
        found = manet_core._flood(*network._state[:5], 0, 1, t, propagate, heard, copies, arrivals)
        return [list(copies[k, 1:copies[k, 0] + 1]) for k in range(found)]

    network = ManetNetwork(ManetParams(scenario="fixed", fixed_distance_m=110.0, fading="none", seed=3),
                           ns3_movements("fixed", "rayleigh", 3))
    copies = []
    for t in (5.0, 20.0, 40.0):
        heard = np.zeros(13, np.bool_)
        copies.append(flood(network, t, True, heard))
        assert heard[1] if copies[-1] else not heard[1]
        assert flood(network, t + 1.0, True, heard) == []                # a retry: a duplicate
    assert [len(c) for c in copies if c] and all(len(c) <= 1 for c in copies)
    assert all(c[0][0] == 0 and c[0][-1] == 1 for c in copies if c)
    near = ManetNetwork(ManetParams(scenario="fixed", fixed_distance_m=30.0, fading="none"))
    heard = np.zeros(13, np.bool_)
    heard[1] = True
    assert flood(near, 5.0, False, heard) == [[0, 1]]                    # TTL 0: no duplicate check


# -- the compiled packet core ---------------------------------------------------------------------
CORE_RUNS = """
import math, random
from network_emulator.manet import CONTROLLER, MACHINE, ManetNetwork, ManetParams

def runs():
    out = []
    for spec in ({"scenario": "mobile", "fading": "nakagami", "nakagami_m": 0.6, "data_rate_mbps": 2.0},
                 {"scenario": "mobile", "fading": "rayleigh", "payload_bytes": 0, "seed": 3},
                 {"scenario": "fixed", "fixed_distance_m": 100.0, "fading": "rayleigh", "machine_follows_base": True},
                 # legs of a fraction of a second: many more rows than a network starts with
                 {"speed_min_mps": 300.0, "speed_max_mps": 900.0, "pause_s": 0.0, "fading": "rayleigh"}):
        network = ManetNetwork(ManetParams(**spec))
        if network.base is not None:                  # more placements than the first rows hold
            for k in range(400):
                network.base.place(0.5 * k, 25.0 * math.sin(k / 15.0), 4.0 * math.cos(k / 25.0))
        for seq in range(300):
            sent = 1.0 + 0.05 * seq
            up = network.send(MACHINE, CONTROLLER, sent, 60 + (37 * seq) % 900)
            down = None if up is None else network.send(CONTROLLER, MACHINE, up, 40 + (13 * seq) % 300)
            out.append((up, down, network.distance(MACHINE, CONTROLLER, sent)))
        out.append(network.distance(2, 3, 5000.0))    # far ahead: the legs up to then need more rows
        rows = ManetNetwork(ManetParams(**spec)).reference_protocol(MACHINE, CONTROLLER, 300, 0.05, 1.0, 98)
        out.append(repr(rows.tolist()))
    return out
"""


def test_the_compiled_core_equals_its_python_source_bit_for_bit():
    """The packet core's source run as plain Python (NUMBA_DISABLE_JIT) gives the same packets,
    times and distances to the last bit as compiled."""
    import os
    import subprocess
    import sys

    from excavator_common.compiled import COMPILED
    if not COMPILED:
        pytest.skip("numba not installed: the pure-Python core is the only one")
    namespace: dict = {}
    exec(CORE_RUNS, namespace)
    compiled = namespace["runs"]()
    plain = subprocess.run([sys.executable, "-c", CORE_RUNS + "\nprint(repr(runs()))"], capture_output=True,
                           text=True, timeout=600, env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, check=True)
    assert plain.stdout.strip() == repr(compiled)
    assert sum(up is None for up, _, _ in compiled[:300]) < 300          # not a trace of losses only
    assert len(compiled) == 4 * 302


def test_the_core_draws_pythons_random_numbers():
    """MT19937 as CPython's random.Random: random(), uniform(), randint() and gammavariate() give
    the same numbers from the same state, for every shape the fading uses."""
    import random

    import numpy as np

    from network_emulator import manet_core
    reference = random.Random("manet-7")
    state = np.asarray([reference.getstate()[1]], np.int64)
    for k in range(3000):
        assert manet_core._random(state, 0) == reference.random()
        assert manet_core._randint(state, 0, 0, (31 << (k % 6)) | 1) == reference.randint(0, (31 << (k % 6)) | 1)
        assert manet_core._uniform(state, 0, 0.5, 2.0) == reference.uniform(0.5, 2.0)
        m = (0.4, 1.0, 2.5)[k % 3]
        assert manet_core._gammavariate(state, 0, m, 1.0 / m) == reference.gammavariate(m, 1.0 / m)


def test_the_core_hypot_is_cpythons():
    import random

    from network_emulator import manet_core
    rng = random.Random(3)
    pairs = [(rng.uniform(-174.0, 174.0), rng.uniform(-174.0, 174.0)) for _ in range(50000)]
    pairs += [(0.0, 0.0), (0.0, -3.0), (1e-9, 2e-9), (5.0, 5.0), (3.0, 4.0)]
    assert all(manet_core.hypot(x, y) == math.hypot(x, y) for x, y in pairs)
