"""Plain CSV speed / tick logs from common loggers (pipeline.io.companion_csv)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pipeline.io.companion_csv import read_any_companion, read_companion_csv
from pipeline.io.companion_log import CompanionLogError, write_companion_log


def test_columns_by_name_and_units(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("time_ms;speed_kmh\n0;0\n20;36\n40;72\n")
    log = read_companion_csv(p)
    assert log.kind == "speed"
    np.testing.assert_array_equal(log.t_ns, [0, 20_000_000, 40_000_000])
    np.testing.assert_allclose(log.values, [0.0, 10.0, 20.0])  # km/h -> m/s


def test_a_column_map_for_ticks(tmp_path):
    p = tmp_path / "ticks.csv"
    p.write_text("# logger v3\nstamp,n,other\n1.0,5,x\n1.5,9,y\n")
    m = {"time_column": "stamp", "time_unit": "s", "ticks_column": "n", "increment_rad": 0.13}
    log = read_companion_csv(p, m)
    assert log.kind == "wheel_ticks" and log.increment_rad == 0.13
    np.testing.assert_array_equal(log.t_ns, [1_000_000_000, 1_500_000_000])
    np.testing.assert_array_equal(log.values, [5, 9])


def test_bad_rows_are_skipped_with_their_line_numbers(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t_s,speed_mps\n0,1\n0.1,1e300\n0.2,nan\n1e20,1\n0.3,abc\n0.4,2\n")
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        log = read_companion_csv(p)
    np.testing.assert_allclose(log.values, [1.0, 2.0])
    assert [n for n, _ in log.malformed] == [3, 4, 5, 6]


def test_a_header_without_known_columns_names_what_it_found(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(CompanionLogError, match=r"x\.csv: no time column among \['a', 'b'\]"):
        read_companion_csv(p)


def test_v1_logs_still_read_as_v1(tmp_path):
    p = tmp_path / "v1.csv"
    write_companion_log(p, "speed", np.array([0, 10_000_000]), np.array([0.0, 1.5]))
    log = read_any_companion(p)
    assert log.meta.get("format") != "csv"
    np.testing.assert_allclose(log.values, [0.0, 1.5])


def test_crossbow_ingest_takes_a_plain_csv(tmp_path, default_config):
    """The simulator's v1 companion log rewritten as a logger's t_s,speed_kmh CSV ingests to the
    same speed table."""
    from pipeline.config import stage_params
    from pipeline.io.companion_log import read_companion_log
    from pipeline.io.tables import read_table
    from pipeline.stages.ingest import ingest
    from pipeline.stages.simulate import simulate_crossbow

    p = stage_params(default_config, "simulate-crossbow", "cw1")
    p["run"] = {**p["run"], "simulate": {**p["run"]["simulate"], "laps": 0.3, "format": "crossbow"}}
    cap, v1 = tmp_path / "r.xbow", tmp_path / "r.companion.csv"
    # A flat road: on a 0.3-lap run the grade's g·sin γ in the forward accelerometer weakens the
    # accel/d(speed)/dt correlation the clock-offset estimate needs below its quality bar.
    sim = {**p["simulation"], "effects": {**p["simulation"]["effects"], "road": False}}
    simulate_crossbow(cap, v1, "cw1", p["run"], p["survey"], sim, p["t0_ns"])
    log = read_companion_log(v1)
    plain = tmp_path / "plain.csv"
    rows = [f"{t * 1e-9:.9f},{v * 3.6:.9f}" for t, v in zip(log.t_ns, log.values, strict=True)]
    plain.write_text("t_s,speed_kmh\n" + "\n".join(rows) + "\n")
    run = {"format": "crossbow", "clock_offset_ns": "estimate"}
    ingest(cap, tmp_path / "a", default_config["ingest"], {**run, "companion_log": str(v1)})
    ingest(cap, tmp_path / "b", default_config["ingest"], {**run, "companion_log": str(plain)})
    a, _ = read_table(tmp_path / "a" / "speed.parquet", "speed")
    b, meta = read_table(tmp_path / "b" / "speed.parquet", "speed")
    assert meta["provenance"]["reader"] == "pipeline.io.companion_csv (speed)"
    v1_reader = read_table(tmp_path / "a" / "speed.parquet", "speed")[1]["provenance"]["reader"]
    assert v1_reader == "pipeline.io.companion_log (speed)"
    imu_reader = read_table(tmp_path / "a" / "imu.parquet", "imu")[1]["provenance"]["reader"]
    assert imu_reader == "pipeline.io.crossbow (18-byte scaled-mode packets)"
    np.testing.assert_allclose(b["speed_mps"], a["speed_mps"], atol=1e-8)
    np.testing.assert_allclose(b["t_ns"], a["t_ns"], atol=2)
