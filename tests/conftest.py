"""Shared fixtures: paths into the repository and the project's default configuration."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REFERENCE_TRACES = REPO / "tests" / "data" / "ns3-traces"
"""The packet-level reference runs of ns-3 (60 traces, gzip-compressed; SHA256SUMS of the CSV texts)."""


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def stack_config():
    from excavator_batch.config import load_stack_config
    return load_stack_config([REPO / "config" / "excavator.yaml"])


@pytest.fixture
def ros(tmp_path, monkeypatch):
    """An rclpy context in a domain of its own; yields (probe node, env for child processes)."""
    import rclpy
    from rclpy.node import Node

    from stack import isolated_env
    env = isolated_env(tmp_path)
    monkeypatch.setenv("ROS_DOMAIN_ID", env["ROS_DOMAIN_ID"])
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SYSTEM_DEFAULT")
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", env["FASTRTPS_DEFAULT_PROFILES_FILE"])
    rclpy.init()
    node = Node("test_probe")
    yield node, env
    node.destroy_node()
    rclpy.try_shutdown()
