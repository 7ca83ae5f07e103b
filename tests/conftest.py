"""Shared fixtures: the validated default config and small synthetic signals."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def default_config() -> dict:
    from pipeline.config import load_config

    return load_config(ROOT / "config" / "config.yaml")
