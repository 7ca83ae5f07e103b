"""The simulated campaign and its ingest: determinism, physics of the lean, signs, mounting."""

from __future__ import annotations

import importlib
from pathlib import Path

import blake3
import numpy as np
import pytest
from scipy.optimize import brentq

from pipeline.config import stage_params
from pipeline.frames import G
from pipeline.io.mcap import Channel, read_topic, write_ros2_mcap
from pipeline.io.ros2 import cdr
from pipeline.io.tables import SCHEMAS, read_table
from pipeline.sim.vehicle import roll_steady_toroidal
from pipeline.stages.ingest import ingest_mcap
from pipeline.stages.simulate import simulate_run


@pytest.fixture(scope="module")
def sim_cw(tmp_path_factory, default_config):
    p = stage_params(default_config, "simulate", "cw1")
    p["run"] = {**p["run"], "simulate": {**p["run"]["simulate"], "laps": 0.4}}
    out = tmp_path_factory.mktemp("sim") / "cw.mcap"
    simulate_run(out, "cw1", p["run"], p["survey"], p["simulation"], p["topics"], p["t0_ns"])
    return out, p


def test_simulation_is_byte_reproducible(sim_cw, tmp_path):
    out, p = sim_cw
    again = tmp_path / "again.mcap"
    simulate_run(again, "cw1", p["run"], p["survey"], p["simulation"], p["topics"], p["t0_ns"])
    assert again.read_bytes() == out.read_bytes()


