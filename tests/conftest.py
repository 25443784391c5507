"""Shared fixtures and hypothesis settings (seeded: every run draws the same examples)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

from mcserver.config import Config, default_config

settings.register_profile(
    "mcserver",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("mcserver")


@pytest.fixture(scope="session")
def cfg() -> Config:
    """The built-in (thesis) configuration."""
    return default_config()
