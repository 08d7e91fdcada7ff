"""The batch runner: the default mission over the netem-style channel, and determinism."""

from __future__ import annotations

import dataclasses
import filecmp

import pytest

from excavator_base_control.position_controller import MissionState
from excavator_bags.analysis import read_messages, summarize_bag
from excavator_batch.base_mission import BaseMissionRun
from excavator_batch.config import LinkConfig
from operator_console.mission import Workspace, load_mission


def _waypoints(repo, name="default"):
    return load_mission(repo / "config" / "missions" / f"{name}.yaml", Workspace()).waypoints


def test_default_mission_over_netem_completes(repo, stack_config, tmp_path):
    assert stack_config.uplink.channel == {"model": "netem", "delay_s": 0.005, "jitter_s": 0.002,
                                           "loss_probability": 0.02, "seed": 1}
    result = BaseMissionRun(stack_config, waypoints=_waypoints(repo), bag_path=tmp_path / "bag").run()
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
        BaseMissionRun(stack_config, waypoints=_waypoints(repo, "short"), bag_path=tmp_path / name / "run").run()
    for part in ("run_0.mcap", "metadata.yaml"):
        assert filecmp.cmp(tmp_path / "a" / "run" / part, tmp_path / "b" / "run" / part, shallow=False)


def test_another_seed_gives_another_network(repo, stack_config):
    other = dataclasses.replace(stack_config, uplink=LinkConfig(
        stack_config.uplink.topics, {**stack_config.uplink.channel, "seed": 99}))
    a = BaseMissionRun(stack_config, waypoints=_waypoints(repo, "short")).run()
    b = BaseMissionRun(other, waypoints=_waypoints(repo, "short")).run()
    assert a.flows["odom"].dropped != b.flows["odom"].dropped or a.position_errors_m != b.position_errors_m


@pytest.mark.parametrize("policy, after", [("operator", "awaiting_enable"), ("automatic", "running")])
def test_downlink_outage_trips_the_watchdog(repo, stack_config, tmp_path, policy, after):
    """No control packet for longer than 0.5 s: the machine stops the base by itself; it resumes
    when commands return only with the automatic policy, else it waits for the operator."""
    config = dataclasses.replace(stack_config, velocity_loop=dataclasses.replace(
        stack_config.velocity_loop, resume_policy=policy))
    BaseMissionRun(config, waypoints=_waypoints(repo), downlink_outage=(10.0, 12.0),
                   max_duration_s=14.0, bag_path=tmp_path / "bag").run()
    status = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, {kv.key: kv.value for kv in m.status[0].values})
              for _, _, m in read_messages(tmp_path / "bag", {"/machine/base_status"})]
    state = {round(t, 1): s["state"] for t, s in status}
    assert state[10.4] == "running"
    assert state[10.6] == "comm_lost"        # last command shortly before 10.0 s, + 0.5 s
    assert max(abs(float(s["v_m_s"])) for t, s in status if 11.5 <= t < 12.0) < 0.01
    assert state[12.1] == after
    if after == "awaiting_enable":
        assert max(abs(float(s["v_m_s"])) for t, s in status if 12.5 <= t) < 0.01
