"""Time to simulate the whole default campaign on one core (issue target: under 30 s).

Writes the six runs of ``config/config.yaml`` (vehicle truth at 1 kHz, IMU300CC model, speed
circuit, wheel ticks, MCAP writing) into a temporary folder, in one process, and prints CPU and
wall time per run and in total, with the ratio to the 30 s target.

    python benchmarks/bench_simulate_campaign.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from pipeline.config import load_config, stage_params
from pipeline.stages.simulate import simulate_run

TARGET_S = 30.0


def main() -> None:
    cfg = load_config(Path(__file__).resolve().parents[1] / "config" / "config.yaml")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        for run_id in cfg["runs"]:
            p = stage_params(cfg, "simulate", run_id)
            c, w = time.process_time(), time.perf_counter()
            out = Path(d) / f"{run_id}.mcap"
            simulate_run(
                out, run_id, p["run"], p["survey"], p["simulation"], p["topics"], p["t0_ns"]
            )
            print(
                f"{run_id:6s} {time.process_time() - c:6.2f} s CPU {time.perf_counter() - w:6.2f} s wall "
                f"{out.stat().st_size / 1e6:6.1f} MB"
            )
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    print(
        f"campaign: {cpu:.2f} s CPU, {wall:.2f} s wall; target {TARGET_S:.0f} s -> {TARGET_S / cpu:.1f}x headroom (CPU)"
    )


if __name__ == "__main__":
    main()
