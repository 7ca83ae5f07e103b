"""End to end: the Snakemake workflow on a tiny simulated campaign in a temporary folder."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from _campaigns import tiny_config

from pipeline.io.tables import read_table

ROOT = Path(__file__).resolve().parents[1]
SNAKEFILE = str(ROOT / "Snakefile")

TINY = tiny_config()


def snakemake(workdir: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable,
        "-m",
        "snakemake",
        "-s",
        SNAKEFILE,
        "--directory",
        str(workdir),
        "--cores",
        "2",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=workdir)


@pytest.fixture(scope="module")
def tiny_campaign(tmp_path_factory) -> Path:
    wd = tmp_path_factory.mktemp("tiny")
    (wd / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    res = snakemake(wd, "--configfile", "tiny.yaml")
    assert res.returncode == 0, res.stderr[-3000:]
    return wd


def test_outputs_exist_and_rerun_is_a_no_op(tiny_campaign: Path):
    for run in TINY["runs"]:
        for f in ("imu", "speed", "reference", "signals", "path_basic", "path_noroll"):
            assert (tiny_campaign / "results" / run / f"{f}.parquet").is_file()
        assert (tiny_campaign / "reports" / run / "paths.png").stat().st_size > 10_000
        assert (tiny_campaign / "results" / run / "navigation.mcap").stat().st_size > 1_000
    page = (tiny_campaign / "reports" / "index.html").read_text()
    assert "<table>" in page
    assert page.count("navigation.mcap</a>: open in Foxglove") == len(TINY["runs"])
    res = snakemake(tiny_campaign, "--configfile", "tiny.yaml", "-n")
    assert res.returncode == 0 and "Nothing to be done" in res.stdout + res.stderr


def test_basic_beats_noroll_and_stays_on_the_road(tiny_campaign: Path):
    for run in TINY["runs"]:
        m = json.loads((tiny_campaign / "results" / run / "metrics.json").read_text())
        assert m["initial_pose_policy"] == "survey"
        rows = {r["algorithm"]: r for r in m["metrics"]}
        # Since issue #16 the simulated machine, speed circuit, start heading and lean dynamics
        # are not the estimator's (λ = 1.1 is above this machine's best λ): Basic need not stay
        # on the road through lap 1, but it stays on longer than No-roll and ends far closer.
        assert rows["noroll"]["on_road_first_lap"] is False
        basic_leaves = rows["basic"]["time_to_leave_road_s"]
        assert basic_leaves is None or basic_leaves >= rows["noroll"]["time_to_leave_road_s"]
        assert rows["basic"]["on_road_fraction"] > rows["noroll"]["on_road_fraction"]
        assert rows["basic"]["position_error_final_m"] < rows["noroll"]["position_error_final_m"]
        # The simulated rider keeps a 0.5 m lane offset with ~0.25 m wander: truth is near the centreline.
        assert 0.3 < rows["reference"]["xte_rms_m"] < 1.0
        # A lap of the 167 m x 124 m block with 10 m fillets is 564.8 m of centreline.
        assert 1.0 < rows["basic"]["distance_m"] / 564.83 < 1.2


def test_paths_start_at_the_surveyed_pose(tiny_campaign: Path):
    # Survey first side due east from the origin: cw starts at east = along_m, heading east;
    # ccw travels the same side westwards from the far corner.
    expect = {"a": (0.0, 40.0, np.pi / 2), "b": (0.0, 167.0 - 50.0, -np.pi / 2)}
    for run, (x0, y0, psi0) in expect.items():
        cols, meta = read_table(tiny_campaign / "results" / run / "path_basic.parquet", "path")
        assert cols["x_m"][0] == pytest.approx(x0, abs=1e-9)
        assert cols["y_m"][0] == pytest.approx(y0, abs=1e-9)
        assert np.cos(cols["yaw_rad"][0] - psi0) == pytest.approx(1.0)
        assert meta["provenance"]["initial_pose_policy"] == "survey"


def test_sweep_table_is_tidy(tiny_campaign: Path):
    t = pq.read_table(tiny_campaign / "results" / "sweep_lambda.parquet").to_pydict()
    grid = [
        i
        for i, (a, m) in enumerate(zip(t["algorithm"], t["roll_model"], strict=True))
        if (a, m) == ("basic", "pendulum")
    ]
    assert len(grid) == 2 * 5  # two runs x five λ
    np.testing.assert_allclose(sorted({t["lambda"][i] for i in grid}), [0.9, 1.0, 1.1, 1.2, 1.3])
    # Beside the grid, every other configured algorithm once per run (here: No-roll).
    assert sorted(a for a in t["algorithm"] if a != "basic") == ["noroll", "noroll"]
    assert set(t["direction"]) == {"cw", "ccw"}
    # The sweep's λ = 1.1 row scores the same path as the navigate stage's Basic run.
    for run in TINY["runs"]:
        m = json.loads((tiny_campaign / "results" / run / "metrics.json").read_text())
        basic = next(r for r in m["metrics"] if r["algorithm"] == "basic")
        i = next(
            i
            for i, (r, lam) in enumerate(zip(t["run"], t["lambda"], strict=True))
            if r == run and abs(lam - 1.1) < 1e-9
        )
        # The sweep evaluates cos ψ and the distance in float32 (see pipeline.core.sweep).
        assert t["xte_rms_m"][i] == pytest.approx(basic["xte_rms_m"], rel=2e-5)


@pytest.mark.slow  # a second campaign
def test_results_are_byte_identical_on_a_second_run(tiny_campaign: Path, tmp_path: Path):
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    res = snakemake(
        tmp_path,
        "results/a/metrics.json",
        "results/a/path_basic.parquet",
        "--configfile",
        "tiny.yaml",
    )
    assert res.returncode == 0, res.stderr[-2000:]
    for f in (
        "raw/simulated/a.mcap",
        "results/a/path_basic.parquet",
        "results/a/metrics.json",
        "results/a/signals.parquet",
    ):
        assert (tmp_path / f).read_bytes() == (tiny_campaign / f).read_bytes(), f


@pytest.mark.parametrize(
    ("patch", "expected"),
    [
        ({"runs": {"a": {"bogus": 1}}}, "bogus"),
        ({"navigate": {"lambda": "big"}}, "lambda"),
        (
            {
                "runs": {
                    "c": {"direction": "cw", "input": "nowhere/run.mcap", "start": {"along_m": 1.0}}
                }
            },
            "nowhere/run.mcap",
        ),
        ({"runs": {"c": {"direction": "sideways", "input": "x.mcap"}}}, "sideways"),
    ],
)
def test_bad_config_stops_before_any_job(tmp_path: Path, patch: dict, expected: str):
    cfg = json.loads(json.dumps(TINY))
    for k, v in patch.items():
        if isinstance(v, dict) and isinstance(cfg.get(k), dict):
            for kk, vv in v.items():
                if isinstance(vv, dict) and kk in cfg[k]:
                    cfg[k][kk].update(vv)
                else:
                    cfg[k][kk] = vv
        else:
            cfg[k] = v
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(cfg))
    res = snakemake(tmp_path, "--configfile", "bad.yaml")
    assert res.returncode != 0
    assert expected in res.stdout + res.stderr
    assert not (tmp_path / "results").exists() and not (tmp_path / "raw").exists()


# The TINY routes, logged as raw IMU300CC serial captures plus a companion log on a host clock
# 2.5 s ahead of the IMU's (speed for one run, wheel ticks for the other).
XBOW = tiny_config("tiny-crossbow", format="crossbow")
XBOW["runs"]["b"]["simulate"]["companion"] = "wheel_ticks"
# What is asserted is per run (ingest, QA, scores) and the report's QA: the simulation-only jobs
# (the λ study's re-simulations, model tracking, the error-analysis Monte Carlo) are the tiny
# MCAP campaign's to test, not run a second time here (issue #28: a suite in ten minutes).
XBOW["report"] = {"simulation_sections": "off"}


@pytest.mark.slow  # a second campaign, logged as serial captures
def test_crossbow_campaign_runs_like_mcap(tmp_path: Path):
    (tmp_path / "xb.yaml").write_text(yaml.safe_dump(XBOW))
    res = snakemake(tmp_path, "--configfile", "xb.yaml")
    assert res.returncode == 0, res.stderr[-3000:]
    for run in XBOW["runs"]:
        assert (tmp_path / "raw" / "simulated" / f"{run}.xbow").read_bytes()[:1] != b""
        qa = json.loads((tmp_path / "results" / run / "qa.json").read_text())
        assert qa["format"] == "crossbow"
        # The clock offset is estimated from motion onset: within 0.1 s of the simulated 2.5 s
        # (the road's grade and the drawn 1° IMU mounting put part of g in the forward
        # accelerometer the estimate correlates with d(speed)/dt; issue #16).
        assert qa["clock_offset"]["estimated"] is True
        assert abs(qa["clock_offset"]["clock_offset_ns"] * 1e-9 - 2.5) < 0.1
        assert qa["clock_offset"]["estimate_quality"] > 0.8
        # A clean capture: every packet kept, no resync; the only skipped bytes are the version
        # string and the 'C' acknowledgement the simulator writes before the first packet.
        assert qa["imu"]["checksum_failures"] == 0 and qa["imu"]["resyncs"] == 0
        assert qa["imu"]["bytes_skipped"] == len("IMU300CC-100 SIM 1.0$") + 1
        assert qa["imu"]["ascii_runs"] == 1
        assert qa["imu"]["rate_hz"] == pytest.approx(100.0, rel=1e-3)
        rows = {
            r["algorithm"]: r
            for r in json.loads((tmp_path / "results" / run / "metrics.json").read_text())[
                "metrics"
            ]
        }
        # Basic need not stay on the road through lap 1 since issue #16 (see above); it stays on
        # at least as long as No-roll.
        assert rows["noroll"]["on_road_first_lap"] is False
        assert rows["basic"]["on_road_fraction"] >= rows["noroll"]["on_road_fraction"]
        assert "reference" not in rows  # a serial capture has no truth
    assert "Ingest QA" in (tmp_path / "reports" / "index.html").read_text()


def test_surveyed_polyline_scores_like_the_rectangle(tiny_campaign: Path, tmp_path: Path):
    """The same block given as a surveyed CSV centreline scores the same paths the same way."""
    from pipeline.campaign import survey_from_config
    from pipeline.config import load_config
    from pipeline.stages.score import score_paths
    from pipeline.stages.sweep import sweep_run

    cfg = load_config(ROOT / "config" / "config.yaml")
    rect_cfg = {**cfg["survey"], **TINY["survey"]}
    line = survey_from_config(rect_cfg).centreline("cw", max_step_deg=0.5).points
    csv = tmp_path / "block.csv"
    # Vertices from the first corner's fillet onwards; the repeated first vertex closes the ring.
    rows = [*line, line[0]]
    csv.write_text("east_m,north_m\n" + "".join(f"{e:.6f},{n:.6f}\n" for n, e in rows))
    file_cfg = {**rect_cfg, "type": "file", "path": str(csv)}
    res = tiny_campaign / "results" / "a"
    run = TINY["runs"]["a"]
    paths = {"basic": res / "path_basic.parquet", "noroll": res / "path_noroll.parquet"}
    out = {}
    for name, survey in (("rect", rect_cfg), ("file", file_cfg)):
        score_paths(
            paths,
            res / "reference.parquet",
            tmp_path / f"{name}.json",
            "a",
            run,
            survey,
            cfg["navigate"],
            cfg["score"],
        )
        out[name] = {
            r["algorithm"]: r
            for r in json.loads((tmp_path / f"{name}.json").read_text())["metrics"]
        }
    for algo in ("basic", "noroll", "reference"):
        # The polyline's 0.5° chords sit within 0.4 mm of the fillet arcs.
        assert out["file"][algo]["xte_rms_m"] == pytest.approx(
            out["rect"][algo]["xte_rms_m"], abs=2e-3
        )
        assert out["file"][algo]["on_road_fraction"] == pytest.approx(
            out["rect"][algo]["on_road_fraction"], abs=1e-3
        )
    tables = {k: res / f"{k}.parquet" for k in ("imu", "speed", "wheel_ticks", "reference")}
    sweep = {
        **cfg["sweep"],
        "lambda": {"start": 1.0, "stop": 1.2, "step": 0.1},
        "algorithms": ["basic"],
    }
    # The same start pose as the rectangle's along_m = 40 on its first (eastward) side.
    run_pose = {**run, "start": {"east_m": 40.0, "north_m": 0.0, "heading_deg": 90.0}}
    sweep_run(
        tables,
        tmp_path / "sweep.parquet",
        "a",
        run_pose,
        file_cfg,
        cfg["navigate"] | {"algorithms": ["basic"]},
        sweep,
        cfg["condition"],
        0.32,
    )
    t = pq.read_table(tmp_path / "sweep.parquet").to_pydict()
    grid = [
        i for i, m in enumerate(t["roll_model"]) if m == "pendulum" and t["algorithm"][i] == "basic"
    ]
    assert [t["lambda"][i] for i in grid] == pytest.approx([1.0, 1.1, 1.2])
    assert t["xte_rms_m"][grid[1]] == pytest.approx(out["rect"]["basic"]["xte_rms_m"], abs=2e-3)


# ----------------------------------------------------- rule simulate owns only its outputs
REAL_BYTES = b"\x89MCAP0\r\n a real log, not the simulator's"


def _planned_outputs(res: subprocess.CompletedProcess, rule: str) -> set[str]:
    """Outputs of the jobs of ``rule`` in a dry run's plan."""
    out, lines = set(), (res.stdout + res.stderr).splitlines()
    for i, line in enumerate(lines):
        if line.strip() in (f"rule {rule}:", f"localrule {rule}:"):
            for nxt in lines[i + 1 : i + 8]:
                if nxt.strip().startswith("output:"):
                    out |= {o.strip() for o in nxt.split(":", 1)[1].split(",")}
                    break
    return out


