"""Long records in bounded memory (#19 item 5): the navigate stage's block-wise computations give
bit-for-bit the values of one pass over the whole record, and its reader the table's values."""

import numpy as np
import pytest

import pipeline.core.navigate as core_nav
import pipeline.core.roll as roll
import pipeline.core.strapdown as strapdown
from pipeline.core.navigate import Pose2D, integrate_position, integrate_yaw
from pipeline.errors import TableError
from pipeline.io.tables import read_columns, read_table, write_table
from pipeline.stages.navigate import from_start, signal_columns


def _record(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = 10**18 + np.cumsum(rng.integers(900_000, 1_100_000, n)).astype(np.int64)
    return {
        "t_ns": t,
        "u": rng.uniform(0.0, 25.0, n),
        "w": rng.normal(0.0, 0.6, n),
        "gyro": rng.normal(0.0, 0.3, (n, 3)),
        "accel": rng.normal(0.0, 0.5, (n, 3)) + np.array([0.0, 0.0, -9.8]),
    }


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("n", [1, 2, 8, 9, 10, 1001])
@pytest.mark.parametrize("rows", [0, 3])
def test_integrations_blockwise_equal_one_pass(monkeypatch, n, rows):
    r = _record(n)
    psi_dot = r["w"] if rows == 0 else r["w"] * np.linspace(0.9, 1.1, rows)[:, None]
    whole_psi = integrate_yaw(r["t_ns"], psi_dot, 0.3)
    whole_xy = integrate_position(r["t_ns"], r["u"], whole_psi, 5.0, -2.0)
    monkeypatch.setattr(core_nav, "_STEP_BLOCK", 4)
    psi = integrate_yaw(r["t_ns"], psi_dot, 0.3)
    xy = integrate_position(r["t_ns"], r["u"], psi, 5.0, -2.0)
    assert _same(psi, whole_psi)
    assert all(_same(a, b) for a, b in zip(xy, whole_xy, strict=True))


@pytest.mark.parametrize(
    "model, params",
    [
        ("pendulum", {"lam": 1.1}),
        ("slab", {"k": -0.01}),
        ("avery", {"r": 0.075, "l": 0.55}),
        ("arctan", {}),
        ("toroidal", {"h": 0.55, "t": 0.075}),
    ],
)
def test_roll_models_blockwise_equal_one_pass(monkeypatch, model, params):
    r = _record(1003)
    u, w = r["u"], r["w"]
    u[5] = np.nan  # NaN in, NaN out, not clipped
    whole, n_whole = roll.ROLL_MODELS[model](u, w, **params, max_roll=np.deg2rad(60.0))
    monkeypatch.setattr(roll, "_ROLL_BLOCK", 100)
    phi, n_clipped = roll.roll_model(model, u, w, params, max_roll=np.deg2rad(60.0))
    assert _same(phi, whole)
    assert n_clipped == n_whole > 0


def test_complete_from_columns_equals_the_array_form():
    """A long log's columns given separately (no (n, 3) copies) give the (n, 3) form's states,
    and the path keeps the states it needs as they are."""
    r = _record(1001)
    pose0 = Pose2D(3.0, -1.0, 0.2)
    whole = strapdown.strapdown_complete(r["t_ns"], r["gyro"], r["accel"], pose0, phi0=0.01)
    gyro = tuple(r["gyro"][:, j].copy() for j in range(3))
    accel = tuple(r["accel"][:, j].copy() for j in range(3))
    st = strapdown.strapdown_complete(r["t_ns"], gyro, accel, pose0, phi0=0.01)
    for name in strapdown._STATES:
        assert _same(getattr(st, name), getattr(whole, name)), name
    nav = strapdown.navigate_complete(r["t_ns"], gyro, accel, pose0, phi0=0.01)
    assert _same(nav.x, whole.x) and _same(nav.psi, whole.psi) and _same(nav.u, whole.v1)
    assert nav.info["theta_end"] == float(whole.theta[-1])
    assert nav.info["v3_end"] == float(whole.v3[-1])


def test_read_columns_reads_the_tables_values(tmp_path, monkeypatch):
    import pipeline.io.tables as tables

    n = 1000
    r = _record(n)
    cols = {c: r["w"] * (i + 1) for i, c in enumerate(tables.SCHEMAS["signals"].names)}
    cols["t_ns"] = r["t_ns"]
    cols["stationary"] = r["u"] < 5.0
    path = tmp_path / "signals.parquet"
    write_table(path, "signals", cols, {"stage": "test"})
    full, meta = read_table(path, "signals")
    monkeypatch.setattr(tables, "_READ_BATCH_ROWS", 64)
    some, meta_some = read_columns(path, "signals", ["t_ns", "gyro_z", "stationary"])
    assert list(some) == ["t_ns", "gyro_z", "stationary"] and meta_some == meta
    assert all(_same(some[c], full[c]) for c in some)
    with pytest.raises(TableError, match="no columns"):
        read_columns(path, "signals", ["t_ns", "nope"])
    with pytest.raises(TableError, match="expected table"):
        read_columns(path, "path", ["t_ns"])


def test_signal_columns_are_those_the_variants_read():
    assert signal_columns(["basic", "basic-fused", "noroll", "refined"]) == [
        "t_ns",
        "speed_mps",
        "gyro_x",
        "gyro_z",
    ]
    cols = signal_columns(["simplified", "complete"])
    assert "speed_circuit_mps" not in cols
    assert {"speed_accel_mps", "accel_x", "accel_y", "accel_z", "stationary", "gyro_y"} <= set(cols)


def test_from_start_keeps_a_tail_as_views():
    t = np.arange(10, dtype=np.int64)
    sig = {"t_ns": t, "v": np.arange(10.0)}
    tail = from_start(sig, 4)
    assert np.shares_memory(tail["v"], sig["v"]) and tail["t_ns"][0] == 4
    shuffled = {"t_ns": np.array([5, 1, 6, 7]), "v": np.arange(4.0)}
    np.testing.assert_array_equal(from_start(shuffled, 5)["v"], [0.0, 2.0, 3.0])
