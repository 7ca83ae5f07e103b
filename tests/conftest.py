"""Shared fixtures: the validated default config and small synthetic signals."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--fuzz-examples",
        type=int,
        default=None,
        metavar="N",
        help="run every hypothesis fuzz test (marker 'fuzz') with exactly N examples",
    )


def pytest_configure(config: pytest.Config) -> None:
    import _fuzz

    _fuzz.option = config.getoption("--fuzz-examples")


@pytest.fixture(scope="session")
def default_config() -> dict:
    from pipeline.config import load_config

    return load_config(ROOT / "config" / "config.yaml")
