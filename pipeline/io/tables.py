"""Canonical tables: fixed Arrow schemas with units and frames, written as Parquet with provenance.

Every stage reads and writes these tables only. Field metadata carries ``unit``, ``frame`` and a
``description``; the file metadata key ``motonav`` holds JSON with the table name, the schema
version and the provenance of the data (source file and its BLAKE3 hash, reader, messages
read/dropped, and whatever the producing stage adds). Writing is deterministic: the same columns
and provenance give the same bytes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import TableError

SCHEMA_VERSION = "1"

_NED = "navigation NED (x north, y east, z down)"
_FRD = "body FRD (x forward, y right, z down)"


def _f(
    name: str, typ: pa.DataType, unit: str, frame: str, description: str, nullable: bool = False
) -> pa.Field:
    meta = {"unit": unit, "frame": frame, "description": description}
    return pa.field(name, typ, nullable=nullable, metadata={k: v.encode() for k, v in meta.items()})


_T = _f("t_ns", pa.int64(), "ns", "-", "time stamp on the run's single clock")

SCHEMAS: dict[str, pa.Schema] = {
    "imu": pa.schema(
        [_T]
        + [
            _f(f"gyro_{a}", pa.float64(), "rad/s", _FRD, f"angular rate about body {a}")
            for a in "xyz"
        ]
        + [
            _f(
                f"accel_{a}",
                pa.float64(),
                "m/s^2",
                _FRD,
                f"specific force f = a - g along body {a}",
            )
            for a in "xyz"
        ]
    ),
    "speed": pa.schema([_T, _f("speed_mps", pa.float64(), "m/s", "body x", "forward speed u")]),
    "reference": pa.schema(
        [
            _T,
            _f("x_m", pa.float64(), "m", _NED, "north position"),
            _f("y_m", pa.float64(), "m", _NED, "east position"),
            _f("yaw_rad", pa.float64(), "rad", _NED, "yaw ψ about z-down, from north towards east"),
            _f(
                "roll_rad",
                pa.float64(),
                "rad",
                _FRD,
                "roll φ, right side down positive (NaN if unknown)",
            ),
            _f(
                "pitch_rad", pa.float64(), "rad", _FRD, "pitch θ, nose up positive (NaN if unknown)"
            ),
        ]
    ),
    "wheel_ticks": pa.schema(
        [
            _T,
            _f("count", pa.int64(), "-", "-", "cumulative count of rear-wheel ticks"),
            _f("increment_rad", pa.float64(), "rad", "wheel", "wheel rotation Φ per tick (E.1)"),
        ]
    ),
    "signals": pa.schema(
        [
            _T,
            _f(
                "speed_mps",
                pa.float64(),
                "m/s",
                "body x",
                "forward speed u at the IMU time stamps (configured source)",
            ),
            _f(
                "speed_accel_mps",
                pa.float64(),
                "m/s",
                "body x",
                "forward speed from the integrated forward accelerometer with the rest adjustment (Fig. 11)",
            ),
            _f(
                "speed_circuit_mps",
                pa.float64(),
                "m/s",
                "body x",
                "speed-circuit signal at the IMU time stamps, residual at rest suppressed (Fig. 16)",
            ),
        ]
        + [
            _f(f"gyro_{a}", pa.float64(), "rad/s", _FRD, f"filtered, de-biased rate about body {a}")
            for a in "xyz"
        ]
        + [
            _f(f"accel_{a}", pa.float64(), "m/s^2", _FRD, f"filtered specific force along body {a}")
            for a in "xyz"
        ]
        + [_f("stationary", pa.bool_(), "-", "-", "sample lies in a detected rest interval")]
    ),
    "path": pa.schema(
        [
            _T,
            _f("x_m", pa.float64(), "m", _NED, "north position"),
            _f("y_m", pa.float64(), "m", _NED, "east position"),
            _f("yaw_rad", pa.float64(), "rad", _NED, "yaw ψ (unwrapped)"),
            _f("roll_rad", pa.float64(), "rad", _FRD, "estimated roll φ"),
            _f("speed_mps", pa.float64(), "m/s", "body x", "forward speed u used"),
        ]
    ),
    # One row per (variant, outage window): issue #27's GNSS-outage score (stage outages).
    "outages": pa.schema(
        [
            _f("run", pa.string(), "-", "-", "run id"),
            _f("variant", pa.string(), "-", "-", "path variant or baseline"),
            _f("outage_s", pa.float64(), "s", "-", "outage length"),
            _f(
                "t_start_ns",
                pa.int64(),
                "ns",
                "-",
                "outage start: the path takes the reference's pose",
            ),
            _f("t_end_ns", pa.int64(), "ns", "-", "outage end: where the error is taken"),
            _f("error_m", pa.float64(), "m", _NED, "horizontal position error at the end"),
            _f(
                "along_track_m",
                pa.float64(),
                "m",
                "reference track",
                "error along the reference's direction of travel at the end, positive ahead",
            ),
            _f(
                "cross_track_m",
                pa.float64(),
                "m",
                "reference track",
                "error across the reference's direction of travel, positive to the right",
            ),
            _f("calibrated", pa.bool_(), "-", "-", "the variant's calibration was applied"),
            _f(
                "scored",
                pa.bool_(),
                "-",
                "-",
                "the window uses no sample its calibration used and the reference is valid at both ends",
            ),
        ]
    ),
}


_WRITE_BATCH_ROWS = 1 << 16


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def empty_columns(name: str) -> dict[str, np.ndarray]:
    """Zero-row columns of the canonical table ``name`` (a stream the log does not have)."""
    return {
        f.name: np.zeros(0, dtype=object if f.type == pa.string() else f.type.to_pandas_dtype())
        for f in SCHEMAS[name]
    }


def write_table(
    path: str | Path, name: str, columns: dict[str, np.ndarray], provenance: dict[str, Any]
) -> None:
    """Write ``columns`` as the canonical table ``name`` with ``provenance`` in the file metadata."""
    schema = SCHEMAS[name]
    missing = [f.name for f in schema if f.name not in columns]
    extra = sorted(set(columns) - set(schema.names))
    if missing or extra:
        raise TableError(f"table {name!r}: missing columns {missing}, unexpected columns {extra}")
    arrays = [pa.array(np.asarray(columns[f.name]), type=f.type) for f in schema]
    meta = {"table": name, "schema_version": SCHEMA_VERSION, "provenance": _jsonable(provenance)}
    schema = schema.with_metadata({"motonav": json.dumps(meta, sort_keys=True)})
    table = pa.Table.from_arrays(arrays, schema=schema)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Canonical tables are numeric time series whose values hardly repeat: a dictionary is never
    # kept, and trying one first made the write 5x slower (660 ns per IMU row). No compression:
    # noisy floats barely compress (200 k IMU rows: zstd 10.0 MB, snappy 10.8 MB, none 11.2 MB)
    # and even snappy costs a quarter of the write (70 vs 56 ns per row to a file here).
    # Min/max statistics only for the time column, the one anyone filters row groups by: for
    # the float columns they cost 5 ns per IMU row and would never prune anything.
    #
    # Values go to the page encoder 64 Ki rows at a time, not 1 Ki (the default): a quarter of
    # the write's CPU (20 → 15.5 ns per IMU row); pages are still cut near 1 MiB.
    #
    # Written to a temporary name and renamed, so no reader ever sees half a table. The old
    # table is unlinked first rather than replaced or truncated: ext4 (auto_da_alloc) forces an
    # immediate write-back of a file written over another one, which made a rewrite 1.5x slower
    # (36 vs 23 ns per IMU row).
    part = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        pq.write_table(
            table,
            part,
            compression="none",
            use_dictionary=False,
            write_statistics=[f.name for f in schema if f.name == "t_ns"],
            write_batch_size=_WRITE_BATCH_ROWS,
        )
        path.unlink(missing_ok=True)
        part.rename(path)
    finally:
        part.unlink(missing_ok=True)


#: Tables whose rows are samples in time: their ``t_ns`` must strictly increase.
TIME_SERIES = frozenset({"imu", "speed", "reference", "wheel_ticks", "signals", "path"})


def check_increasing(path: str | Path, name: str, t_ns: np.ndarray) -> None:
    """Refuse a time-series table whose stamps repeat or go back, naming the file and the row:
    every stage divides by sample spacings (rates, filters, integrals), and a zero one would
    stop it with a ZeroDivisionError or spread NaN instead of saying what is wrong."""
    if name not in TIME_SERIES or t_ns.size < 2:
        return
    bad = np.flatnonzero(np.diff(np.asarray(t_ns, np.int64)) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise TableError(
            f"{path}: table {name!r}: t_ns does not increase at row {i} ({int(t_ns[i])} ns "
            f"after {int(t_ns[i - 1])} ns); {bad.size} of {t_ns.size} rows do not",
            file=str(path),
            place=f"row {i}",
        )


def read_table(path: str | Path, name: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a canonical table: (columns as numpy arrays, the ``motonav`` metadata); a
    time-series table's stamps are checked to increase (:func:`check_increasing`)."""
    table = _read_whole(path)
    meta = _table_meta(path, name, table.schema)
    cols = {c: table.column(c).to_numpy() for c in table.schema.names}
    if "t_ns" in cols:
        check_increasing(path, name, cols["t_ns"])
    return cols, meta


