"""Traffic classes on a link that fills up: the low class waits and is dropped before the high one."""

from __future__ import annotations

import numpy as np
import pytest

from excavator_common.params import ParameterFileError
from network_emulator.config import link_spec
from network_emulator.factory import make_channel, make_channels
from network_emulator.link import Link
from network_emulator.queues import QueueConfigError, QueueSpec, TransmitQueue

FLOWS = ("odom", "joint_states", "camera/image_raw/compressed", "arm_status")


def test_the_queue_takes_the_highest_class_first_and_drops_by_its_rule():
    queue = TransmitQueue(QueueSpec(limits={"video": 2, "state": 3}))
    for k, flow in enumerate(("camera/image_raw/compressed", "arm_status", "odom", "camera/image_raw/compressed")):
        assert queue.push(k * 0.001, flow, k) is None
    assert [queue.pop(1.0)[0].flow for _ in range(4)] == ["odom", "arm_status", "camera/image_raw/compressed",  # type: ignore[index]
                                                          "camera/image_raw/compressed"]
    assert queue.pop(1.0) is None
    frames = [queue.push(k, "camera/image_raw/compressed", k) for k in range(4)]
    assert frames[:2] == [None, None] and [f.item for f in frames[2:]] == [0, 1]      # the oldest frames go
    assert [queue.pop(10.0)[0].item for _ in range(2)] == [2, 3]                       # type: ignore[index]
    states = [queue.push(k, "odom", k) for k in range(5)]
    assert [s.item for s in states if s is not None] == [3, 4]                          # the newest is refused
    assert queue.stats["video"].dropped == 2 and queue.stats["state"].dropped == 2


def test_a_packet_waits_only_for_what_was_there_when_its_turn_came():
    queue = TransmitQueue(QueueSpec())
    queue.push(0.0, "camera/image_raw/compressed", "frame")
    queue.push(0.5, "odom", "pose")           # comes later: the frame, alone at 0.0, goes first
    first, start = queue.pop(0.0)             # type: ignore[misc]
    assert (first.item, start) == ("frame", 0.0)
    second, start = queue.pop(0.1)            # type: ignore[misc]
    assert (second.item, start) == ("pose", 0.5)


def test_fifo_is_one_queue_with_tail_drop():
    queue = TransmitQueue(QueueSpec(scheduling="fifo", limits={"control": 1, "state": 1, "status": 1, "video": 1}))
    for k, flow in enumerate(("camera/image_raw/compressed", "odom", "cmd_vel", "arm_status", "odom")):
        dropped = queue.push(k, flow, k)
        assert (dropped is not None) == (k == 4)
    assert [queue.pop(10.0)[0].item for _ in range(4)] == [0, 1, 2, 3]                # type: ignore[index]


def _saturate(link: Link, seconds: float = 10.0, frame_bytes: int = 9000, frame_hz: float = 30.0):
    """Video at frame_hz and odometry at 20 Hz through ``link``; per flow (sent, delays [s])."""
    events = sorted([(k / frame_hz, "camera/image_raw/compressed", frame_bytes) for k in range(int(seconds * frame_hz))]
                    + [(k / 20.0 + 0.001, "odom", 400) for k in range(int(seconds * 20))])
    delays: dict[str, list[float]] = {flow: [] for flow in FLOWS}
    for t, flow, size in events:
        link.serve(t)
        link.submit(t, flow, size, lambda arrival, t=t, flow=flow: delays[flow].append(arrival - t))
    link.serve(seconds + 60.0)
    return delays


@pytest.mark.parametrize("channel", [
    {"model": "netem", "delay_s": 0.002, "rate_bps": 1_000_000.0},
    # the MANET model as a radio that queues (without ns-3's DSR hold, which drops instead: below)
    {"model": "manet", "data_rate_mbps": 1.0, "scenario": "fixed", "fixed_distance_m": 30.0, "payload_bytes": 0,
     "fading": "none", "nodes": 2, "hold_until_received": False},
], ids=["netem", "manet"])
def test_a_saturated_link_delays_and_drops_the_video_before_the_state(channel):
    runs = {}
    for scheduling in ("priority", "fifo"):
        link = Link("uplink", make_channel(channel), FLOWS, queue=QueueSpec(scheduling=scheduling))
        runs[scheduling] = (_saturate(link), link)
    (delays, link), (fifo_delays, fifo) = runs["priority"], runs["fifo"]
    odom, video = link.flows["odom"], link.flows["camera/image_raw/compressed"]
    assert video.dropped > 50 and odom.dropped == 0                    # 2.2 Mbps of video on about 1 Mbps
    p95 = {k: float(np.percentile(v, 95)) for k, v in (("odom", delays["odom"]), ("fifo odom", fifo_delays["odom"]))}
    frame_s = 9000 * 8 / 1e6
    assert p95["odom"] < frame_s + 0.02, p95                 # at most one frame ahead of a pose sample (73, 77 ms)
    assert p95["fifo odom"] > 3 * p95["odom"], p95           # one FIFO: the poses wait behind the frames
    assert link.queue.stats["video"].dropped == video.dropped and link.queue.stats["state"].dropped == 0
    assert fifo.flows["odom"].dropped > 0                    # ... and are dropped with them (measured 71 and 75 of 200)
    names = {e[0] for e in link.entries()}
    assert {"class uplink state", "class uplink video"} <= names and "link odom" in names


