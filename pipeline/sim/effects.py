"""Switches for the simulator's physical effects (config ``simulation.effects``; all default on).

Each switch removes one effect so a study can measure what it does (issue #16 item 4):

* ``lean_dynamics`` – roll from the lean equation of motion with a path-following rider
  (:mod:`pipeline.sim.vehicle`); off: the steady toroidal lean of the route's curvature, no lead.
* ``sideslip`` – the body's nose points into the turn by the rear slip angle.
* ``leaned_wheel_radius`` – the rolling radius shrinks with lean (eq. E.1), so the wheel reads
  high in a turn; off: the wheel turns on its upright radius whatever the lean.
* ``braking_pitch`` – suspension pitch from longitudinal acceleration.
* ``sensor_errors`` – IMU errors (bias, noise, scale, misalignment), the speed circuit's
  calibration error and the start-heading error; off: ideal IMU and speed circuit.
* ``vibration`` – engine harmonics and road-induced vibration on the IMU (before its anti-alias
  filter).
* ``road`` – grade, camber, roughness and the suspension's road-excited heave/pitch; off: flat.
* ``lever_arm`` – the IMU sits at ``imu_lever_arm_m`` from the centre of mass; off: at the CoM.
* ``rider_lean`` – the rider leans relative to the frame, so frame roll ≠ CoM lean.
* ``machine_draws`` – (extra) the simulated machine's tyre radii, crown radii and CoM height are
  drawn around the catalogue values; off: the machine is exactly the catalogue one.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class Effects:
    lean_dynamics: bool = True
    sideslip: bool = True
    leaned_wheel_radius: bool = True
    braking_pitch: bool = True
    sensor_errors: bool = True
    vibration: bool = True
    road: bool = True
    lever_arm: bool = True
    rider_lean: bool = True
    machine_draws: bool = True

    @classmethod
    def from_config(cls, spec: dict[str, Any] | None) -> Effects:
        """From ``simulation.effects`` (missing keys: on); unknown keys are refused."""
        spec = dict(spec or {})
        names = {f.name for f in fields(cls)}
        bad = set(spec) - names
        if bad:
            raise ValueError(f"simulation.effects: unknown switch(es) {sorted(bad)}")
        return cls(**{k: bool(v) for k, v in spec.items()})

    @classmethod
    def none(cls) -> Effects:
        """Every effect off: the kinematic, ideal-sensor world."""
        return cls(**{f.name: False for f in fields(cls)})
