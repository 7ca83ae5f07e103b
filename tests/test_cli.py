"""The thin CLI: the E.17 budget command against a hand calculation, and clear errors."""

import subprocess
import sys


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline.cli", *args], capture_output=True, text=True
    )


def test_budget_matches_e17_by_hand():
    # e_y = 1 m after D = 1000 m at 10 m/s: |∫δω dt| < 2 e_y / D = 2 mrad; bias < 2 e_y v / D² = 2e-5 rad/s.
    res = run("budget", "--lateral-error", "1", "--distance", "1000", "--speed", "10")
    assert res.returncode == 0, res.stderr
    assert "2.000 mrad" in res.stdout
    assert "0.00115 °/s" in res.stdout  # 2e-5 rad/s in degrees


def test_inspect_names_a_missing_file():
    res = run("inspect", "no/such/file.mcap")
    assert res.returncode != 0
    assert "no/such/file.mcap" in res.stderr
