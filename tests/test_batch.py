"""The batch runner: the distributed stack's steppers on one event clock; missions, outages,
determinism, and the arm's dig cycle from the same parameter files."""

from __future__ import annotations

import filecmp
import heapq
import random

import numpy as np
import pytest

from excavator_bags.analysis import read_messages, summarize_bag
from excavator_base_control.mission import Workspace
from excavator_base_control.position_controller import MissionState
from excavator_batch.config import load_stack_config
from excavator_batch.runner import BatchRun, EventQueue
from excavator_common import topics
from operator_console.mission import load_mission

NS = 1_000_000_000


def _waypoints(repo, name="default"):
    return load_mission(repo / "config" / "missions" / f"{name}.yaml", Workspace()).waypoints


def _config(repo, **nodes):
    return load_stack_config([repo / "config" / "excavator.yaml"], nodes)


@pytest.mark.parametrize("seed", range(5))
def test_event_queue_takes_events_in_time_then_scheduling_order(seed):
    """Events scheduled for the current time (which skip the heap) and for later times, from inside
    handlers: taken in exactly the order of a heap keyed by (time, scheduling order)."""
    rng = random.Random(seed)
    queue, reference, taken, expected = EventQueue(), [], [], []
    serial = iter(range(10**9))

    def schedule(t_ns):
        k = next(serial)
        queue.at(t_ns, handle, k)
        heapq.heappush(reference, (t_ns, k))

    def handle(t_ns, k):
        taken.append((t_ns, k))
        for _ in range(rng.choice((0, 1, 1, 2))):
            schedule(t_ns + rng.choice((0, 0, 0, 1, 2, 5)))

    for t_ns in (0, 0, 3, 1, 1, 0, 2, 2):
        schedule(t_ns)
    while queue and len(taken) < 3000:
        t_ns, fn, args = queue.pop()
        fn(t_ns, *args)
        expected.append(heapq.heappop(reference))
    assert len(taken) > 50 and taken == expected
    assert queue.taken == len(taken)


def test_default_mission_over_netem_completes(repo, stack_config, tmp_path):
    assert stack_config.uplink.channel == {"model": "netem", "delay_s": 0.005, "jitter_s": 0.002,
                                           "loss_probability": 0.02, "seed": 1}
    result = BatchRun(stack_config, waypoints=_waypoints(repo), bag_path=tmp_path / "bag").run()
    assert result.status.state is MissionState.DONE
    assert result.mean_error_m < 0.005 and result.max_error_m < 0.03
    odom = result.flows["odom"]
    assert odom.sent > 900 and odom.dropped / odom.sent == pytest.approx(0.02, abs=0.015)
    print(f"batch default mission: mean error {result.mean_error_m * 1000:.2f} mm, "
          f"max {result.max_error_m * 1000:.2f} mm, {result.simulated_s:.1f} s simulated")
    summary = summarize_bag(tmp_path / "bag")
    assert summary["position_error_m"]["mean"] == pytest.approx(result.mean_error_m, rel=1e-9)
    assert summary["links"]["odom"]["lost"] == odom.dropped
    assert summary["links"]["cmd_vel"]["lost"] == result.flows["cmd_vel"].dropped


def test_same_seed_gives_identical_bags(repo, stack_config, tmp_path):
    for name in ("a", "b"):
        BatchRun(stack_config, waypoints=_waypoints(repo, "short"), bag_path=tmp_path / name / "run").run()
    for part in ("run_0.mcap", "metadata.yaml"):
        assert filecmp.cmp(tmp_path / "a" / "run" / part, tmp_path / "b" / "run" / part, shallow=False)


def test_another_seed_gives_another_network(repo, stack_config):
    other = _config(repo, network_emulator={"uplink.channel.seed": 99})
    a = BatchRun(stack_config, waypoints=_waypoints(repo, "short")).run()
    b = BatchRun(other, waypoints=_waypoints(repo, "short")).run()
    assert a.flows["odom"].dropped != b.flows["odom"].dropped or a.position_errors_m != b.position_errors_m


def test_all_topics_of_a_direction_share_its_channel(repo):
    """One netem channel per direction, as a qdisc shapes a whole link: with a rate limit, the
    joint states queue the pose samples behind them."""
    rate = {"uplink.channel.rate_bps": 200_000.0, "uplink.channel.jitter_s": 0.0, "uplink.channel.loss_probability": 0.0}
    run = BatchRun(_config(repo, network_emulator=rate), waypoints=_waypoints(repo, "short"), arm_goal="dig",
                   max_duration_s=8.0)
    result = run.run()
    alone = BatchRun(_config(repo, network_emulator=rate), waypoints=_waypoints(repo, "short"), max_duration_s=8.0).run()
    shared, own = (np.median(r.flows["odom"].delays_s()) for r in (result, alone))
    assert shared > own + 0.0005


def _status(bag):
    return [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, {kv.key: kv.value for kv in m.status[0].values})
            for _, _, m in read_messages(bag, {topics.BASE_STATUS})]


