"""Simulator of a motorcycle field campaign: vehicle truth, sensor models and log writers.

Roll comes from a lean equation of motion driven by a counter-steering, path-following rider
(:mod:`pipeline.sim.vehicle`), never from the estimator's formula, so estimating it is a real
test. Modules: ``route`` (the rider's line), ``road`` (grade, camber, roughness), ``vehicle``
(lean EOM, rider, attitude, specific force at the IMU), ``vibration`` (engine/road vibration,
anti-alias filter), ``imu_sensor`` (IMU300CC error model), ``wheel_sensor`` (speed circuit,
ticks), ``effects`` (switches), ``campaign_sim`` (a configured run in memory:
:func:`pipeline.campaign_sim.simulate_run_in_memory`), ``cdlf`` (Appendix A's rigid-body
model), ``crossbow_capture``, ``allan``, ``tracking``.
"""
