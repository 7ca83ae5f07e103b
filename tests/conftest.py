"""Shared fixtures: the validated default config and small synthetic signals."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

# The README's test command gives the same result on every run: each hypothesis test draws the
# examples a hash of the test itself seeds (derandomize), and no example database replays what
# an earlier run on this machine found. To explore new examples for as long as one wants:
#   pytest -m fuzz -n 0 --hypothesis-profile explore --fuzz-examples 20000
# (a failure prints the seed and a @reproduce_failure blob to keep as an @example).
settings.register_profile("repeatable", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, database=None, print_blob=True)
settings.load_profile("repeatable")

ROOT = Path(__file__).resolve().parents[1]


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """``-n auto``: one worker per core, and one more where the SLURM test will run.

    That test's worker spends its 6-7 minutes waiting on the one-node cluster's queue and status
    polls (about 2.5 CPU minutes in all), so with a worker per core the other tests would have
    one core for that long. The extra worker keeps both busy (issue #28)."""
    import os
    import shutil

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (cores or 1) + (1 if shutil.which("sbatch") else 0)


#: The modules that run whole campaigns, minutes each (``--durations``), collected first: xdist
#: hands each worker a module at a time in collection order, and one of these picked up last
#: would run on alone while the other workers sit idle (#28).
FIRST_MODULES = (
    "test_archive.py",
    "test_workflow_e2e.py",
    "test_slurm.py",
    "test_lambda_study.py",
    "test_coverage.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(FIRST_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable within a module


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