def test_drawn_truth_is_in_the_mcap_metadata_only(sim_cw):
    """The per-run draws (truth kept from the estimator) are recorded in the MCAP's metadata for
    reports; they are not the catalogue values the estimator is configured with."""
    import json

    from mcap.reader import make_reader

    from pipeline.campaign_sim import draw_run

    out, p = sim_cw
    with open(out, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    truth = json.loads(meta["motonav"]["sim_truth"])
    drawn = draw_run(p["run"], p["simulation"])
    for k, v in drawn.items():
        assert truth[k] == pytest.approx(v)
    assert truth["wheel_radius_rear_m"] != p["simulation"]["wheel_radius_rear_m"]
    assert len(truth["imu_mounting_rotvec_rad"]) == 3
    assert max(abs(v) for v in truth["imu_mounting_rotvec_rad"]) > 1e-3


def test_clockwise_run_turns_right_with_positive_roll(sim_cw):
    out, _ = sim_cw
    imu = read_topic(out, "/imu/data")
    ref = read_topic(out, "/truth/odom")
    w_flu_z = imu.columns["angular_velocity"][:, 2]
    turning = np.abs(w_flu_z) > 0.2
    assert turning.sum() > 100
    # ROS z is up: a right turn is a negative rate about it. Counter-steering (the lean
    # equation of motion) turns the path briefly the wrong way at corner entry and exit, so a
    # few fast samples have the other sign; the corners' sustained rates all turn right.
    assert np.mean(w_flu_z[turning] < 0) > 0.9
    assert np.all(w_flu_z[np.abs(w_flu_z) > 0.4] < 0)
    from pipeline.frames import quat_enu_flu_to_euler_ned

    _, phi, _ = quat_enu_flu_to_euler_ned(ref.columns["orientation"])
    assert np.rad2deg(phi.max()) > 15 and np.rad2deg(phi.min()) > -6


def test_toroidal_lean_matches_contact_geometry():
    """φ = φ₀ + asin(t sin φ₀/(h − t)) against the balance it comes from: the line from the shifted
    contact point to the mass centre must lean by φ₀ = atan(a_y/g)."""
    h, t = 0.55, 0.075
    for ay in (0.1 * G, 0.3 * G, 0.5 * G):
        phi0 = np.arctan(ay / G)

        def balance(phi, phi0=phi0):
            # Crown centre t above the road, mass centre h − t further along the leaned wheel plane.
            return (h - t) * np.sin(phi) / (t + (h - t) * np.cos(phi)) - np.tan(phi0)

        exact = brentq(balance, 0.0, 1.4)
        assert roll_steady_toroidal(np.array(ay), h, t) == pytest.approx(exact, abs=1e-12)
    assert roll_steady_toroidal(np.array(0.3 * G), h, 0.0) == pytest.approx(np.arctan(0.3))


def test_ingest_writes_canonical_tables_with_provenance(sim_cw, tmp_path, default_config):
    out, _ = sim_cw
    ingest_mcap(out, tmp_path, default_config["ingest"])
    imu, meta = read_table(tmp_path / "imu.parquet", "imu")
    assert meta["provenance"]["messages_read"] == imu["t_ns"].size > 0
    assert meta["provenance"]["messages_dropped"] == 0
    # The hash the reader fed while decoding is the file's BLAKE3, in every table.
    want = blake3.blake3(Path(out).read_bytes()).hexdigest()
    assert meta["provenance"]["source_blake3"] == want
    # The reader named is a module that exists and holds the MCAP reader (it once named
    # pipeline.io.mcap_ros2, gone for several releases).
    reader = meta["provenance"]["reader"]
    assert reader.endswith(" (vectorised CDR fast path)")
    assert hasattr(importlib.import_module(reader.split(" ")[0]), "read_topics")
    for name in ("speed", "reference", "wheel_ticks"):
        assert (
            read_table(tmp_path / f"{name}.parquet", name)[1]["provenance"]["source_blake3"] == want
        )
    assert SCHEMAS["imu"].field("gyro_z").metadata[b"unit"] == b"rad/s"
    # At rest the specific force of a level vehicle is (0, 0, -g) in FRD.
    np.testing.assert_allclose(np.median(imu["accel_z"][:500]), -G, atol=0.2)
    ref, _ = read_table(tmp_path / "reference.parquet", "reference")
    assert np.all(np.diff(ref["t_ns"]) > 0)
    # The default campaign breaks no timing limit and trips no sensor flag (#17): nothing cut.
    import json

    qa = json.loads((tmp_path / "qa.json").read_text())
    for name in ("imu", "speed", "reference"):
        assert qa[name]["timing"]["action"] == "none", name
        assert qa[name]["timing"]["samples_dropped"] == 0, name
    for sensor in ("gyro", "accel"):
        assert qa["imu"]["sanity"][sensor]["saturated"] == []
        assert qa["imu"]["sanity"][sensor]["frozen"] == []


def test_mounting_rotation_recovers_the_body_frame(sim_cw, tmp_path, default_config):
    """An IMU mounted upside down (sensor = FLU rotated 180° about x) gives the same body signals
    once its mounting rotation is configured."""
    out, _ = sim_cw
    imu = read_topic(out, "/imu/data")
    spd = read_topic(out, "/vehicle/speed")
    r = np.diag([1.0, -1.0, -1.0])  # sensor -> FLU (its own inverse)
    rows = cdr.encode(
        "sensor_msgs/msg/Imu",
        frame_id="imu_flipped",
        stamp_ns=imu.t_ns,
        orientation=imu.columns["orientation"],
        angular_velocity=imu.columns["angular_velocity"] @ r,
        linear_acceleration=imu.columns["linear_acceleration"] @ r,
    )
    srows = cdr.encode(
        "geometry_msgs/msg/TwistStamped",
        stamp_ns=spd.t_ns,
        linear=spd.columns["linear"],
        angular=spd.columns["angular"],
    )
    flipped = tmp_path / "flipped.mcap"
    write_ros2_mcap(
        flipped,
        [
            Channel("/imu/data", "sensor_msgs/msg/Imu", rows, imu.columns["log_time_ns"]),
            Channel(
                "/vehicle/speed",
                "geometry_msgs/msg/TwistStamped",
                srows,
                spd.columns["log_time_ns"],
            ),
        ],
    )
    params = {
        **default_config["ingest"],
        "topics": {**default_config["ingest"]["topics"], "reference": None, "wheel_ticks": None},
    }
    ingest_mcap(out, tmp_path / "plain", params)
    ingest_mcap(flipped, tmp_path / "flip", {**params, "imu_mounting_rotation": r.tolist()})
    a, _ = read_table(tmp_path / "plain" / "imu.parquet", "imu")
    b, _ = read_table(tmp_path / "flip" / "imu.parquet", "imu")
    for k in a:
        np.testing.assert_allclose(b[k], a[k], atol=1e-12)
    ref, meta = read_table(tmp_path / "flip" / "reference.parquet", "reference")
    assert ref["t_ns"].size == 0 and meta["provenance"]["reference"] == "none configured"


def test_gnss_reference_and_topics_found_by_schema(sim_cw, tmp_path, default_config):
    """A log with an Imu, a Float64 speed and a NavSatFix track, topics found by schema name."""
    from pipeline.io.geodesy import enu_to_geodetic

    out, _ = sim_cw
    imu = read_topic(out, "/imu/data")
    ref = read_topic(out, "/truth/odom")
    spd = read_topic(out, "/vehicle/speed")
    origin = (37.9155, -122.3366, 10.0)  # the survey's (0, 0), near the Richmond Field Station
    pos = ref.columns["position"]
    lat, lon, alt = enu_to_geodetic(
        np.column_stack([pos[:, 0], pos[:, 1], np.zeros(len(pos))]), *origin
    )
    status = np.zeros(len(pos), np.int8)
    status[::50] = -1  # no fix: must be dropped
    fix = cdr.encode(
        "sensor_msgs/msg/NavSatFix",
        stamp_ns=ref.t_ns,
        status=status,
        latitude=lat,
        longitude=lon,
        altitude=alt,
    )
    rows = cdr.encode(
        "sensor_msgs/msg/Imu",
        stamp_ns=imu.t_ns,
        orientation=imu.columns["orientation"],
        angular_velocity=imu.columns["angular_velocity"],
        linear_acceleration=imu.columns["linear_acceleration"],
    )
    speed = cdr.encode("std_msgs/msg/Float64", data=spd.columns["linear"][:, 0])
    log = tmp_path / "gnss.mcap"
    write_ros2_mcap(
        log,
        [
            Channel("/sensors/imu", "sensor_msgs/msg/Imu", rows, imu.columns["log_time_ns"]),
            Channel("/wheel/speed", "std_msgs/msg/Float64", speed, spd.t_ns),
            Channel("/gps/fix", "sensor_msgs/msg/NavSatFix", fix, ref.t_ns),
        ],
    )
    topics = {"imu": None, "speed": None, "reference": "/gps/fix", "wheel_ticks": None}
    ingest_mcap(
        log,
        tmp_path / "g",
        {**default_config["ingest"], "topics": topics, "gnss_origin": list(origin)},
    )
    r, meta = read_table(tmp_path / "g" / "reference.parquet", "reference")
    assert r["t_ns"].size == len(pos) - len(status[::50])
    assert meta["provenance"]["gnss_origin"] == list(origin)  # recorded for the GIS export
    ingest_mcap(log, tmp_path / "h", {**default_config["ingest"], "topics": topics})
    _, meta_h = read_table(tmp_path / "h" / "reference.parquet", "reference")
    # Without a configured origin it is the first valid fix (fix 0 has no fix: status −1).
    assert meta_h["provenance"]["gnss_origin"] == [float(lat[1]), float(lon[1]), float(alt[1])]
    keep = status >= 0
    np.testing.assert_allclose(r["x_m"], pos[keep, 1], atol=1e-3)  # north
    np.testing.assert_allclose(r["y_m"], pos[keep, 0], atol=1e-3)  # east
    assert np.isnan(r["roll_rad"]).all()
    s, _ = read_table(tmp_path / "g" / "speed.parquet", "speed")
    np.testing.assert_array_equal(s["t_ns"], spd.t_ns)  # Float64 has no header: log time
    i, _ = read_table(tmp_path / "g" / "imu.parquet", "imu")
    assert i["t_ns"].size == imu.t_ns.size
