"""Output paths named once (pipeline.paths): the Snakefile spells no results/ or reports/ path."""

from __future__ import annotations

import re
from pathlib import Path

from pipeline import paths as P

ROOT = Path(__file__).resolve().parents[1]


def test_snakefile_names_no_output_path() -> None:
    text = (ROOT / "Snakefile").read_text()
    assert not re.findall(r'"(?:results|reports)/', text)


def test_variant_paths() -> None:
    assert P.variant_paths(["basic", "noroll"], run="cw1") == [
        "results/cw1/path_basic.parquet",
        "results/cw1/path_noroll.parquet",
    ]
    assert P.variant_paths(["basic"]) == ["results/{run}/path_basic.parquet"]
