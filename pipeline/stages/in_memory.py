"""One configured run simulated straight to the pipeline's tables in memory (no MCAP).

The λ study (:mod:`pipeline.stages.lambda_study`) re-simulates the campaign dozens of times with
effects switched off or parameters moved; writing and re-ingesting an MCAP each time would cost
more than the study itself. This produces the columns the ``simulate`` → ``ingest`` stages would
(the same truth, IMU and speed-circuit models and random streams as
:func:`pipeline.stages.simulate.simulate_run`, the IMU already in body FRD as ingest leaves it),
then conditions them with the pipeline's own :func:`pipeline.stages.condition.condition_signals`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.sim.vehicle import Truth


@dataclass
class SimulatedRun:
    """A run's canonical tables (column dicts, as :func:`pipeline.io.tables.read_table` gives them)."""

    imu: dict[str, np.ndarray]
    speed: dict[str, np.ndarray]
    wheel_ticks: dict[str, np.ndarray]
    reference: dict[str, np.ndarray]
    truth: Truth  # at the IMU rate


def simulate_tables(
    run: dict[str, Any], survey_cfg: dict[str, Any], sim: dict[str, Any], t0_ns: int = 0
) -> SimulatedRun:
    """Simulate ``run`` (a ``runs.<id>`` section with ``simulate``) with the ``simulation`` config."""
    from pipeline.campaign_sim import simulate_run_in_memory

    # The simulator's own in-memory run (the arrays the simulate stage encodes), so a run here
    # is the run the pipeline processes: draws, road, vibration and anti-alias included.
    r = simulate_run_in_memory(run, survey_cfg, sim, t0_ns)
    truth, idx = r.truth, r.imu_idx
    gyro, accel = r.imu["gyro"], r.imu["accel"]
    increment = 2.0 * np.pi / sim["speed_circuit"]["pulses_per_rev"]
    tt = truth.take(idx)
    t_imu = tt.t_ns
    imu = {"t_ns": t_imu}
    imu.update({f"gyro_{a}": gyro[:, i] for i, a in enumerate("xyz")})
    imu.update({f"accel_{a}": accel[:, i] for i, a in enumerate("xyz")})
    t_tick_ns = r.ticks_ns
    return SimulatedRun(
        imu=imu,
        speed={"t_ns": r.speed["t_ns"], "speed_mps": r.speed["speed"]},
        wheel_ticks={
            "t_ns": t_tick_ns,
            "count": np.arange(1, t_tick_ns.size + 1, dtype=np.int64),
            "increment_rad": np.full(t_tick_ns.size, increment),
        },
        reference={
            "t_ns": t_imu,
            "x_m": tt.x,
            "y_m": tt.y,
            "yaw_rad": tt.psi,
            "roll_rad": tt.phi,
            "pitch_rad": tt.theta,
        },
        truth=tt,
    )


def condition_tables(
    tables: SimulatedRun,
    condition: dict[str, Any],
    wheel_radius_m: float,
    speed_scale: float = 1.0,
) -> dict[str, np.ndarray]:
    """The conditioned ``signals`` columns of a simulated run's tables (not modified).

    ``speed_scale`` multiplies the speed circuit's output: a calibration error of its radius R₀
    (v = R₀Φ·n/Δt, thesis eq. E.2) on top of the run's own drawn one (simulation.draws).
    """
    from pipeline.stages.condition import condition_signals

    speed = {**tables.speed, "speed_mps": tables.speed["speed_mps"] * speed_scale}
    ref = tables.reference if condition.get("use_reference") else None
    sig, _ = condition_signals(
        tables.imu, speed, tables.wheel_ticks, condition, wheel_radius_m, ref
    )
    return sig


def simulate_signals(
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    sim: dict[str, Any],
    condition: dict[str, Any],
    wheel_radius_m: float,
    t0_ns: int = 0,
    speed_scale: float = 1.0,
) -> tuple[dict[str, np.ndarray], SimulatedRun]:
    """The conditioned ``signals`` columns of a simulated run (:func:`condition_tables`), and
    its tables."""
    tables = simulate_tables(run, survey_cfg, sim, t0_ns)
    return condition_tables(tables, condition, wheel_radius_m, speed_scale), tables