def test_real_log_in_the_simulated_folder_is_refused_before_any_job(tmp_path: Path):
    # Before: rule simulate claimed raw/simulated/r.mcap, and --forceall deleted the real log
    # before failing. Now the config is refused at start-up and the file is untouched.
    cfg = json.loads(json.dumps(TINY))
    cfg["runs"]["r"] = {"direction": "cw", "input": "raw/simulated/r.mcap", "start": {"along_m": 1}}
    real = tmp_path / "raw" / "simulated" / "r.mcap"
    real.parent.mkdir(parents=True)
    real.write_bytes(REAL_BYTES)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    for extra in (["-n"], []):
        res = snakemake(tmp_path, "--configfile", "c.yaml", "--forceall", *extra)
        assert res.returncode != 0
        msg = res.stdout + res.stderr
        assert "runs.r.input" in msg and "raw/simulated/r.mcap" in msg
        assert real.read_bytes() == REAL_BYTES
    assert not (tmp_path / "results").exists()


def test_forceall_plans_simulate_only_for_simulated_runs(tmp_path: Path):
    # A real run elsewhere, with a stray file of its id in raw/simulated/: the simulate rules
    # plan exactly the simulated runs' logs, and cannot be asked for the stray file.
    cfg = json.loads(json.dumps(TINY))
    cfg["runs"]["r"] = {"direction": "cw", "input": "raw/r.mcap", "start": {"along_m": 1}}
    (tmp_path / "raw" / "simulated").mkdir(parents=True)
    (tmp_path / "raw" / "r.mcap").write_bytes(REAL_BYTES)
    stray = tmp_path / "raw" / "simulated" / "r.mcap"
    stray.write_bytes(REAL_BYTES)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    res = snakemake(tmp_path, "--configfile", "c.yaml", "--forceall", "-n", "-p")
    assert res.returncode == 0, res.stderr[-3000:]
    assert _planned_outputs(res, "simulate") == {"raw/simulated/a.mcap", "raw/simulated/b.mcap"}
    res = snakemake(tmp_path, "--configfile", "c.yaml", "--forceall", "-n", "raw/simulated/r.mcap")
    assert res.returncode != 0 and "raw/simulated/r.mcap" in res.stdout + res.stderr
    assert stray.read_bytes() == REAL_BYTES and (tmp_path / "raw" / "r.mcap").is_file()
