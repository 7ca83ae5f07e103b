"""motonav: motorcycle navigation with two sensors, as a reproducible pipeline.

Implements P. Kessler, *Motorcycle Navigation with Two Sensors* (UC Berkeley, 2004).
Equation numbers in comments (``# eq. 2``, ``# eq. E.3``) are the thesis's.

Conventions (stated once here, tested in ``tests/test_frames.py``)
-----------------------------------------------------------------
Units
    SI throughout; angles in radians; time as int64 nanoseconds (``t_ns``) on one clock per run.
Navigation frame ``n`` (the thesis's {E_i}, Appendix A.3)
    Local tangent plane, x north, y east, z **down** (NED). Yaw ψ is the rotation about z-down from
    north towards east, so ψ grows in a clockwise turn seen from above. Positions are ``x_m`` (north)
    and ``y_m`` (east); figures draw east to the right and north up.
Body frame ``b`` (the thesis's {b_i} / {e_i})
    x forward, y right, z down (FRD). Roll φ about body x, positive right side down; pitch θ about
    body y, positive nose up. Euler sequence yaw → roll → pitch as in eqs. A.1–A.3 and D.1–D.3.
Gyro
    ``gyro_z`` is ω₃ = ω·b₃, the rate about the frame-fixed "up/down" axis that the Basic
    Algorithm uses (eq. 1: ω = ψ̇ cos φ). In a right (clockwise) turn ψ̇ > 0, ω₃ > 0 and φ > 0.
Accelerometer
    Specific force f = a − g resolved in the body frame: a level vehicle at rest reads
    (0, 0, −g). The thesis's accelerometer signal s of eq. D.10 is −f.
ROS 2 inputs (REP-103)
    Body FLU and world ENU. Ingest applies the configured mounting rotation (sensor → FLU) and then
    the fixed FLU → FRD and ENU → NED conversions in :mod:`pipeline.frames`.
"""

__version__ = "0.1.0"