@pytest.mark.parametrize("policy, after", [("operator", "awaiting_enable"), ("automatic", "running")])
def test_downlink_outage_trips_the_watchdog(repo, tmp_path, policy, after):
    """No control packet for longer than 0.5 s: the machine stops the base by itself; it resumes
    when commands return only with the automatic policy, else it waits for the operator."""
    config = _config(repo, velocity_controller={"loop.resume_policy": policy},
                     network_emulator={"downlink.channel.outages_s": [11.0, 13.0]})
    BatchRun(config, waypoints=_waypoints(repo), tail_s=5.0, max_duration_s=15.0, bag_path=tmp_path / "bag").run()
    state = {round(t, 1): s["state"] for t, s in _status(tmp_path / "bag")}
    status = _status(tmp_path / "bag")
    assert state[11.4] == "running"
    assert state[11.6] == "comm_lost"        # last command shortly before 11.0 s, + 0.5 s
    assert max(abs(float(s["v_m_s"])) for t, s in status if 12.5 <= t < 13.0) < 0.01
    assert state[13.1] == after
    if after == "awaiting_enable":
        assert max(abs(float(s["v_m_s"])) for t, s in status if 13.5 <= t) < 0.01


@pytest.mark.parametrize("policy", ["operator", "automatic"])
def test_after_an_outage_the_base_never_sprints(repo, tmp_path, policy):
    """Both directions cut for 2 s mid-mission (as a frozen emulator): the remote side pauses the
    mission and re-plans it from where the machine stopped (automatic resume), or aborts it
    (operator resume); either way the base never exceeds the mission's speed limit by 10 %."""
    abort = 0.5 if policy == "operator" else 0.0
    config = _config(repo, velocity_controller={"loop.resume_policy": policy},
                     position_controller={"mission.comm_loss_abort_s": abort},
                     network_emulator={"uplink.channel.outages_s": [15.0, 17.0],
                                       "downlink.channel.outages_s": [15.0, 17.0]})
    run = BatchRun(config, waypoints=_waypoints(repo), bag_path=tmp_path / "bag")
    result = run.run()
    speeds = [abs(float(s["v_m_s"])) for _, s in _status(tmp_path / "bag")]
    limit = config.position.limits.max_speed_m_s
    print(f"{policy}: peak speed {max(speeds):.3f} m/s (mission limit {limit} m/s), mission {result.status.state.value}, "
          f"{run.position.controller.replans} re-plan(s)")
    assert max(speeds) <= 1.10 * limit
    if policy == "automatic":
        assert result.status.state is MissionState.DONE and run.position.controller.replans == 1
    else:
        assert result.status.state is MissionState.ABORTED


def test_arm_dig_cycle_from_the_parameter_files(repo):
    config = _config(repo, network_emulator={"uplink.channel.model": "ideal", "downlink.channel.model": "ideal"})
    result = BatchRun(config, arm_goal="dig").run()
    assert result.arm_state == "done" and result.status is None
    m = result.arm.metrics
    assert m["o3_mean_m"] < 0.01 and m["stale_periods"] == 0


def test_a_run_needs_a_job(stack_config):
    with pytest.raises(ValueError, match="needs a mission"):
        BatchRun(stack_config)


def _video_run(repo, video: str, **extra):
    """The base mission over a 1 Mbit/s radio two hops long (fixed, no fading), the paper's flows
    and the camera's, every packet at its real size; the run and its camera."""
    channel = {"model": "manet", "data_rate_mbps": 1.0, "scenario": "fixed", "fixed_distance_m": 100.0,
               "fading": "none", "payload_bytes": 0, "seed": 1}
    emulator = {"uplink.topics": ["odom", "base_status", "camera/image_raw/compressed", "camera/camera_info"],
                "downlink.topics": ["cmd_vel", "estop", "camera/receiver_report"]}
    for direction in ("uplink", "downlink"):
        emulator.update({f"{direction}.channel.{k}": v for k, v in channel.items()})
    # A radio two hops long has outages (hidden terminals: both ends send to the relay): as in the
    # shipped MANET presets, the machine resumes by itself after one and the mission goes on.
    config = _config(repo, network_emulator=emulator, camera={"camera.enabled": video != "off",
                                                              "adaptation.enabled": video == "adaptive"},
                     velocity_controller={"loop.resume_policy": "automatic"},
                     position_controller={"mission.comm_loss_abort_s": 0.0}, **extra)
    run = BatchRun(config, waypoints=_waypoints(repo))
    return run.run(), run.camera


def test_the_adaptive_camera_settles_under_its_latency_target_on_a_1_mbps_link(repo):
    fixed, _ = _video_run(repo, "fixed")
    adaptive, camera = _video_run(repo, "adaptive")
    assert camera is not None and camera.adapter is not None
    later = np.asarray(adaptive.frame_latencies_s[len(adaptive.frame_latencies_s) // 2:])
    assert len(adaptive.frame_latencies_s) > 0.9 * adaptive.frames_sent          # measured 347 of 361
    assert np.percentile(later, 95) < camera.config.adaptation.latency_target_s   # measured 33 ms
    assert 0 < camera.adapter.index < len(camera.adapter.levels) - 1 and camera.adapter.steps_down > 0
    # the fixed camera's 570 kbit/s do not fit: a frame takes longer on the two hops than the camera's
    # period, and DSR drops the one that comes while the last is still on its way (measured 250 of 508)
    assert len(fixed.frame_latencies_s) < 0.6 * fixed.frames_sent
    assert np.percentile(fixed.frame_latencies_s, 50) > 0.1
    assert adaptive.status is not None and adaptive.status.state is MissionState.DONE