def _read_whole(path: str | Path) -> pa.Table:
    """The whole file as one table. Through ``ParquetFile``, not ``pq.read_table``: that goes
    through ``pyarrow.dataset``, whose import costs every job that reads a table 70 ms."""
    with pq.ParquetFile(path) as pf:
        return pf.read()


def _table_meta(path: str | Path, name: str, schema: pa.Schema) -> dict[str, Any]:
    """The ``motonav`` metadata of the file at ``path``, checked to be canonical table ``name``."""
    raw = (schema.metadata or {}).get(b"motonav")
    if raw is None:
        raise TableError(f"{path}: not a motonav table (no 'motonav' file metadata)")
    meta = json.loads(raw)
    if meta.get("table") != name:
        raise TableError(f"{path}: expected table {name!r}, found {meta.get('table')!r}")
    if schema.names != SCHEMAS[name].names:
        raise TableError(f"{path}: columns {schema.names} differ from the {name!r} schema")
    return meta


#: Rows per Arrow batch and bytes of the file read at a time in :func:`read_columns`.
_READ_BATCH_ROWS = 65_536
_READ_BUFFER_BYTES = 1 << 20


def read_columns(
    path: str | Path, name: str, columns: Sequence[str]
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read some numeric or boolean columns of a canonical table, for long tables.

    The same values as :func:`read_table` (as writable arrays), but the rows come a batch at a
    time into arrays allocated once, so memory grows by the arrays alone: a whole table read
    through Arrow raised RSS by ~3x its size (decoded chunks, their concatenation, and what
    Arrow's allocator keeps of both after they are freed).
    """
    # Pages are streamed through a small buffer: pre-buffering reads whole column chunks (a
    # table is one row group) into memory first.
    with pq.ParquetFile(path, buffer_size=_READ_BUFFER_BYTES, pre_buffer=False) as pf:
        schema = pf.schema_arrow
        meta = _table_meta(path, name, schema)
        unknown = sorted(set(columns) - set(schema.names))
        if unknown:
            raise TableError(f"{path}: table {name!r} has no columns {unknown}")
        n = pf.metadata.num_rows
        out = {c: np.empty(n, dtype=schema.field(c).type.to_pandas_dtype()) for c in columns}
        start = 0
        for batch in pf.iter_batches(_READ_BATCH_ROWS, columns=list(columns), use_threads=False):
            stop = start + batch.num_rows
            if stop > n:  # the row count the footer states is what was allocated
                raise TableError(f"{path}: more rows than the {n} its footer states")
            for c, col in zip(columns, batch.columns, strict=True):
                if col.null_count:
                    raise TableError(f"{path}: column {c!r} holds nulls")
                out[c][start:stop] = col.to_numpy(zero_copy_only=False)
            start = stop
    if start != n:
        raise TableError(f"{path}: {start} rows read, its footer states {n}")
    if "t_ns" in out:
        check_increasing(path, name, out["t_ns"])
    return out, meta


# --------------------------------------------------------------------------------------------
# The λ-sweep table (one row per path variant and λ; per run and for the campaign)
# --------------------------------------------------------------------------------------------
#: Columns of ``sweep_lambda.parquet``, in order. No field metadata: the table is a tidy list of
#: scores (units in the names), written as the sweep always wrote it, so outputs stay identical.
SWEEP_SCHEMA = pa.schema(
    [
        ("run", pa.string()),
        ("direction", pa.string()),
        ("algorithm", pa.string()),
        ("roll_model", pa.string()),
        ("lambda", pa.float64()),
        ("cutoff_hz", pa.float64()),
        ("crossover_hz", pa.float64()),
        ("duration_s", pa.float64()),
        ("xte_rms_m", pa.float64()),
        ("xte_p95_m", pa.float64()),
        ("xte_max_m", pa.float64()),
        ("on_road_fraction", pa.float64()),
        ("time_to_leave_road_s", pa.float64()),
        ("distance_to_leave_road_m", pa.float64()),
        ("on_road_first_lap", pa.bool_()),
        ("position_error_mean_m", pa.float64()),
        ("position_error_rms_m", pa.float64()),
        ("position_error_final_m", pa.float64()),
        # p95 end error of simulated GNSS outages (issue #27; NaN unless sweep.objective: outage)
        ("outage_p95_m", pa.float64()),
    ]
)


def write_sweep_table(table: pa.Table | dict[str, list], path: str | Path, meta: dict) -> None:
    """Write a sweep table (columns of :data:`SWEEP_SCHEMA`) with ``meta`` as its ``motonav``
    file metadata (zstd, as every sweep table)."""
    if isinstance(table, dict):
        table = pa.table(table, schema=SWEEP_SCHEMA)
    elif table.schema.remove_metadata() != SWEEP_SCHEMA:
        raise TableError(f"{path}: sweep table columns {table.schema.names} are not the sweep's")
    table = table.replace_schema_metadata({"motonav": json.dumps(meta, sort_keys=True)})
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="zstd")


def read_sweep_table(path: str | Path) -> pa.Table:
    """A sweep table, checked against :data:`SWEEP_SCHEMA` (its file metadata kept)."""
    table = _read_whole(path)
    if table.schema.remove_metadata() != SWEEP_SCHEMA:
        raise TableError(
            f"{path}: not a sweep table (columns {table.schema.names})", file=str(path)
        )
    return table
