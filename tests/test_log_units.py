"""Logger mistakes in units and signs, on a simulated log with a GNSS track (issue #26, item 1).

Each of the five mistakes (IMU in deg/s, speed in km/h, speed reversed, yaw gyro mirrored, every
IMU message stamped alike) is written into a copy of one clean log by
:mod:`pipeline.sim.log_mistakes`; ``motonav init`` must name it with its figure and write the fix
(the path then scores as the clean log's does), or refuse it in one line. Without a reference,
the plausibility checks stand in.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml
from test_real_logs import _run_stages, faulted_log, sim_log  # noqa: F401 (a fixture)

from pipeline.init_campaign import init_campaign
from pipeline.sim.log_mistakes import write_with_mistake
from pipeline.stages.units import DEFAULT_UNITS, apply_units, problems


@pytest.fixture(scope="module")
def clean_log(sim_log, tmp_path_factory):  # noqa: F811
    d = tmp_path_factory.mktemp("clean")
    log = d / "ride.mcap"
    faulted_log(sim_log, log)
    return log


@pytest.fixture(scope="module")
def clean_run(clean_log, tmp_path_factory):
    return _run_stages(clean_log, tmp_path_factory.mktemp("clean_run"))


def _basic_error(metrics: dict) -> float:
    return next(r for r in metrics["metrics"] if r["algorithm"] == "basic")["position_error_mean_m"]


def test_a_clean_log_has_no_unit_problem_and_units_change_nothing(clean_run):
    cfg, qa, _, metrics, _ = clean_run
    assert "units" not in cfg["runs"]["ride"]
    u = qa["units"]
    assert u["changed_nothing"] and u["speed_factor"] == 1.0
    assert u["gyro_factors_sensor_xyz"] == [1.0, 1.0, 1.0]
    chk = u["check"]
    assert chk["yaw_gyro_vs_course"]["ratio"] == pytest.approx(1.0, abs=0.2)
    assert chk["yaw_gyro_vs_course"]["correlation"] > 0.8
    # The simulated speed circuit carries its drawn calibration error (cw1: -2.4 %).
    assert chk["speed_vs_reference"]["ratio"] == pytest.approx(1.0, abs=0.04)
    assert chk["accel_at_rest"]["norm_m_s2"] == pytest.approx(9.81, abs=0.2)
    assert problems(chk, DEFAULT_UNITS, 2) == []
    assert _basic_error(metrics) < 8.0


@pytest.mark.parametrize(
    ("mistake", "named", "fix"),
    [
        ("gyro_deg_s", r"gyro in deg/s, not rad/s: yaw gyro / GNSS course rate = \+5\d\.", {"gyro": "deg_s"}),
        ("speed_km_h", r"speed in km/h, not m/s: speed / GNSS ground speed = \+3\.[56]", {"speed": "km_h"}),
        ("speed_reversed", r"speed sign reversed: speed / GNSS ground speed = -0\.9", {"speed_sign": -1}),
        ("yaw_gyro_mirrored", r"yaw gyro mirrored \(sensor z", {"gyro_signs": [1, 1, -1]}),
        ("accel_g", r"accelerometer in g, not m/s²: \|specific force\| at rest = (0\.9|1\.0)", {"accel": "g"}),
        ("speed_mph", r"speed in mph, not m/s: speed / GNSS ground speed = \+2\.[12]", {"speed": "mph"}),
    ],
)  # fmt: skip
def test_each_mistake_is_named_with_its_figure_fixed_and_scores_as_the_clean_log(
    clean_log, clean_run, tmp_path, mistake, named, fix
):
    log = tmp_path / "ride.mcap"
    write_with_mistake(clean_log, log, mistake)
    said: list[str] = []
    text = init_campaign([str(log)], str(tmp_path / "c.yaml"), echo=said.append)
    units_lines = [ln for ln in said if "units:" in ln]
    assert len(units_lines) == 1, said
    assert re.search(named, units_lines[0]), units_lines[0]
    cfg = yaml.safe_load(text)
    assert cfg["runs"]["ride"]["units"] == fix
    # The fix and why are in the config, as a comment above the run.
    (comment,) = [ln for ln in text.splitlines() if units_lines[0].strip() in ln]
    assert comment.lstrip().startswith("#")
    _, qa, _, metrics, _ = _run_stages(log, tmp_path, text)
    assert qa["units"]["given"] == {**DEFAULT_UNITS, **fix}
    assert not qa["units"]["changed_nothing"]
    # With the fix applied the checks see a clean log ...
    assert problems(qa["units"]["check"], qa["units"]["given"], 2) == []
    # ... and the path scores as the clean log's (within 10 %).
    clean = _basic_error(clean_run[3])
    assert _basic_error(metrics) <= 1.10 * clean + 0.05


def test_identical_imu_stamps_are_refused_in_one_line_naming_topic_and_message(clean_log, tmp_path):
    log = tmp_path / "stamps.mcap"
    write_with_mistake(clean_log, log, "imu_stamps_alike")
    with pytest.raises(ValueError, match=r"no log could be used") as e:
        init_campaign([str(log)], None, echo=lambda s: None)
    msg = str(e.value)
    assert "'/phone/imu'" in msg and "message 1 (file order)" in msg and "\n" not in msg
    # The command line: one line on stderr, exit 2, no traceback; the ingest stage alike.
    r = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "init", str(log)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1 and "time stamps do not increase" in lines[0]
    params = {
        "ingest": {
            "topics": {"imu": "/phone/imu", "speed": "/bike/speed", "reference": "/phone/fix"},
        },
        "runs": {"r": {"direction": "cw", "input": str(log)}},
    }
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(params))
    r = subprocess.run(
        [
            *(sys.executable, "-m", "pipeline.cli", "ingest", "--config", "p.yaml"),
            *("--run", "r", "--input", str(log), "--out-dir", "out"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "stream imu (topic '/phone/imu')" in r.stderr and "message 1" in r.stderr


def test_a_speed_scale_no_unit_explains_is_refused_and_a_small_one_is_a_calibration():
    for ratio in (1.5, 2.9, 0.5):  # between m/s, mph and km/h, or below them all
        check = {"speed_vs_reference": {"ratio": ratio, "samples": 900, "iqr": [0, 9]}}
        (p,) = problems(check, DEFAULT_UNITS)
        assert "refuse" in p and "matches no unit" in p["what"], p
        assert f"{ratio:+.3f}" in p["figure"]
    check["speed_vs_reference"]["ratio"] = 1.12  # a wrong rolling radius, say
    (p,) = problems(check, DEFAULT_UNITS)
    assert p["fix"] == {"speed_scale": pytest.approx(1 / 1.12, abs=1e-4)}
    assert "+12.0 %" in p["what"]
    check["speed_vs_reference"]["ratio"] = 1.03  # within what GNSS and a circuit disagree by
    assert problems(check, DEFAULT_UNITS) == []
    check["speed_vs_reference"]["ratio"] = -2.237 * 1.01  # mph and reversed at once
    (p,) = problems(check, DEFAULT_UNITS)
    assert p["fix"] == {"speed_sign": -1, "speed": "mph"}


def test_without_a_reference_plausibility_names_deg_s_reversed_speed_and_g_units():
    check = {
        "gyro_abs_p99_rad_s": 40.0,  # 40 "rad/s" = 0.7 rad/s read as degrees
        "speed_abs_p99_mps": 9.0,
        "speed_negative_fraction_moving": 0.97,
        "accel_at_rest": {"norm_m_s2": 1.0, "samples": 500},
    }
    fixes = {}
    for p in problems(check, DEFAULT_UNITS):
        assert "fix" in p, p
        fixes.update(p["fix"])
    assert fixes == {"gyro": "deg_s", "speed_sign": -1, "accel": "g"}
    # A speed beyond a two-wheeler's without a reference: km/h or mph cannot be told apart.
    (p,) = problems({"speed_abs_p99_mps": 150.0}, DEFAULT_UNITS)
    assert "refuse" in p and "km/h from mph" in p["refuse"]
    # A plausible log has none.
    assert (
        problems(
            {
                "gyro_abs_p99_rad_s": 0.6,
                "speed_abs_p99_mps": 12.0,
                "speed_negative_fraction_moving": 0.0,
                "accel_at_rest": {"norm_m_s2": 9.79, "samples": 500},
            },
            DEFAULT_UNITS,
        )
        == []
    )


def test_units_are_applied_in_place_to_si():
    g = np.ones((4, 3)) * 90.0
    a = np.ones((4, 3))
    u = np.full(4, 36.0)
    units = {**DEFAULT_UNITS, "gyro": "deg_s", "accel": "g", "speed": "km_h", "speed_sign": -1}
    units["gyro_signs"] = [1, 1, -1]
    qa = apply_units(g, a, u, units)
    np.testing.assert_allclose(g[0], [np.pi / 2, np.pi / 2, -np.pi / 2])
    np.testing.assert_allclose(a[0], 9.80665)
    np.testing.assert_allclose(u, -10.0)
    assert not qa["changed_nothing"] and json.dumps(qa)


def test_a_crossbow_run_refuses_mcap_units():
    from pipeline.stages.ingest import ingest_crossbow

    with pytest.raises(ValueError, match=r"ingest\.units applies to MCAP logs"):
        ingest_crossbow(
            "cap.bin",
            "log.txt",
            "out",
            {"crossbow": {}, "units": {"gyro": "deg_s"}},
            {},
        )


def test_every_stage_refuses_a_table_whose_stamps_do_not_increase(clean_run, tmp_path):
    """A hand-made (or old) imu table with one repeated stamp: the next stage names the file and
    the row in one line, where it would otherwise divide by a zero sample spacing."""
    from pipeline.io.tables import read_table, write_table

    cfg, *_, out = clean_run
    cols, meta = read_table(out / "imu.parquet", "imu")
    cols["t_ns"] = cols["t_ns"].copy()
    cols["t_ns"][100] = cols["t_ns"][99]
    bad = tmp_path / "imu.parquet"
    write_table(bad, "imu", cols, meta["provenance"])
    with pytest.raises(
        ValueError, match=r"imu\.parquet: table 'imu': t_ns does not increase at row 100"
    ):
        read_table(bad, "imu")
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    r = subprocess.run(
        [
            *(sys.executable, "-m", "pipeline.cli", "condition", "--config", "c.yaml"),
            *("--run", "ride", "--imu", str(bad), "--speed", str(out / "speed.parquet")),
            *("--reference", str(out / "reference.parquet")),
            *("--out", "s.parquet", "--summary", "s.json"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert "row 100" in line and "imu.parquet" in line


def test_ingest_names_the_problems_in_qa_when_the_config_is_written_by_hand(clean_log, tmp_path):
    from pipeline.config import stage_params

    log = tmp_path / "kmh.mcap"
    write_with_mistake(clean_log, log, "speed_km_h")
    cfg, qa, *_ = _run_stages(log, tmp_path)
    assert qa["units"]["problems"] == []  # init fixed it ...
    cfg["runs"]["kmh"].pop("units")  # ... and by hand it is not
    from pipeline.stages.ingest import ingest

    p = stage_params(cfg, "ingest", "kmh")
    ingest(str(log), tmp_path / "hand", p["ingest"], p["run"])
    qa = json.loads((tmp_path / "hand" / "qa.json").read_text())
    (pr,) = qa["units"]["problems"]
    assert pr["fix"] == {"speed": "km_h"} and re.search(r"= \+3\.[56]", pr["figure"])


def test_a_few_repeated_stamps_are_dropped_and_many_are_refused():
    """A GNSS driver that republishes a fix now and then is a real log's habit, not a broken
    clock: its repeats are dropped and counted; a stream mostly repeating is refused."""
    from pipeline.io.mcap.types import ReadStats, TopicData
    from pipeline.stages.stream_sanity import TimingError, check_stamps_increase

    def stream(t: np.ndarray) -> TopicData:
        return TopicData({"v": np.arange(t.size, dtype=float)}, t, "x/msg/Y", "/fix", ReadStats())

    t = np.arange(1000, dtype=np.int64) * 100_000_000
    t[[10, 500, 501]] = t[[9, 499, 499]]  # three republished fixes
    d = stream(np.sort(t))
    assert check_stamps_increase("log.mcap", {"reference": d}) == {"reference": 3}
    assert d.t_ns.size == 997 and np.all(np.diff(d.t_ns) > 0)
    assert d.columns["v"].size == 997
    t = np.repeat(np.arange(100, dtype=np.int64), 2)  # every stamp twice: a broken clock
    with pytest.raises(TimingError, match=r"stream imu \(topic '/fix'\).*message 1 .*100 of 200"):
        check_stamps_increase("log.mcap", {"imu": stream(t)})


def test_mistakes_together_are_each_named_and_fixed_at_once(clean_log, clean_run, tmp_path):
    log = tmp_path / "ride.mcap"
    write_with_mistake(clean_log, log, "gyro_deg_s+speed_km_h+speed_reversed+yaw_gyro_mirrored")
    said: list[str] = []
    text = init_campaign([str(log)], None, echo=said.append)
    units_lines = [ln for ln in said if "units:" in ln]
    assert any("deg/s" in ln for ln in units_lines) and any("km/h" in ln for ln in units_lines)
    assert any("sign reversed" in ln for ln in units_lines)
    assert any("mirrored" in ln for ln in units_lines)
    assert yaml.safe_load(text)["runs"]["ride"]["units"] == {
        "gyro": "deg_s",
        "speed_sign": -1,
        "speed": "km_h",
        "gyro_signs": [1, 1, -1],
    }
    _, qa, _, metrics, _ = _run_stages(log, tmp_path, text)
    assert problems(qa["units"]["check"], qa["units"]["given"], 2) == []
    assert _basic_error(metrics) <= 1.10 * _basic_error(clean_run[3]) + 0.05


@pytest.mark.parametrize(
    ("mistake", "named", "fix"),
    [
        ("gyro_deg_s", r"gyro in deg/s, not rad/s: \|ω\| 99th percentile \d+\.\d rad/s", {"gyro": "deg_s"}),
        ("speed_reversed", r"speed sign reversed: (9\d|100) % of the moving samples are negative", {"speed_sign": -1}),
    ],
)  # fmt: skip
def test_without_gnss_init_fixes_by_plausibility(clean_log, tmp_path, mistake, named, fix):
    log = tmp_path / "ride.mcap"
    write_with_mistake(clean_log, log, f"{mistake}+no_gnss")
    said: list[str] = []
    text = init_campaign([str(log)], None, echo=said.append)
    (line,) = [ln for ln in said if "units:" in ln]
    assert re.search(named, line), line
    cfg = yaml.safe_load(text)
    assert cfg["runs"]["ride"]["units"] == fix
    assert cfg["navigate"]["initial_pose"] == "survey"  # no reference: the plain start
