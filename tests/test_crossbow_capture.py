"""Simulated Crossbow IMU300CC serial capture + companion log: decode, timing, clock offset."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.frames import G
from pipeline.io.companion_log import estimate_clock_offset, read_companion_log
from pipeline.io.crossbow import decode_crossbow, read_crossbow
from pipeline.sim.crossbow_capture import DEFAULT_VERSION, write_crossbow_run
from pipeline.sim.imu_sensor import IMU300CC
from pipeline.sim.wheel_sensor import SpeedCircuitModel, wheel_angle

R1, R2 = 0.23, 0.09
KAPPA = 0.05  # 1/m: a gentle curve whenever moving, so |ω| rises with speed


def _truth(fs: float = 1000.0, dur: float = 70.0, lean: bool = True):
    """Stop-and-go ride: rest, four pull-aways with braking to rest; truth-like arrays.

    ``lean=False``: upright (no roll), so |ω| = κv exactly.
    """
    t = np.arange(int(dur * fs) + 1) / fs
    v = np.zeros_like(t)
    for t0 in (6.0, 19.3, 33.0, 47.2):
        d = t - t0
        v_go = 8.0 * (1 - np.exp(-np.clip(d, 0, None) / 1.5))
        v_brake = 8.0 * (1 - np.exp(-4.0)) - 2.0 * (d - 6.0)  # brake at 2 m/s² after 6 s
        v += np.where(d > 0, np.clip(np.minimum(v_go, v_brake), 0, None), 0)
    a_long = np.gradient(v, t)
    psi_dot = v * KAPPA
    phi = np.arctan2(v * psi_dot, G) if lean else np.zeros_like(v)
    gyro = np.column_stack([np.gradient(phi, t), psi_dot * np.sin(phi), psi_dot * np.cos(phi)])
    f = np.column_stack(
        [
            a_long,
            v * psi_dot * np.cos(phi) - G * np.sin(phi),
            -G * np.cos(phi) - v * psi_dot * np.sin(phi),
        ]
    )
    return t, gyro, f, v, R1 + R2 * np.cos(phi)


@pytest.fixture(scope="module")
def truth():
    return _truth()


def _write(tmp_path, truth, seed=11, name="run", **kw):
    cap, log = tmp_path / f"{name}.bin", tmp_path / f"{name}.csv"
    run = write_crossbow_run(cap, log, *truth, np.random.default_rng(seed), **kw)
    return cap, log, run


def test_packets_decode_to_model_within_one_lsb(tmp_path, truth) -> None:
    cap_p, _, run = _write(tmp_path, truth, clock_offset_ns=1_234_567_890)
    data = cap_p.read_bytes()
    assert data.startswith(DEFAULT_VERSION.encode() + b"C\xff")
    assert (len(data) - run.header_bytes) % 18 == 0
    cap = decode_crossbow(data)
    n = run.t_imu_s.size
    assert len(cap) == n and cap.stats.checksum_failures == 0 and cap.stats.gaps == []
    assert any(DEFAULT_VERSION in s for _, s in cap.stats.ascii_runs)
    lsb_g, lsb_a = IMU300CC.gyro.lsb, IMU300CC.accel.lsb
    # Against the model's own pre-quantisation values: rounding only (≤ ½ LSB).
    eg = np.max(np.abs(cap.gyro - run.counts["gyro_analog"])) / lsb_g
    ea = np.max(np.abs(cap.accel - run.counts["accel_analog"])) / lsb_a
    print(f"decode vs analog: gyro {eg:.4f} LSB, accel {ea:.4f} LSB")
    assert eg <= 0.5 + 1e-6 and ea <= 0.5 + 1e-6
    np.testing.assert_allclose(cap.gyro, run.gyro, rtol=0, atol=1e-9 * lsb_g)
    np.testing.assert_allclose(cap.temperature_c, run.temperature_c, atol=5 / 4096 * 44.44)
    # Timer-derived times (0 at the first packet) match the simulated sample times.
    want_ns = np.rint((run.t_imu_s - run.t_imu_s[0]) * 1e9)
    terr = np.max(np.abs(cap.t_ns - want_ns))
    print(f"timer vs sample times: max {terr:.0f} ns over {n} packets")
    assert terr <= 1000
    assert read_crossbow(cap_p).t_ns.size == n


def test_noise_free_unit_decodes_to_truth_within_one_lsb(tmp_path, truth) -> None:
    cap_p, _, run = _write(tmp_path, truth, model=IMU300CC.noiseless(), ack=False, version=None)
    cap = read_crossbow(cap_p)
    t, gyro, f, _, _ = truth
    g_true = np.column_stack([np.interp(run.t_imu_s, t, gyro[:, k]) for k in range(3)])
    f_true = np.column_stack([np.interp(run.t_imu_s, t, f[:, k]) for k in range(3)])
    assert np.max(np.abs(cap.gyro - g_true)) <= IMU300CC.gyro.lsb
    assert np.max(np.abs(cap.accel - f_true)) <= IMU300CC.accel.lsb


def test_companion_log_round_trip_and_clock_offset(tmp_path, truth) -> None:
    """The log carries exactly the configured offset; the estimator's own bias is reported.

    With the default 48-pulse circuit, pulse-based speed starts late at every pull-away (the
    first pulse needs Φ·R ≈ 42 mm of travel) and |ω| leads v through the roll rate, so
    ``estimate_clock_offset`` is biased by a constant ≈ +70 ms on this ride. The bias does not
    depend on the offset, which the writer applies exactly.
    """
    errs = []
    for offset_ms in (-2500.0, 0.0, 1234.5678):
        off = round(offset_ms * 1e6)
        cap_p, log_p, run = _write(tmp_path, truth, clock_offset_ns=off)
        cap = read_crossbow(cap_p)
        log = read_companion_log(log_p)
        assert log.kind == "speed" and log.clock == "host" and log.n_malformed == 0
        np.testing.assert_array_equal(log.t_ns, run.log_t_ns)
        np.testing.assert_allclose(log.values, run.log_values, rtol=1e-8)
        # Host time = IMU time (0 at the first packet) + offset, to the host resolution.
        t_out = np.arange(log.t_ns.size) / SpeedCircuitModel().rate_hz
        np.testing.assert_allclose(log.t_ns - off, t_out * 1e9, atol=1000)
        gn = np.linalg.norm(cap.gyro, axis=1)
        est, q = estimate_clock_offset(cap.t_ns, gn, log.t_ns, log.values)
        errs.append((est - off) / 1e6)
        assert q > 0.3
    print(f"default circuit, leaning ride: estimator bias {errs} ms")
    assert max(errs) - min(errs) < 1.0
    assert abs(errs[0]) < 150


@pytest.mark.parametrize("offset_ms", [-2500.0, 47.5, 1234.5678])
def test_clock_offset_recovered_within_20ms(tmp_path, offset_ms) -> None:
    """Upright ride (|ω| ∝ v) and a fine wheel encoder (1000 pulses/rev): within 20 ms."""
    off = round(offset_ms * 1e6)
    sm = SpeedCircuitModel(pulses_per_rev=1000, window_s=0.01)
    cap_p, log_p, _ = _write(tmp_path, _truth(lean=False), clock_offset_ns=off, speed_model=sm)
    cap = read_crossbow(cap_p)
    log = read_companion_log(log_p)
    est, q = estimate_clock_offset(cap.t_ns, np.linalg.norm(cap.gyro, axis=1), log.t_ns, log.values)
    print(f"offset {offset_ms} ms: error {(est - off) / 1e6:+.2f} ms, quality {q:.2f}")
    assert abs(est - off) <= 20_000_000
    assert q > 0.3


def test_wheel_tick_log(tmp_path, truth) -> None:
    off = 987_654_321
    sm = SpeedCircuitModel()
    cap_p, log_p, run = _write(tmp_path, truth, clock_offset_ns=off, log_kind="wheel_ticks")
    log = read_companion_log(log_p)
    assert log.kind == "wheel_ticks" and log.increment_rad == pytest.approx(sm.increment_rad)
    np.testing.assert_array_equal(log.t_ns, run.log_t_ns)
    np.testing.assert_array_equal(log.values, np.arange(1, log.values.size + 1))
    # Total wheel angle ≈ distance / R: within one tick.
    t, _, _, v, rho = truth
    turned = np.sum(v / rho) / 1000.0
    assert abs(log.values[-1] * log.increment_rad - turned) < 2 * log.increment_rad
    # Speed from the ticks (E.2 with R₀) lines up with the IMU clock too.
    dt = np.diff(log.t_ns) / 1e9
    v_e2 = (R1 + R2) * log.increment_rad / dt
    cap = read_crossbow(cap_p)
    est, _ = estimate_clock_offset(cap.t_ns, np.linalg.norm(cap.gyro, axis=1), log.t_ns[1:], v_e2)
    print(f"ticks (48/rev, E.2 at t_i): offset error {(est - off) / 1e6:+.2f} ms")
    assert abs(est - off) <= 150_000_000  # same pull-away bias as the speed circuit
    # Each logged tick is one increment Φ of the true wheel angle (to the 1 µs host stamp).
    th = wheel_angle(t, v, rho)((log.t_ns - off) / 1e9)
    assert np.max(np.abs(np.diff(th) - log.increment_rad)) < 40 * 2e-6


def test_same_seed_same_bytes(tmp_path, truth) -> None:
    a = _write(tmp_path, truth, seed=3, name="a", clock_offset_ns=5)
    b = _write(tmp_path, truth, seed=3, name="b", clock_offset_ns=5)
    c = _write(tmp_path, truth, seed=4, name="c", clock_offset_ns=5)
    assert a[0].read_bytes() == b[0].read_bytes()
    assert a[1].read_bytes() == b[1].read_bytes()
    assert a[0].read_bytes() != c[0].read_bytes()
    a = _write(tmp_path, truth, seed=3, name="a", log_kind="wheel_ticks")
    b = _write(tmp_path, truth, seed=3, name="b", log_kind="wheel_ticks")
    assert a[1].read_bytes() == b[1].read_bytes()


def test_ingest_qa_counts_lost_packets_not_checksum_candidates(tmp_path, truth, default_config):
    """Packets cut at packet boundaries are losses in packets, and each cut is a gap in the QA;
    0xFF bytes in the junk inserted elsewhere are checksum candidates, not lost packets."""
    import json

    from pipeline.stages.ingest import ingest

    cap_p, log_p, run = _write(tmp_path, truth)
    data = bytearray(cap_p.read_bytes())
    h = run.header_bytes
    n_pk = (len(data) - h) // 18
    # Ten holes of 3 packets: shorter than the 16-bit timer's wrap (65536 x 0.79 us = 52 ms at
    # 100 Hz), so the timer alone can count them.
    cuts = [(k * n_pk // 12, 3) for k in range(1, 11)]
    out = bytearray(data[:h])
    prev = 0
    for start, n in cuts:
        out += data[h + 18 * prev : h + 18 * start]
        prev = start + n
    out += data[h + 18 * prev :]
    junk_at = h + 18 * (n_pk // 24)  # 0xFF-rich junk between two intact packets
    out[junk_at:junk_at] = b"\xff\x00\xff\x13\xff" * 4
    bad = tmp_path / "cut.bin"
    bad.write_bytes(bytes(out))
    params = {**default_config["ingest"]}
    ingest(bad, tmp_path / "r", params, {"format": "crossbow", "companion_log": str(log_p)})
    qa = json.loads((tmp_path / "r" / "qa.json").read_text())["imu"]
    assert qa["packets_lost"] == 30
    assert qa["dropped"] == qa["packets_lost"]
    assert qa["gaps"] >= 10
    assert qa["checksum_failures"] > 0  # the junk's 0xFF bytes, counted apart
