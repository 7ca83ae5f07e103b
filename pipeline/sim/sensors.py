"""Compatibility re-export: the sensor models now live in :mod:`pipeline.sim.imu_sensor` (IMU) and
:mod:`pipeline.sim.wheel_sensor` (speed circuit, ticks). Kept only for branches in flight; new code
imports from those modules.
"""

from pipeline.sim.imu_sensor import *  # noqa: F403
from pipeline.sim.imu_sensor import __all__ as _imu_all
from pipeline.sim.wheel_sensor import *  # noqa: F403
from pipeline.sim.wheel_sensor import __all__ as _wheel_all

__all__ = [*_imu_all, *_wheel_all]
