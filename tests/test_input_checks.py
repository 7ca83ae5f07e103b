"""Start-up checks of real inputs (pipeline.input_checks via pipeline.workflow.check_runs): each
file the config names is opened and parsed before any job, and the error names key and file."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from _campaigns import tiny_config
from test_crossbow_capture import _truth, _write

from pipeline.input_checks import InputCheckError
from pipeline.io.mcap_ros2 import Channel, write_ros2_mcap
from pipeline.workflow import check_runs, validate_config

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "config" / "schema.yaml"
IMU, SPEED = "sensor_msgs/msg/Imu", "geometry_msgs/msg/TwistStamped"


def _real_run_config(run: dict) -> dict:
    cfg = tiny_config()
    validate_config(cfg, SCHEMA)
    cfg["runs"] = {"r": {"direction": "cw", "start": {"along_m": 40.0}, **run}}
    cfg["navigate"]["algorithms"] = ["basic", "noroll"]
    return cfg


def _mcap(path: Path, topics: dict[str, str], **opts) -> Path:
    t = np.arange(3, dtype=np.int64) * 10_000_000
    chans = [Channel(name, schema, [b"\0" * 8] * 3, t) for name, schema in topics.items()]
    write_ros2_mcap(path, chans, **opts)
    return path


def _check(cfg: dict) -> str:
    with pytest.raises(InputCheckError) as err:
        check_runs(copy.deepcopy(cfg))
    return str(err.value)


def test_mcap_with_the_named_topics_passes(tmp_path) -> None:
    p = _mcap(tmp_path / "ok.mcap", {"/imu/data": IMU, "/vehicle/speed": SPEED})
    check_runs(_real_run_config({"input": str(p)}))


def test_mcap_missing_the_speed_topic_is_refused_naming_key_file_and_topics(tmp_path) -> None:
    p = _mcap(
        tmp_path / "nospeed.mcap", {"/imu/data": IMU, "/gps/fix": "sensor_msgs/msg/NavSatFix"}
    )
    msg = _check(_real_run_config({"input": str(p)}))
    assert "ingest.topics.speed" in msg and str(p) in msg
    assert "'/vehicle/speed'" in msg and "/gps/fix [sensor_msgs/msg/NavSatFix]" in msg
    # ... unless the run takes its speed from the reference
    check_runs(_real_run_config({"input": str(p), "speed_from_reference": True}))


def test_per_run_topic_of_the_wrong_type_names_the_run_key(tmp_path) -> None:
    p = _mcap(tmp_path / "t.mcap", {"/imu": IMU, "/speed": SPEED})
    cfg = _real_run_config({"input": str(p), "topics": {"imu": "/speed", "speed": "/speed"}})
    msg = _check(cfg)
    assert "runs.r.topics.imu" in msg and SPEED in msg and IMU in msg


def test_auto_topic_with_two_candidates_is_refused(tmp_path) -> None:
    p = _mcap(tmp_path / "two.mcap", {"/imu_a": IMU, "/imu_b": IMU, "/vehicle/speed": SPEED})
    cfg = _real_run_config({"input": str(p)})
    cfg["ingest"]["topics"]["imu"] = None
    assert "2 topics" in _check(cfg)


@pytest.mark.parametrize(
    ("data", "want"),
    [
        (b"", "empty file"),
        (b"PK\x03\x04 not an mcap at all", "bad magic"),
        (b"\x89MCAP0\r\n\x01\x00", "no record after the MCAP magic"),
    ],
)
def test_not_an_mcap_is_refused_at_start_up(tmp_path, data: bytes, want: str) -> None:
    p = tmp_path / "bad.mcap"
    p.write_bytes(data)
    msg = _check(_real_run_config({"input": str(p)}))
    assert "config key runs.r.input" in msg and str(p) in msg and want in msg


def test_mcap_without_summary_is_left_to_ingest_salvage(tmp_path) -> None:
    p = _mcap(tmp_path / "full.mcap", {"/imu/data": IMU, "/vehicle/speed": SPEED})
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(p.read_bytes()[:-40])  # footer gone: a recorder that died
    check_runs(_real_run_config({"input": str(cut)}))


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("xb"), _truth(dur=20.0))


def test_crossbow_capture_and_companion_pass(capture) -> None:
    cap, log, _ = capture
    check_runs(
        _real_run_config({"input": str(cap), "format": "crossbow", "companion_log": str(log)})
    )


def test_crossbow_capture_without_packets_is_refused(tmp_path, capture) -> None:
    _, log, _ = capture
    junk = tmp_path / "junk.bin"
    junk.write_bytes(np.random.default_rng(1).integers(0, 0xFE, 4000, dtype=np.uint8).tobytes())
    cfg = _real_run_config({"input": str(junk), "format": "crossbow", "companion_log": str(log)})
    msg = _check(cfg)
    assert "runs.r.input" in msg and str(junk) in msg and "no valid 18-byte" in msg


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("# motonav companion log v1\n# clock: host\nt_ns,speed_mps\n1,0\n", "kind"),
        ("# motonav companion log v1\n# kind: wheel_ticks\nt_ns,count\n1,1\n", "increment_rad"),
        ("when,how_fast\n1,2\n", "no time column"),
    ],
)
def test_companion_log_header_errors_at_start_up(tmp_path, capture, text: str, want: str) -> None:
    cap, _, _ = capture
    log = tmp_path / "companion.csv"
    log.write_text(text)
    cfg = _real_run_config({"input": str(cap), "format": "crossbow", "companion_log": str(log)})
    msg = _check(cfg)
    assert "runs.r.companion_log" in msg and str(log) in msg and want in msg
    assert "motonav-probe" not in msg  # the temporary prefix file is not what the user named