def test_the_ns3_and_trace_channels_are_not_queued_here():
    up, _ = make_channels({"model": "ideal"}, {"model": "ideal"})
    link = Link("uplink", up, FLOWS)
    got: list[float] = []
    link.submit(1.0, "odom", 400, got.append)
    assert got == [1.0] and link.next_start_s() is None


@pytest.mark.parametrize("params, text", [
    ({"uplink.classes.odom": "urgent"}, "uplink.classes.odom: 'urgent' is not a traffic class"),
    ({"uplink.queue_limits.video": 0}, "uplink.queue_limits.video must be a whole number of packets >= 1"),
    ({"uplink.queue_limits.fast": 3}, "uplink.queue_limits.fast: 'fast' is not a traffic class"),
    ({"uplink.scheduling": "wfq"}, "uplink.scheduling must be one of ['priority', 'fifo']"),
    ({"uplink.classes.nothing": "video"}, "settings name 'nothing', which is not among uplink.topics"),
])
def test_a_bad_class_or_queue_limit_is_refused_naming_it(params, text):
    with pytest.raises(ParameterFileError, match=text.replace("[", r"\[").replace("]", r"\]")):
        link_spec(params, "uplink")
    with pytest.raises(QueueConfigError):
        QueueSpec(limits={"video": -1})


def test_with_ns3s_dsr_hold_a_pose_sent_while_a_frame_is_on_the_air_is_lost_not_queued():
    """As in ns-3: the stack's packets go down to DSR when they are sent; a pose 1 ms after a
    9000-byte frame (four IP fragments, 75 ms at 1 Mbit/s) comes while the node still holds the
    frame and is lost, the classes notwithstanding; one 100 ms after goes through."""
    channel = {"model": "manet", "data_rate_mbps": 1.0, "scenario": "fixed", "fixed_distance_m": 30.0,
               "payload_bytes": 0, "fading": "none", "nodes": 2}
    got: dict[str, float] = {}
    link = Link("uplink", make_channel(channel), FLOWS)
    link.submit(0.0, "odom", 400, lambda t: got.__setitem__("route", t))       # the route, found once
    link.serve(1.0)
    link.submit(1.0, "camera/image_raw/compressed", 9000, lambda t: got.__setitem__("frame", t))
    link.submit(1.001, "odom", 400, lambda t: got.__setitem__("pose", t))
    link.submit(1.1, "odom", 400, lambda t: got.__setitem__("later pose", t))
    link.serve(10.0)
    assert "pose" not in got and link.flows["odom"].dropped == 1
    assert got["frame"] - 1.0 > 4 * 2268 * 8 / 1e6 and got["later pose"] > got["frame"]


def test_a_frame_larger_than_the_mtu_goes_as_fragments_and_a_pose_goes_between_them():
    channel = {"model": "manet", "data_rate_mbps": 1.0, "scenario": "fixed", "fixed_distance_m": 30.0,
               "payload_bytes": 0, "fading": "none", "nodes": 2, "hold_until_received": False}
    arrivals: dict[str, float] = {}
    for scheduling in ("priority", "fifo"):
        link = Link("uplink", make_channel(channel), FLOWS, queue=QueueSpec(scheduling=scheduling))
        link.submit(0.0, "camera/image_raw/compressed", 9000, lambda t: arrivals.__setitem__(f"{scheduling} frame", t))
        link.submit(0.001, "odom", 400, lambda t: arrivals.__setitem__(f"{scheduling} pose", t))
        link.serve(10.0)
        assert link.queue.stats["video"].queued == 1 and link.flows["camera/image_raw/compressed"].dropped == 0
    fragment_s = 2268 * 8 / 1e6                                     # one fragment's payload at 1 Mbit/s
    assert arrivals["priority pose"] < fragment_s + 0.01 < arrivals["priority frame"]   # after the first fragment
    assert arrivals["fifo pose"] > arrivals["fifo frame"] > 4 * fragment_s          # one queue: behind all four
    assert arrivals["priority frame"] == pytest.approx(arrivals["fifo frame"], abs=0.01)


def test_a_fragmented_packet_is_lost_with_any_of_its_fragments():
    link = Link("uplink", make_channel({"model": "manet", "data_rate_mbps": 11.0, "scenario": "fixed",
                                        "fixed_distance_m": 30.0, "payload_bytes": 0, "fading": "none", "nodes": 2,
                                        "hold_until_received": False}),
                FLOWS)
    sent = iter([1.0, None, 1.2, 1.3])               # the second of four fragments does not arrive
    link.channel.transmit = lambda t, size: next(sent)  # type: ignore[method-assign]
    got: list[float] = []
    link.submit(1.0, "camera/image_raw/compressed", 9000, got.append)
    link.serve(5.0)
    assert got == [] and link.flows["camera/image_raw/compressed"].dropped == 1
