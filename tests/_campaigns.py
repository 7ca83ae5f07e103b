"""Small campaigns and consistent truths shared by several test modules."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from pipeline.core.geometry import RoundedRectangle
from pipeline.sim.effects import Effects
from pipeline.sim.route import block_route
from pipeline.sim.vehicle import RiderParams, Truth, VehicleParams, simulate_truth


def tiny_config(name: str = "tiny", laps: float = 1.1, **simulate: Any) -> dict[str, Any]:
    """Two short simulated runs of the default block, one each way (seeds 7 and 8)."""
    sim = {"laps": laps, "rest_start_s": 10.0, "rest_end_s": 8.0, **simulate}
    return {
        "campaign": {"name": name},
        "survey": {"corner_radius_m": 10.0},
        "runs": {
            "a": {"direction": "cw", "start": {"along_m": 40.0}, "simulate": {"seed": 7, **sim}},
            "b": {"direction": "ccw", "start": {"along_m": 50.0}, "simulate": {"seed": 8, **sim}},
        },
        "sweep": {"lambda": {"start": 0.9, "stop": 1.3, "step": 0.1}},
        # The λ study's direction comparison with two seeds each way, not ten: the end-to-end
        # tests check that the study runs and reproduces, not its statistics
        # (tests/test_lambda_study.py does). Seven cases per job: a tiny run's case takes about a
        # job's start-up.
        "lambda_study": {"seeds_per_direction": 2, "cases_per_job": 7},
    }


ROOT = Path(__file__).resolve().parents[1]
#: The one small campaign that several modules only read (the archive's, the browser's): two
#: runs of half a lap, built once per test session (:func:`shared_campaign`).
SHARED_TINY = tiny_config(laps=0.5)


#: What the shared campaign builds: the archive, whose inputs are every default target too.
SHARED_TARGETS = ("archive",)


def shared_campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:data:`SHARED_TINY` run through ``snakemake --cores 2 archive`` once per test session,
    whichever xdist worker asks first (the others wait on a file lock, then read the same
    folder). Tests must not write into it. A failed build fails every test that asks for it,
    with the build's error, without building again."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the workers' common temporary folder
    wd = base / "shared-tiny"
    with open(base / "shared-tiny.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        ok, failed = wd / ".built", wd / ".failed"
        if not ok.exists() and not failed.exists():
            wd.mkdir(exist_ok=True)
            (wd / "tiny.yaml").write_text(yaml.safe_dump(SHARED_TINY))
            cmd = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile")]
            cmd += [*SHARED_TARGETS, "--directory", str(wd), "--cores", "2"]
            res = subprocess.run(
                [*cmd, "--configfile", "tiny.yaml"], capture_output=True, text=True, cwd=wd
            )
            if res.returncode:
                failed.write_text(res.stderr[-3000:])
            else:
                ok.write_text("built\n")
        if failed.exists():
            pytest.fail(f"the shared tiny campaign did not build: {failed.read_text()}")
    return wd


def ingest_and_condition(cfg: dict[str, Any], rid: str, log: Path, out: Path) -> None:
    """Run ``rid`` of ``cfg`` (an ``init``-written config) through ingest and condition in this
    process, writing the stage tables into ``out`` as the Snakefile names them."""
    from pipeline.config import stage_params
    from pipeline.stages.condition import condition_run
    from pipeline.stages.ingest import ingest

    p = stage_params(cfg, "ingest", rid)
    ingest(str(log), out, p["ingest"], p["run"])
    c = stage_params(cfg, "condition", rid)
    condition_run(
        out / "imu.parquet",
        out / "speed.parquet",
        out / "signals.parquet",
        out / "condition.json",
        c["condition"],
        out / "wheel_ticks.parquet",
        c["wheel_radius_m"],
        out / "reference.parquet",
    )


#: A machine whose signals are mutually consistent: θ ≡ 0 (no suspension pitch, equal crown
#: radii), the steady toroidal lean (no lean dynamics, no wheel gyroscopes) and no sideslip
#: (velocity along the body axis), flat road, the specific force of the contact path itself, so
#: ω₃ = ψ̇ cos φ holds to the sim's numerical accuracy and the toroidal roll model is its own.
CONSISTENT_VEHICLE = VehicleParams(
    pitch_per_accel_rad=0.0,
    crown_radius_front_m=0.075,
    crown_radius_rear_m=0.075,
    sideslip_per_g_rad=0.0,
    spin_inertia_per_mass_m=0.0,
    imu_on_contact_path=True,
)
CONSISTENT_EFFECTS = Effects(
    lean_dynamics=False, sideslip=False, braking_pitch=False, road=False, rider_lean=False
)


def consistent_block_truth(direction: str, fs_hz: float) -> Truth:
    """One lap of the block driven by :data:`CONSISTENT_VEHICLE`."""
    survey = RoundedRectangle(167.0, 124.0, 7.3, 10.0)
    route = block_route(
        survey,
        direction,
        laps=1.0,
        start_along_m=60.0,
        lane_offset_m=1.8,
        corner_radius_m=10.0,
        transition_m=6.0,
    )
    return simulate_truth(
        route,
        CONSISTENT_VEHICLE,
        RiderParams(rest_start_s=5.0, rest_end_s=5.0),
        fs_hz=fs_hz,
        effects=CONSISTENT_EFFECTS,
    )
