"""Stage ``ingest``: a raw log → canonical ``imu``, ``speed``, ``reference`` and ``wheel_ticks``
tables + ``qa.json``.

Every format goes through one skeleton (:func:`ingest`), in four steps:

1. **open**: what the raw files hold (an MCAP's topics and their types; a capture's packets
   and its companion log), checked before anything heavy is decoded;
2. **read** the streams: decode, the timing contract (``ingest.timing``), non-finite samples,
   the sensor flags (``ingest.sanity``);
3. **align**: the mounting rotation (sensor frame → vehicle FLU → body FRD) and the clocks (a
   companion or reference stream shifted onto the IMU's time base);
4. **write** the tables and the QA (:func:`pipeline.stages.ingest_common.write_run`).

A format is a :class:`Reader`: one module with the four step functions, sharing a state object
between them (:mod:`pipeline.stages.ingest_mcap` for ROS 2 MCAP logs,
:mod:`pipeline.stages.ingest_crossbow` for Crossbow IMU300CC captures), and one line in
:data:`READERS`. Reference poses go from ENU to NED (:mod:`pipeline.frames`). ``qa.json``
holds, per stream, sample rates, gaps, dropped or invalid packets and messages, salvage, time
span and clock offset.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.stages.ingest_common import RunTables, write_run
from pipeline.stages.ingest_mcap import imu_mcap_to_table
from pipeline.stages.registry import Arg, Param, Stage

__all__ = ["READERS", "Reader", "imu_mcap_to_table", "ingest", "ingest_crossbow", "ingest_mcap"]


@dataclass(frozen=True)
class Reader:
    """One raw-log format as the skeleton's steps; each takes the state ``open`` returned."""

    open: Callable[[str, dict[str, Any], dict[str, Any]], Any]  # (src, ingest params, run)
    read: Callable[[Any], None]
    align: Callable[[Any], None]
    tables: Callable[[Any], RunTables]


def _mcap() -> Reader:
    from pipeline.stages import ingest_mcap as m

    return Reader(m.open_mcap, m.read_mcap, m.align_mcap, m.mcap_tables)


def _crossbow() -> Reader:
    from pipeline.stages import ingest_crossbow as x

    return Reader(x.open_crossbow, x.read_crossbow_streams, x.align_crossbow, x.crossbow_tables)


#: ``runs.<run>.format`` → its reader (built on first use: a job imports only its format).
READERS: dict[str, Callable[[], Reader]] = {"mcap": _mcap, "crossbow": _crossbow}


def ingest(
    src: str | Path, out_dir: str | Path, params: dict[str, Any], run: dict[str, Any]
) -> None:
    """Ingest one run's raw log with the reader of ``run['format']`` (default ``mcap``).

    ``params`` is the ``ingest`` config section, ``run`` the run's section (a capture's with its
    ``companion_log``)."""
    fmt = run.get("format", "mcap")
    if fmt not in READERS:
        raise ValueError(f"runs.<run>.format = {fmt!r}: no reader; formats: {sorted(READERS)}")
    reader = READERS[fmt]()
    state = reader.open(str(src), params, run)
    reader.read(state)
    reader.align(state)
    write_run(Path(out_dir), reader.tables(state))


def ingest_mcap(
    src: str | Path,
    out_dir: str | Path,
    params: dict[str, Any],
    run: dict[str, Any] | None = None,
) -> None:
    """An MCAP log's tables (:mod:`pipeline.stages.ingest_mcap`). The reference table is empty
    (with its provenance saying why) when no reference topic is configured; a mounting or clock
    offset of ``estimate`` is found from the log itself (:mod:`pipeline.stages.alignment`)."""
    ingest(src, out_dir, params, {**(run or {}), "format": "mcap"})


def ingest_crossbow(
    capture: str | Path,
    companion: str | Path,
    out_dir: str | Path,
    params: dict[str, Any],
    run: dict[str, Any],
) -> None:
    """A Crossbow capture and its companion log's tables (:mod:`pipeline.stages.ingest_crossbow`).

    IMU times are put on the companion log's host clock as t_host = t_imu + offset, with the
    offset from ``run['clock_offset_ns']`` or, when that is ``"estimate"``, by cross-correlating
    motion onset (:func:`pipeline.io.companion_log.estimate_clock_offset`)."""
    ingest(capture, out_dir, params, {**run, "format": "crossbow", "companion_log": companion})


# --------------------------------------------------------------------------------------------
# Stage contract (pipeline.stages.registry)
# --------------------------------------------------------------------------------------------
def _ingest_run(cfg: dict[str, Any], run_id: str | None) -> dict[str, Any]:
    """The run's config with its format, and the companion log of a capture, filled in."""
    from pipeline.runs import companion_log, run_format

    run = {**cfg["runs"][run_id], "format": run_format(cfg["runs"][run_id])}
    if run["format"] == "crossbow":
        run["companion_log"] = companion_log(cfg, run_id)
    return run


STAGES = (
    Stage(
        name="ingest",
        help="MCAP log -> imu, speed, reference tables",
        inputs=(Arg("--input"),),
        outputs=(Arg("--out-dir"),),
        params=(Param("ingest", dict, "ingest"), Param("run", dict, _ingest_run, per_run=True)),
        call=lambda a, p: ingest(a.input, a.out_dir, p["ingest"], p["run"]),
    ),
)
