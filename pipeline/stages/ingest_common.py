"""What every ingest reader shares: the run's tables as a reader hands them over, their writer,
and the per-stream QA (rates, span, gaps) of ``qa.json``. See :mod:`pipeline.stages.ingest`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.io.tables import write_table

#: The canonical tables every ingest writes, in order (an absent stream is an empty table whose
#: provenance says why).
TABLES = ("imu", "speed", "reference", "wheel_ticks")


@dataclass
class RunTables:
    """A reader's result: each canonical table's (columns, provenance), and ``qa.json``."""

    tables: dict[str, tuple[dict[str, np.ndarray], dict[str, Any]]]
    qa: dict[str, Any]


def write_run(out: Path, run: RunTables) -> None:
    """Write the four canonical tables and ``qa.json`` into the run's folder."""
    for name in TABLES:
        cols, prov = run.tables[name]
        write_table(out / f"{name}.parquet", name, cols, prov)
    write_qa(out / "qa.json", run.qa)


def write_qa(path: Path, qa: dict[str, Any]) -> None:
    path.write_text(json.dumps(qa, indent=1, sort_keys=True, default=float) + "\n")


def stream_qa(t_ns: np.ndarray, **extra: Any) -> dict[str, Any]:
    """Rate (median and mean), span and gaps (spacing > 5× the median, > 0.5 s, > 2 s) of one
    time-stamped stream."""
    t = np.asarray(t_ns, dtype=np.int64)
    qa: dict[str, Any] = {"samples": int(t.size)}
    if t.size >= 2:
        dt = np.diff(t)
        med = float(np.median(dt))
        big = dt > 5 * med
        qa.update(
            rate_hz=1e9 / med if med > 0 else None,
            span_s=(int(t[-1]) - int(t[0])) * 1e-9,
            gaps=int(big.sum()),
            gap_total_s=float(dt[big].sum() * 1e-9),
            largest_gap_s=float(dt.max() * 1e-9) if big.any() else 0.0,
            non_increasing_stamps=int((dt <= 0).sum()),
            # The median spacing hides an irregular stream (a phone's 42 Hz IMU reads 50 Hz
            # by its median): the mean rate and gaps by absolute thresholds say what it is.
            rate_mean_hz=(t.size - 1) / ((int(t[-1]) - int(t[0])) * 1e-9) if t[-1] > t[0] else None,
            gaps_over_0_5s=int((dt > 500_000_000).sum()),
            gaps_over_2s=int((dt > 2_000_000_000).sum()),
        )
    qa.update(extra)
    return qa
