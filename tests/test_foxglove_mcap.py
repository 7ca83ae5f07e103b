"""Foxglove MCAP export: read back with the ``mcap`` reader, every message validated against the
JSON Schema its channel declares, poses and fixes against an independent NED → ENU / geodetic
conversion, log times on the tables' clock, topics present or absent as the run has them."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from pipeline.campaign import survey_from_config
from pipeline.io.foxglove_mcap import Topic, decimate, write_foxglove_mcap
from pipeline.io.geodesy import geodetic_to_ned
from pipeline.io.tables import empty_columns, write_table
from pipeline.stages.export_foxglove import export_foxglove

SURVEY = {
    "length_m": 167.0,
    "width_m": 124.0,
    "road_width_m": 7.3,
    "corner_radius_m": 10.0,
    "origin_en_m": [0.0, 0.0],
    "heading_deg": 90.0,
}
ORIGIN = [48.0, 11.5, 520.0]
T0 = 1_700_000_000_123_456_789  # a log's own clock, not 0


def _path(t, phase=0.0):
    """A turning path (NED): a circle of 40 m, yaw from north towards east along the travel."""
    s = (t - T0) * 1e-9
    a = 0.2 * s + phase
    return {
        "t_ns": t,
        "x_m": 40.0 * np.sin(a),
        "y_m": 40.0 * (1.0 - np.cos(a)),
        "yaw_rad": a,  # d(x, y)/da = (cos a, sin a): heading a from north towards east
        "roll_rad": np.full(t.size, 0.1),
        "speed_mps": np.full(t.size, 8.0),
    }


def _tables(tmp_path, *, origin_in="provenance", reference=True):
    t = T0 + np.arange(1000, dtype=np.int64) * 10_000_000  # 100 Hz for 10 s
    paths = {}
    for name, phase in (("basic", 0.0), ("noroll", 0.01)):
        write_table(tmp_path / f"path_{name}.parquet", "path", _path(t, phase), {"test": True})
        paths[name] = str(tmp_path / f"path_{name}.parquet")
    write_table(
        tmp_path / "path_refined.parquet",
        "path",
        empty_columns("path"),
        {"skipped": "no wheel ticks"},
    )
    paths["refined"] = str(tmp_path / "path_refined.parquet")
    tr = T0 + np.arange(100, dtype=np.int64) * 100_000_000  # 10 Hz
    if reference:
        p = _path(tr, 0.02)
        ref = {k: p[k] for k in ("t_ns", "x_m", "y_m", "yaw_rad")}
        ref["roll_rad"] = np.full(tr.size, np.nan)  # unknown: left out of the series
        ref["pitch_rad"] = np.full(tr.size, np.nan)
    else:
        ref = empty_columns("reference")
    prov = {"gnss_origin": ORIGIN} if origin_in == "provenance" else {"test": True}
    write_table(tmp_path / "reference.parquet", "reference", ref, prov)
    sig = {k: np.zeros(t.size) for k in empty_columns("signals")}
    sig["t_ns"] = t
    sig["gyro_z"] = np.full(t.size, 0.2)
    sig["speed_mps"] = np.full(t.size, 8.0)
    sig["stationary"] = np.zeros(t.size, bool)
    write_table(tmp_path / "signals.parquet", "signals", sig, {"test": True})
    params = {
        "run_id": "r1",
        "run": {"direction": "cw"},
        "survey": SURVEY,
        "ingest": {"gnss_origin": ORIGIN} if origin_in == "config" else {},
    }
    return paths, str(tmp_path / "reference.parquet"), str(tmp_path / "signals.parquet"), params


def _read(path):
    """{topic: [(log_time, message dict)]} with every message validated against its schema."""
    out: dict[str, list] = {}
    validators = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            if schema.id not in validators:
                doc = json.loads(schema.data)
                assert doc["title"] == schema.name
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
                validators[schema.id] = cls(doc)
            msg = json.loads(message.data)
            validators[schema.id].validate(msg)
            assert message.publish_time == message.log_time
            out.setdefault(channel.topic, []).append((message.log_time, msg))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return out, meta


def _stamp(msg):
    return msg["timestamp"]["sec"] * 1_000_000_000 + msg["timestamp"]["nsec"]


def _schema_of(path, topic):
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    ch = next(c for c in summary.channels.values() if c.topic == topic)
    return summary.schemas[ch.schema_id].name


@pytest.mark.parametrize("origin_in", ["provenance", "config"])
def test_every_topic_validates_and_matches_the_tables(tmp_path, origin_in):
    paths, ref, sig, params = _tables(tmp_path, origin_in=origin_in)
    out = tmp_path / "navigation.mcap"
    export_foxglove(paths, ref, sig, params, out)
    topics, meta = _read(out)
    expected = {"/tf", "/motonav/signals", "/motonav/survey"} | {
        f"/motonav/{v}/{k}"
        for v in ("basic", "noroll", "reference")
        for k in ("pose", "path", "fix", "state")
    }
    assert set(topics) == expected  # the skipped variant (refined) has no topic
    for topic, schema in (
        ("/tf", "foxglove.FrameTransform"),
        ("/motonav/basic/pose", "foxglove.PoseInFrame"),
        ("/motonav/basic/path", "foxglove.PosesInFrame"),
        ("/motonav/basic/fix", "foxglove.LocationFix"),
        ("/motonav/survey", "foxglove.SceneUpdate"),
    ):
        assert _schema_of(out, topic) == schema
    tab = _path(T0 + np.arange(1000, dtype=np.int64) * 10_000_000)
    by_t = {int(t): i for i, t in enumerate(tab["t_ns"])}

    # Poses: on the table's clock, at 10 Hz or more, ENU positions and a heading along the yaw.
    poses = topics["/motonav/basic/pose"]
    lt = np.array([t for t, _ in poses])
    assert all(_stamp(m) == t for t, m in poses)
    assert set(lt) <= set(by_t) and lt[0] == T0 and lt[-1] == tab["t_ns"][-1]
    assert np.all(np.diff(lt) <= 100_000_000)  # ≥ 10 Hz everywhere
    assert 10 <= len(poses) / ((lt[-1] - lt[0]) * 1e-9) <= 26
    idx = [by_t[int(t)] for t in lt]
    pos = np.array([[m["pose"]["position"][k] for k in "xyz"] for _, m in poses])
    np.testing.assert_allclose(pos[:, 0], tab["y_m"][idx], atol=1e-12)  # east
    np.testing.assert_allclose(pos[:, 1], tab["x_m"][idx], atol=1e-12)  # north
    assert np.all(pos[:, 2] == 0.0)
    for (_, m), i in zip(poses, idx, strict=True):
        q = m["pose"]["orientation"]
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        assert x * x + y * y + z * z + w * w == pytest.approx(1.0)
        # The body x axis rotated by q: its ENU direction is (sin ψ, cos ψ, 0) for NED yaw ψ.
        fwd = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
        psi = tab["yaw_rad"][i]
        np.testing.assert_allclose(fwd, (np.sin(psi), np.cos(psi), 0.0), atol=1e-12)

    # The whole path once, decimated, at the path's first stamp.
    (t_path, path_msg), *rest = topics["/motonav/basic/path"]
    assert not rest and t_path == T0 and path_msg["frame_id"] == "map"
    assert 10 <= len(path_msg["poses"]) <= 30

    # LocationFix: back through geodesy to the local positions within a micrometre.
    fixes = topics["/motonav/basic/fix"]
    ft = [t for t, _ in fixes]
    assert ft == lt.tolist()
    lat = np.array([m["latitude"] for _, m in fixes])
    lon = np.array([m["longitude"] for _, m in fixes])
    alt = np.array([m["altitude"] for _, m in fixes])
    ned = geodetic_to_ned(lat, lon, alt, *ORIGIN)
    np.testing.assert_allclose(ned[:, 0], tab["x_m"][idx], atol=1e-6)
    np.testing.assert_allclose(ned[:, 1], tab["y_m"][idx], atol=1e-6)
    np.testing.assert_allclose(ned[:, 2], 0.0, atol=1e-6)

    # Series: roll, yaw rate (0.2 rad/s), cross-track error to the survey, position error.
    state = topics["/motonav/basic/state"]
    assert [t for t, _ in state] == lt.tolist()
    np.testing.assert_allclose([m["roll_rad"] for _, m in state], 0.1)
    np.testing.assert_allclose([m["yaw_rate_rad_s"] for _, m in state], 0.2, rtol=1e-6)
    survey = survey_from_config(SURVEY)
    xte = survey.cross_track_error(tab["x_m"][idx], tab["y_m"][idx], "cw")
    np.testing.assert_allclose([m["cross_track_error_m"] for _, m in state], xte, atol=1e-9)
    ref_end = T0 + 99 * 100_000_000  # no position error past the reference's last sample
    assert all(("position_error_m" in m) == (t <= ref_end) for t, m in state)
    pe = [m["position_error_m"] for t, m in state if t <= ref_end]
    np.testing.assert_allclose(pe, 40 * 0.02, rtol=1e-3)  # 0.02 rad behind on a 40 m circle
    ref_state = topics["/motonav/reference/state"]
    assert len(ref_state) == 100  # 10 Hz: every sample
    assert all("roll_rad" not in m and "position_error_m" not in m for _, m in ref_state)
    sig_msgs = topics["/motonav/signals"]
    assert [t for t, _ in sig_msgs] == lt.tolist()
    assert all(m["gyro_z_rad_s"] == 0.2 and m["speed_mps"] == 8.0 for _, m in sig_msgs)

    # The frame tree and the survey, at the run's first stamp.
    [(t_tf, tf)] = topics["/tf"]
    assert t_tf == T0 and (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "ned")
    [(t_sv, sv)] = topics["/motonav/survey"]
    assert t_sv == T0
    [entity] = sv["entities"]
    assert entity["frame_id"] == "map" and entity["id"] == "survey"
    road = entity["lines"][0]
    assert road["type"] == 0 and road["thickness"] == pytest.approx(7.3)
    pts = np.array([[p["x"], p["y"]] for p in road["points"]])
    cl = np.asarray(survey.centreline("cw").points)
    np.testing.assert_allclose(pts[:-1], cl[:, ::-1], atol=1e-12)  # (east, north)
    np.testing.assert_array_equal(pts[0], pts[-1])  # closed: the strip repeats its start

    # Metadata says where the origin came from; a second write gives the same bytes.
    assert json.loads(meta["motonav"]["gnss_origin_lat_lon_alt"]) == ORIGIN
    assert json.loads(meta["motonav"]["skipped_variants"]) == ["refined"]
    before = out.read_bytes()
    export_foxglove(paths, ref, sig, params, out)
    assert out.read_bytes() == before


def test_no_origin_no_survey_no_reference(tmp_path):
    paths, ref, sig, params = _tables(tmp_path, origin_in="none", reference=False)
    params["survey"] = {"type": "none"}
    out = tmp_path / "navigation.mcap"
    export_foxglove(paths, ref, sig, params, out)
    topics, meta = _read(out)
    assert set(topics) == {"/tf", "/motonav/signals"} | {
        f"/motonav/{v}/{k}" for v in ("basic", "noroll") for k in ("pose", "path", "state")
    }
    state = topics["/motonav/basic/state"]
    assert all("cross_track_error_m" not in m and "position_error_m" not in m for _, m in state)
    assert "no GNSS origin" in meta["motonav"]["note"]


def test_slow_tables_are_kept_whole_and_fast_ones_capped():
    t = np.arange(100, dtype=np.int64) * 200_000_000  # 5 Hz: every sample
    assert np.array_equal(decimate(t, 25.0), np.arange(100))
    jitter = np.array([0, 3, -2, 4, 1] * 200)[:1000] * 100_000  # ±0.4 ms on 10 ms
    t = np.arange(1000, dtype=np.int64) * 10_000_000 + jitter
    i = decimate(t, 25.0)
    assert i[0] == 0 and i[-1] == 999 and np.all(np.diff(t[i]) <= 50_000_000)


def test_writer_refuses_negative_times_and_duplicate_topics(tmp_path):
    schema = {"title": "motonav.X", "type": "object"}
    with pytest.raises(ValueError, match="non-negative"):
        write_foxglove_mcap(tmp_path / "a.mcap", [Topic("/a", schema, np.array([-1]), [{}])])
    with pytest.raises(ValueError, match="unique"):
        write_foxglove_mcap(
            tmp_path / "a.mcap",
            [Topic("/a", schema, np.array([1]), [{}]), Topic("/a", schema, np.array([2]), [{}])],
        )
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


def test_cli_writes_what_the_stage_writes(tmp_path):
    from pipeline.cli import main

    paths, ref, sig, params = _tables(tmp_path)
    export_foxglove(paths, ref, sig, params, tmp_path / "stage.mcap")
    args = [a for v, p in paths.items() for a in ("--path", f"{v}={p}")]
    args += ["--reference", ref, "--signals", sig, "--out", str(tmp_path / "cli.mcap")]
    rc = main(["export-foxglove", "--params", json.dumps(params), *args])
    assert rc == 0
    assert (tmp_path / "cli.mcap").read_bytes() == (tmp_path / "stage.mcap").read_bytes()
