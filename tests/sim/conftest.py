"""Fixtures of the simulator tests."""

from __future__ import annotations

import pytest

from sandshape.sim import SandConfig


@pytest.fixture
def config() -> SandConfig:
    return SandConfig()
