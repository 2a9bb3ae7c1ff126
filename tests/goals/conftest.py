"""Shared fixtures of the goal tests."""

from __future__ import annotations

import pytest

from sandshape.sim import SandConfig


@pytest.fixture
def config() -> SandConfig:
    return SandConfig()
