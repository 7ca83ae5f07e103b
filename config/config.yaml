# motonav campaign configuration. Every key is documented, typed and defaulted in config/schema.yaml;
# snakemake validates this file against it before any job runs.
#
# The default campaign: six simulated runs of the Richmond Field Station block (thesis Fig. 15),
# three clockwise and three counter-clockwise, generated from fixed seeds into raw/simulated/.

campaign:
  name: richmond-field-station-sim
  description: >-
    Simulated re-run of Kessler (2004) Fig. 15: a 167 m x 124 m block with a 7.3 m road,
    driven three times each way: cw1, cw3, ccw1, ccw3 at about 7.5 m/s cornering at 0.35 g, cw2 and
    ccw2 at 11 m/s cornering at 0.5 g (a second speed range in the turns for the lambda(u, omega) table).

survey:
  length_m: 167.0          # first side (from the origin corner along heading_deg)
  width_m: 124.0           # second side (turning right from the first)
  road_width_m: 7.3
  corner_radius_m: 10.0    # centreline fillet at the four street corners; 0 = sharp rectangle
  origin_en_m: [0.0, 0.0]  # east, north of the first corner [m]
  heading_deg: 90.0        # direction of the first side, clockwise from north (90 = due east)

runs:
  cw1: {direction: cw, start: {along_m: 40.0}, simulate: {seed: 101, laps: 1.70, cruise_speed_mps: 7.8}}
  cw2: {direction: cw, start: {along_m: 60.0}, simulate: {seed: 102, laps: 1.75, cruise_speed_mps: 11.0, max_lateral_accel_g: 0.5}}
  cw3: {direction: cw, start: {along_m: 50.0}, simulate: {seed: 103, laps: 1.65, cruise_speed_mps: 7.5}}
  ccw1: {direction: ccw, start: {along_m: 40.0}, simulate: {seed: 201, laps: 1.70, cruise_speed_mps: 7.8}}
  ccw2: {direction: ccw, start: {along_m: 55.0}, simulate: {seed: 202, laps: 1.75, cruise_speed_mps: 11.0, max_lateral_accel_g: 0.5}}
  ccw3: {direction: ccw, start: {along_m: 45.0}, simulate: {seed: 203, laps: 1.65, cruise_speed_mps: 7.6}}

simulation:
  # Issue #16: the simulated machine is not the catalogue one and the sensors are not told the
  # truth. Per run (seeded): tyre, crown-radius and CoM-height draws, a 1.5 % speed-circuit
  # calibration error, a 1 deg start-heading error and 1 deg IMU mounting error (schema defaults,
  # simulation.draws / simulation.imu); roll from the lean equation of motion with a
  # counter-steering rider; engine and road vibration through the IMU's anti-alias filter.
  effects: {lean_dynamics: true, sideslip: true, leaned_wheel_radius: true, braking_pitch: true,
            sensor_errors: true, vibration: true, road: true, lever_arm: true, rider_lean: true}
  road:
    grade_pct: [1.5, 0.0, -1.0, 0.5]   # along each side in the survey's clockwise direction
    camber_pct: [2.0, 2.0, 2.5, 2.0]   # crossfall towards the block's outside
    roughness_gd_n0_m3: 1.6e-5         # ISO 8608 class A

ingest:
  topics: {imu: /imu/data, speed: /vehicle/speed, wheel_ticks: /vehicle/wheel_ticks, reference: /truth/odom}

navigate:
  lambda: 1.1
  # Every algorithm of the thesis side by side (Flowcharts 1-4 and the roll-blind baseline);
  # Basic runs once per roll model ("basic" is the pendulum of eq. 2 with lambda).
  algorithms: [basic, noroll, simplified, complete, refined]
  roll_models: [pendulum, toroidal, avery, slab, arctan, fused, fused_kf]

sweep:
  lambda: {start: 0.80, stop: 1.60, step: 0.02}
