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


def test_the_executable_hides_pandas_from_pyarrow_and_main_does_not():
    """console_main (the ``motonav`` executable) makes pandas unimportable in its process, so
    pyarrow's array conversions do not import it (0.2-0.35 s per job); main() called in a
    process of one's own leaves its imports alone."""
    code = (
        "import sys, numpy as np, pyarrow as pa\n"
        "import pipeline.cli as c\n"
        "def probe():\n"
        "    pa.array(np.zeros(3)).to_numpy()\n"
        "    try:\n"
        "        import pandas  # noqa: F401\n"
        "        importable = True\n"
        "    except ModuleNotFoundError:\n"
        "        importable = False\n"
        "    print('pandas' in sys.modules, importable)\n"
        "    return 0\n"
        "c.main = probe\n"
        "sys.exit(c.console_main())\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["False", "False"]
    before = list(sys.meta_path)
    from pipeline.cli import main

    assert main(["budget", "--lateral-error", "1", "--distance", "1000", "--speed", "10"]) == 0
    assert sys.meta_path == before
