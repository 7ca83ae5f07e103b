"""Canonical tables: round trip, atomic rewrite, statistics, and the provenance hash."""

from __future__ import annotations

import hashlib
from pathlib import Path

import blake3
import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.io import tables
from pipeline.io.digest import sha256_file, source_hash_file
from pipeline.io.tables import read_table, write_table


def _speed(n: int, scale: float) -> dict[str, np.ndarray]:
    return {"t_ns": np.arange(n, dtype=np.int64) * 10_000_000, "speed_mps": np.full(n, scale)}


def test_round_trip_and_time_statistics_only(tmp_path: Path) -> None:
    p = tmp_path / "speed.parquet"
    cols = _speed(1000, 7.0)
    write_table(p, "speed", cols, {"source_blake3": "ab"})
    got, meta = read_table(p, "speed")
    np.testing.assert_array_equal(got["t_ns"], cols["t_ns"])
    np.testing.assert_array_equal(got["speed_mps"], cols["speed_mps"])
    assert meta["provenance"] == {"source_blake3": "ab"}
    rg = pq.ParquetFile(p).metadata.row_group(0)
    stats = {rg.column(i).path_in_schema: rg.column(i).is_stats_set for i in range(rg.num_columns)}
    assert stats == {"t_ns": True, "speed_mps": False}
    assert rg.column(0).statistics.min == 0 and rg.column(0).statistics.max == 999 * 10_000_000


def test_rewrite_replaces_whole_file_and_leaves_no_part(tmp_path: Path) -> None:
    p = tmp_path / "speed.parquet"
    write_table(p, "speed", _speed(1000, 7.0), {})
    write_table(p, "speed", _speed(10, 3.0), {})
    got, _ = read_table(p, "speed")
    assert len(got["t_ns"]) == 10 and (got["speed_mps"] == 3.0).all()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["speed.parquet"]


def test_failed_write_keeps_the_old_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "speed.parquet"
    write_table(p, "speed", _speed(100, 7.0), {})
    before = p.read_bytes()

    def half_then_fail(table, where, **_kw):  # a writer that dies after some bytes
        Path(where).write_bytes(b"PAR1 half a table")
        raise OSError("disk full")

    monkeypatch.setattr(tables.pq, "write_table", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        write_table(p, "speed", _speed(100, 3.0), {})
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["speed.parquet"]


def test_file_hashes_match_one_shot_hashes(tmp_path: Path) -> None:
    # 3 MiB + 17 bytes: whole blocks and a short last one.
    p = tmp_path / "blob.bin"
    data = np.random.default_rng(0).integers(0, 256, 3 * 2**20 + 17, dtype=np.uint8).tobytes()
    p.write_bytes(data)
    assert sha256_file(p) == hashlib.sha256(data).hexdigest()
    assert source_hash_file(p) == blake3.blake3(data).hexdigest()
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    assert sha256_file(empty) == hashlib.sha256(b"").hexdigest()
    # the published BLAKE3 hash of the empty input
    assert source_hash_file(empty) == (
        "af1349b9f5f9a1a6a0404dea36dcc9499bcb25c9adc112b7cc9a93cae41f3262"
    )


def test_sweep_table_has_one_schema(tmp_path) -> None:
    """The λ-sweep table is written and read through io.tables.SWEEP_SCHEMA (#18)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.io.tables import SWEEP_SCHEMA, TableError, read_sweep_table, write_sweep_table

    row = {f.name: [1.0] if pa.types.is_floating(f.type) else None for f in SWEEP_SCHEMA}
    row.update(run=["r"], direction=["cw"], algorithm=["basic"], roll_model=["pendulum"])
    row["on_road_first_lap"] = [True]
    write_sweep_table(row, tmp_path / "s.parquet", {"stage": "sweep"})
    t = read_sweep_table(tmp_path / "s.parquet")
    assert t.schema.names == SWEEP_SCHEMA.names and t.column("lambda").to_pylist() == [1.0]
    bad = pa.table({"run": ["r"], "lambda": [1.0]})
    pq.write_table(bad, tmp_path / "bad.parquet")
    with pytest.raises(TableError, match="not a sweep table"):
        read_sweep_table(tmp_path / "bad.parquet")
