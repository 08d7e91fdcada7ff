"""Shared fixtures: paths into the repository and the project's default configuration."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def stack_config():
    from excavator_batch.config import load_stack_config
    return load_stack_config([REPO / "config" / "excavator.yaml"])
