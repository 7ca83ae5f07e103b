"""Do the ± hold? The Monte-Carlo check of issue #26 (item 3) over 100 simulated short logs.

Each case (:func:`pipeline.coverage.draw_case`) draws its route (one-way block laps either
way, a figure of eight, a weave, on toroidal tyres), mounting (a phone flat at any yaw among
them), side-stand lean, clock offsets of 0-1.5 s, a 1 or 10 Hz GNSS, gyro bias with and without
rest, and a speed scale; the estimators run as ``motonav init`` runs them. For every estimate
that carries a ±, the truth must lie within 2σ in 85-99 % of the cases and the mean error must
stay below half the median σ. ``benchmarks/bench_coverage.py`` runs more cases (the same first
100: a case depends only on its index and the seed) and writes the README's table.

About a minute on one core (0.5-0.7 s a case).
"""

from __future__ import annotations

import pytest

from pipeline.coverage import (
    COVERAGE_RANGE,
    ESTIMATES,
    coverage_table,
    format_table,
    monte_carlo,
)

CASES = 100
SEED = 0
#: An estimate must come with a ± in at least this many of the cases to be judged at all.
MIN_CASES = 40


@pytest.fixture(scope="module")
def results(default_config):
    return monte_carlo(default_config, CASES, SEED)


@pytest.fixture(scope="module")
def table(results):
    return {r["estimate"]: r for r in coverage_table(results)}


def _missing(row: dict) -> tuple[int, int]:
    """(refused or without ±, not used): the gyro bias takes one of its two ways per case, so
    "not used" is no refusal."""
    not_used = sum(n for why, n in row["without"].items() if why.startswith("not used"))
    return sum(row["without"].values()) - not_used, not_used


def test_every_estimate_is_tabulated(table, results):
    assert len(results) >= 100
    assert set(table) == {name for name, _, _ in ESTIMATES}
    for row in table.values():
        assert row["n"] + sum(row["without"].values()) == len(results)


@pytest.mark.parametrize("name", [e[0] for e in ESTIMATES])
def test_produced_in_enough_cases_and_refusals_have_reasons(table, name):
    row = table[name]
    missing, not_used = _missing(row)
    assert row["n"] >= MIN_CASES, format_table(list(table.values()), CASES, SEED)
    # Refused (or given without a ±) in a minority of the cases it was tried in.
    assert missing < row["n"], format_table(list(table.values()), CASES, SEED)
    assert row["n"] + missing + not_used == CASES
    for why in row["without"]:
        head, _, reason = why.partition(":")
        assert head in ("refused", "no ±", "not used"), why
        assert reason.strip(), f"{name}: a refusal without a reason ({why!r})"


@pytest.mark.parametrize("name", [e[0] for e in ESTIMATES])
def test_truth_within_two_sigma_in_85_to_99_percent(table, name):
    row = table[name]
    lo, hi = COVERAGE_RANGE
    assert lo <= row["coverage"] <= hi, format_table(list(table.values()), CASES, SEED)


@pytest.mark.parametrize("name", [e[0] for e in ESTIMATES])
def test_mean_error_below_half_the_median_sigma(table, name):
    row = table[name]
    assert abs(row["mean_error"]) < 0.5 * row["median_sigma"], format_table(
        list(table.values()), CASES, SEED
    )


def test_same_cases_and_seed_give_the_same_table(default_config, results):
    """Cases are drawn from (seed, index) alone: a rerun of the first three gives the same
    results, and a different seed other cases."""
    again = monte_carlo(default_config, 3, SEED)
    assert again == results[:3]
    assert format_table(coverage_table(again), 3, SEED) == format_table(
        coverage_table(results[:3]), 3, SEED
    )
    other = monte_carlo(default_config, 1, SEED + 1)
    assert other[0] != results[0]
