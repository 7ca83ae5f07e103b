$schema: "https://json-schema.org/draft/2020-12/schema"
title: motonav campaign configuration
description: >-
  Validated by snakemake.utils.validate at start-up; defaults below are filled into the config.
  Units are SI unless the key says otherwise (_deg, _hz, _g).
type: object
additionalProperties: false
required: [runs]
$defs:
  survey:
    description: The surveyed block (thesis Sect. 5.3); positions in local east/north metres.
    type: object
    additionalProperties: false
    properties:
      type: {enum: [rectangle, file, none], default: rectangle, description: "rectangle: the parameters below; file: a surveyed centreline (GeoJSON LineString/Polygon or CSV east_m,north_m in local metres); none: no surveyed road (no survey metrics: they are absent, not zeros)"}
      path: {type: string, description: "survey file for type file"}
      crs: {enum: [local, wgs84], default: local, description: "for type file: local = east/north metres; wgs84 = longitude/latitude (GeoJSON as RFC 7946; CSV columns longitude,latitude), placed about gnss_origin"}
      gnss_origin: {type: [array, "null"], items: {type: number}, minItems: 3, maxItems: 3, default: null, description: "for crs wgs84: [lat deg, lon deg, alt m] of the local (0, 0); null = ingest.gnss_origin"}
      length_m: {type: number, exclusiveMinimum: 0, default: 167.0}
      width_m: {type: number, exclusiveMinimum: 0, default: 124.0}
      road_width_m: {type: number, exclusiveMinimum: 0, default: 7.3}
      corner_radius_m: {type: number, minimum: 0, default: 0.0}
      origin_en_m: {type: array, items: {type: number}, minItems: 2, maxItems: 2, default: [0.0, 0.0]}
      heading_deg: {type: number, default: 90.0}
  rotation:
    description: 3x3 rotation matrix (row-major rows) mapping IMU-message vectors into the vehicle's REP-103 FLU frame.
    type: array
    minItems: 3
    maxItems: 3
    items: {type: array, minItems: 3, maxItems: 3, items: {type: number}}
  stream_clock_offsets:
    description: For MCAP logs - offset [ns] added to each stream's time stamps to put it on the IMU's clock, or "estimate" to find it by cross-correlation (yaw gyro against the reference's course rate; forward accelerometer against d(speed)/dt, else speed against the reference's speed). 0 = the streams share the IMU's clock.
    type: object
    additionalProperties: false
    properties:
      speed: {anyOf: [{type: integer}, {const: estimate}], default: 0}
      reference: {anyOf: [{type: integer}, {const: estimate}], default: 0}
  units:
    description: "Units and signs of the log's IMU and speed messages, turned to SI at ingest (pipeline/stages/units.py); qa.json units says what was applied and checks it against the reference. motonav init writes these when a log's figures show a mistake. MCAP logs only."
    type: object
    additionalProperties: false
    properties:
      gyro: {enum: [rad_s, deg_s], description: "angular_velocity unit (REP-103: rad/s)"}
      speed: {enum: [m_s, km_h, mph], description: "forward-speed unit"}
      accel: {enum: [m_s2, g], description: "linear_acceleration unit (REP-103: m/s^2)"}
      speed_sign: {enum: [1, -1], description: "-1: the logger's speed is positive backwards"}
      speed_scale: {type: number, exclusiveMinimum: 0, description: "calibration ratio the speed is multiplied by (after its unit), e.g. a wrong rolling radius"}
      gyro_signs: {type: array, items: {enum: [1, -1]}, minItems: 3, maxItems: 3, description: "signs of the sensor's gyro axes x, y, z (a mirrored axis: -1), before the mounting rotation"}
  lowpass_override:
    description: Per-signal Butterworth settings; a missing key takes the common value.
    type: object
    additionalProperties: false
    properties:
      order: {type: integer, minimum: 1, maximum: 10}
      cutoff_hz: {type: number, exclusiveMinimum: 0}
  run:
    type: object
    additionalProperties: false
    required: [direction]
    properties:
      topics:
        description: This run's topics (override ingest.topics key by key), for logs from different loggers in one campaign.
        type: object
        additionalProperties: false
        properties:
          imu: {type: [string, "null"]}
          speed: {type: [string, "null"]}
          reference: {type: [string, "null"]}
          wheel_ticks: {type: [string, "null"]}
      survey:
        $ref: "#/$defs/survey"
        description: This run's own surveyed road (runs on different roads in one campaign); default the campaign's survey.
      direction:
        description: Direction the block is driven, seen from above (sets the sign of the cross-track error).
        enum: [cw, ccw]
      vehicle:
        description: "The machine the run was logged on: calibration.split other_runs fits a run on its vehicle's other runs (leave-one-run-out). A run without one is its own vehicle."
        type: string
      input:
        description: Path of the run's raw log (relative to the working directory) - an MCAP file, or a Crossbow serial capture when format is crossbow. Omit when `simulate` is given.
        type: string
      format:
        description: Kind of raw log.
        enum: [mcap, crossbow]
        default: mcap
      companion_log:
        description: For format crossbow - the companion speed / wheel-tick log (pipeline/io/companion_log.py gives the format).
        type: string
      imu_mounting_rotation:
        description: This run's IMU mounting (overrides ingest.imu_mounting_rotation) - a rotation or "estimate".
        anyOf: [{$ref: "#/$defs/rotation"}, {const: estimate}]
      speed_from_reference: {type: boolean, description: "this run's log has no speed stream (overrides ingest.speed_from_reference)"}
      units:
        $ref: "#/$defs/units"
        description: This run's units and signs (override ingest.units key by key).
      stream_clock_offsets:
        $ref: "#/$defs/stream_clock_offsets"
        description: This run's stream clock offsets (overrides ingest.stream_clock_offsets).
      companion_csv:
        description: For format crossbow - the companion log is a plain CSV from a logger (pipeline/io/companion_csv.py); which columns hold time and speed (or cumulative wheel ticks), in which units. Without it a CSV's columns are recognised by name (t_s, time_ms, t_ns, ...; speed_mps, speed_kmh, ...); a motonav v1 log needs nothing.
        type: object
        additionalProperties: false
        properties:
          time_column: {type: string}
          time_unit: {enum: [s, ms, us, ns], default: s}
          speed_column: {type: string}
          speed_unit: {enum: [m/s, km/h, mph], default: m/s}
          ticks_column: {type: string}
          increment_rad: {type: number, exclusiveMinimum: 0, description: "wheel angle per tick, for ticks_column"}
          clock: {type: string, default: host}
      clock_offset_ns:
        description: For format crossbow - host-clock time of the capture's first packet (t_host = t_imu + offset), or "estimate" to find it by cross-correlating motion onset.
        anyOf: [{type: integer}, {const: estimate}]
        default: estimate
      start:
        description: Initial pose for the `survey` policy. Either a distance along the survey's first side, or an explicit pose.
        type: object
        additionalProperties: false
        properties:
          along_m: {type: number, minimum: 0, description: "Start on the centreline of the first side, this far from the corner where travel along it begins."}
          east_m: {type: number}
          north_m: {type: number}
          heading_deg: {type: number, description: "Heading clockwise from north."}
      simulate:
        description: Generate this run with the built-in simulator into raw/simulated/<run>.mcap.
        type: object
        additionalProperties: false
        required: [seed]
        properties:
          seed: {type: integer, minimum: 0}
          route: {enum: [block, figure_eight, weave], default: block, description: "block: the surveyed block in the run's direction; figure_eight (two tangent circles) and weave are laid out from the run's start pose"}
          laps: {type: number, exclusiveMinimum: 0, default: 1.7, description: "laps of the block or figure eight, or wavelengths of the weave"}
          radius_m: {type: number, exclusiveMinimum: 0, default: 25.0, description: "figure eight: radius of each loop"}
          amplitude_m: {type: number, minimum: 0, default: 3.0, description: "weave: lateral amplitude"}
          wavelength_m: {type: number, exclusiveMinimum: 0, default: 60.0, description: "weave: wavelength"}
          cruise_speed_mps: {type: number, exclusiveMinimum: 0, default: 8.0}
          max_lateral_accel_g: {type: number, exclusiveMinimum: 0, description: "this run's lateral-acceleration limit (overrides simulation.max_lateral_accel_g): the corner speed is sqrt(a R), so a run that corners harder fills a second speed range of the λ(u, ω) table"}
          rest_start_s: {type: number, minimum: 0, default: 15.0}
          rest_end_s: {type: number, minimum: 0, default: 15.0}
          format: {enum: [mcap, crossbow], default: mcap, description: "mcap: a ROS 2 MCAP with truth; crossbow: a raw IMU300CC serial capture plus a companion log (no truth)"}
          companion: {enum: [speed, wheel_ticks], default: speed, description: "for format crossbow: what the companion log records"}
          clock_offset_s: {type: number, default: 2.5, description: "for format crossbow: host clock minus IMU clock"}
properties:
  campaign:
    type: object
    additionalProperties: false
    default: {}
    properties:
      name: {type: string, default: campaign}
      description: {type: string, default: ""}
  survey:
    $ref: "#/$defs/survey"
    description: The campaign's surveyed road (a run may name its own, runs.<run>.survey). Without one, runs are scored against their reference only.
    default: {type: none}
  runs:
    description: Runs of the campaign, keyed by a run id (letters, digits, - and _).
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    additionalProperties: {$ref: "#/$defs/run"}
  ingest:
    type: object
    additionalProperties: false
    default: {}
    properties:
      topics:
        type: object
        additionalProperties: false
        default: {}
        properties:
          imu: {type: [string, "null"], default: /imu/data, description: "sensor_msgs/msg/Imu topic; null = the one topic of that type"}
          speed: {type: [string, "null"], default: /vehicle/speed, description: "geometry_msgs/msg/TwistStamped topic (twist.linear.x is the forward speed)"}
          reference: {type: [string, "null"], default: /truth/odom, description: "reference trajectory - nav_msgs/msg/Odometry (truth) or sensor_msgs/msg/NavSatFix (GNSS) - or null for none"}
          wheel_ticks: {type: [string, "null"], default: null, description: "motonav_msgs/msg/WheelTicks topic (rear-wheel tick times, for the Refined Algorithm), or null"}
      time_source: {enum: [header, log], default: header, description: "Time stamp to use: the message header stamp or the MCAP log time."}
      imu_mounting_rotation:
        description: IMU-message frame -> vehicle FLU, or "estimate" (roll and pitch from the mean specific force over straight, steady stretches while moving, rest only as a flagged fallback, identity with the reason when neither; yaw from forward acceleration against d(speed)/dt; reported in qa.json).
        anyOf: [{$ref: "#/$defs/rotation"}, {const: estimate}]
        default: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
      stream_clock_offsets:
        $ref: "#/$defs/stream_clock_offsets"
        default: {speed: 0, reference: 0}
      units:
        $ref: "#/$defs/units"
        default: {gyro: rad_s, speed: m_s, accel: m_s2, speed_sign: 1, speed_scale: 1.0, gyro_signs: [1, 1, 1]}
      speed_from_reference: {type: boolean, default: false, description: "the log has no speed stream: use the reference's ground speed (a central difference of its positions) as the forward speed; scores against that reference are then not independent of it"}
      clock_offset_max_s: {type: number, exclusiveMinimum: 0, default: 3.0, description: "largest clock offset an estimate searches"}
      clock_offset_min_quality: {type: number, minimum: 0, maximum: 1, default: 0.6, description: "an estimated clock offset whose peak correlation is lower is refused - an MCAP stream offset falls back to 0 (reported in qa.json); a Crossbow run with clock_offset_ns: estimate stops with the quality in the error (give the offset)"}
      timing:
        description: Timing contract on each stream's stamps in file order (pipeline/stages/stream_sanity.py) - a step back by more than max_backward_jump_s, or (IMU only) forward by more than max_gap_s, is a break. refuse stops the run naming the file, stream, message and time; truncate keeps the longest consistent IMU segment and clips the other streams to it; qa.json reports either.
        type: object
        additionalProperties: false
        default: {}
        properties:
          max_backward_jump_s: {type: number, minimum: 0, default: 1.0, description: "largest step back between consecutive messages that is sorted as jitter"}
          max_gap_s: {type: number, exclusiveMinimum: 0, default: 5.0, description: "largest IMU gap bridged"}
          on_violation: {enum: [refuse, truncate], default: truncate}
      sanity:
        description: IMU flags in qa.json (not dropped) - an axis at its own extreme value, or all three axes frozen at identical values, for stuck_min_s or longer.
        type: object
        additionalProperties: false
        default: {}
        properties:
          stuck_min_s: {type: number, exclusiveMinimum: 0, default: 0.5}
      validate_crcs: {type: boolean, default: true}
      gnss_origin:
        description: Geodetic position [lat deg, lon deg, alt m] of the survey's local (0, 0), for a NavSatFix reference; null = the first valid fix.
        type: [array, "null"]
        items: {type: number}
        minItems: 3
        maxItems: 3
        default: null
      wheel_radius_m: {type: number, exclusiveMinimum: 0, default: 0.32, description: "rear rolling radius used to turn wheel ticks into speed (E.2)"}
      crossbow:
        description: Crossbow IMU300CC serial captures (scaled mode); the sources disagree on the divisor (2^15 or 2^15 - 1).
        type: object
        additionalProperties: false
        default: {}
        properties:
          gyro_range_dps: {type: number, exclusiveMinimum: 0, default: 100.0}
          accel_range_g: {type: number, exclusiveMinimum: 0, default: 2.0}
          divisor: {enum: [32768, 32767], default: 32768}
          tick_s: {type: number, exclusiveMinimum: 0, default: 7.9e-7, description: "timer tick (counts down)"}
          mounting_rotation:
            $ref: "#/$defs/rotation"
            description: IMU axes -> vehicle FLU; the default assumes the Crossbow's axes are x forward, y right, z down.
            default: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
  condition:
    type: object
    additionalProperties: false
    default: {}
    properties:
      lowpass:
        description: Zero-phase Butterworth low-pass applied to gyro, accelerometer and speed (Figs. 9, 10).
        type: object
        additionalProperties: false
        default: {}
        properties:
          order: {type: integer, minimum: 1, maximum: 10, default: 4}
          cutoff_hz: {type: number, exclusiveMinimum: 0, default: 3.0}
          gyro: {$ref: "#/$defs/lowpass_override"}
          accel: {$ref: "#/$defs/lowpass_override"}
          speed: {$ref: "#/$defs/lowpass_override"}
      bias:
        description: "Gyro bias: initial = mean over the initial rest interval (the thesis); interpolated = mean over every rest interval (start, middle or end of the log), interpolated in time between them; auto = interpolated where the log has a rest, else course (with a reference) or median; course = fitted to the reference's course rate over motion (eqs. 1-3); median = median of the yaw gyro over motion; none; or {method: fixed, value_rad_s: b or [bx, by, bz]}, {method: window, t_s: [a, b]} (mean over seconds a..b after the first sample). The method used and its uncertainty are in condition.json."
        default: interpolated
        anyOf:
          - enum: [initial, interpolated, auto, course, median, none]
          - type: object
            additionalProperties: false
            required: [method, value_rad_s]
            properties:
              method: {const: fixed}
              value_rad_s:
                anyOf: [{type: number}, {type: array, items: {type: number}, minItems: 3, maxItems: 3}]
          - type: object
            additionalProperties: false
            required: [method, t_s]
            properties:
              method: {const: window}
              t_s: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2}
      use_reference:
        description: "Use the reference trajectory (a real log's GNSS) to find rest (where it can tell, it overrides the speed signal), to check the speed signal (motion at rest, dropouts, scale) and for bias: course. Never for a simulated truth: that hands the estimator the answer."
        type: boolean
        default: false
      reference_window_s: {type: number, exclusiveMinimum: 0, default: 1.0, description: "central-difference window for the reference's speed and course"}
      speed_check:
        type: object
        additionalProperties: false
        default: {}
        properties:
          at_rest: {enum: [flag, zero], default: zero, description: "speed that reads motion while the reference and the gyro agree the vehicle stands (a stale logger value): flag = report only; zero = report and set it to 0 (needs use_reference)"}
      speed_source:
        description: "Forward speed the navigation uses: circuit = the logged speed, residual at rest suppressed (Fig. 16); accel = integrated forward accelerometer with the rest adjustment (Fig. 11); ticks = wheel ticks (E.3)."
        enum: [circuit, accel, ticks]
        default: circuit
      stationary:
        description: Automatic detection of rest intervals; the gyro bias is the mean over the initial one.
        type: object
        additionalProperties: false
        default: {}
        properties:
          speed_threshold_mps: {type: number, minimum: 0, default: 0.05}
          gyro_threshold_rad_s: {type: number, exclusiveMinimum: 0, default: 0.05, description: "on |ω − median at rest| after low-pass"}
          min_duration_s: {type: number, exclusiveMinimum: 0, default: 3.0}
          trim_s: {type: number, minimum: 0, default: 0.5}
          max_start_s: {type: number, minimum: 0, default: 5.0, description: "The initial rest interval must begin this soon after the first sample."}
          reference_speed_threshold_mps: {type: number, minimum: 0, default: 0.3, description: "with use_reference: the reference stands below this speed (GNSS jitter is a few dm/s)"}
          adaptive_gyro_threshold: {type: boolean, default: false, description: "rest threshold = 3 x the median gyro activity while slow, between gyro_threshold_rad_s and 0.2 rad/s: follows the idle level of an engine that runs through the stops"}
  navigate:
    type: object
    additionalProperties: false
    default: {}
    properties:
      lambda: {type: number, exclusiveMinimum: 0, default: 1.1, description: "λ of eq. 2"}
      max_roll_deg: {type: number, exclusiveMinimum: 0, maximum: 89, default: 60.0, description: "sin φ is clipped here (counted in the path metadata)"}
      initial_pose: {enum: [survey, reference, se2], default: survey, description: "survey: the run's configured start; reference: the reference's position and course at its first moment of steady motion (the path starts there); se2: start at the survey pose, then move the path by the rigid motion that best fits the reference over its first align_seconds of motion"}
      align_seconds: {type: number, exclusiveMinimum: 0, default: 30.0, description: "for initial_pose se2: seconds of motion the fit uses"}
      start_speed_mps: {type: number, exclusiveMinimum: 0, default: 1.5, description: "for initial_pose reference: the reference moves steadily once its speed stays above this ..."}
      start_hold_s: {type: number, minimum: 0, default: 3.0, description: "... for this long: the first steady motion, whose course is the start heading (the path starts there with start_at: steady)"}
      start_course_window_s: {type: number, exclusiveMinimum: 0, default: 1.0, description: "for initial_pose reference: the start heading is the reference's course over this window (central difference)"}
      start_at: {enum: [first_motion, steady], default: first_motion, description: "for initial_pose reference: first_motion = the path starts where the reference first moves (above start_speed_mps for start_motion_min_s), heading carried back by the yaw gyro from the first steady stretch, so a ride that moves, stops and moves on is navigated whole; steady = it starts at the first steady stretch (start_hold_s)"}
      start_motion_min_s: {type: number, exclusiveMinimum: 0, default: 1.0, description: "for start_at first_motion: the reference moves once above start_speed_mps for this long (shorter: GNSS jitter at rest)"}
      algorithms:
        description: Algorithms to run on every run (thesis Flowcharts 1-4 and the roll-blind baseline).
        type: array
        uniqueItems: true
        minItems: 1
        items: {enum: [basic, noroll, simplified, complete, refined]}
        default: [basic, noroll]
      roll_models:
        description: Roll models the Basic Algorithm runs with (pendulum is eq. 2 with lambda; the others have no lambda).
        type: array
        uniqueItems: true
        minItems: 1
        items: {enum: [pendulum, slab, avery, arctan, toroidal, fused, fused_kf]}
        default: [pendulum]
      roll_params:
        type: object
        additionalProperties: false
        default: {}
        properties:
          slab:
            type: object
            additionalProperties: false
            default: {}
            properties:
              k: {type: number, default: -0.01, description: "(lambda1 - lambda3)/(m g l) of eq. C.8 [s^2]"}
          avery:
            type: object
            additionalProperties: false
            default: {}
            properties:
              r: {type: number, minimum: 0, default: 0.075, description: "tyre minor radius [m] (C.10)"}
              l: {type: number, exclusiveMinimum: 0, default: 0.55, description: "pendulum length [m] (C.10)"}
          toroidal:
            type: object
            additionalProperties: false
            default: {}
            properties:
              h: {type: number, exclusiveMinimum: 0, default: 0.55, description: "centre-of-mass height [m]; nominal catalogue value (= simulation.com_height_m; the simulator draws each run's machine around it)"}
              t: {type: number, minimum: 0, default: 0.075, description: "tyre crown radius [m]; nominal catalogue value (mean of simulation.crown_radius_front_m and _rear_m)"}
          fused:
            description: "Pendulum (or another model) roll below crossover_hz, the integrated roll-rate gyro above it: a zero-phase complementary filter (pipeline/core/roll.py)."
            type: object
            additionalProperties: false
            default: {}
            properties:
              crossover_hz: {type: number, exclusiveMinimum: 0, default: 0.1}
              base: {enum: [pendulum, slab, avery, arctan, toroidal], default: pendulum, description: "the low-frequency roll model (pendulum uses navigate.lambda)"}
          fused_kf:
            description: "The same fusion as a two-state Kalman filter (roll, roll-rate bias) with an RTS smoother; crossover_hz sets its bandwidth."
            type: object
            additionalProperties: false
            default: {}
            properties:
              crossover_hz: {type: number, exclusiveMinimum: 0, default: 0.1}
              base: {enum: [pendulum, slab, avery, arctan, toroidal], default: pendulum}
              bias_time_constant_s: {type: number, exclusiveMinimum: 0, default: 100.0, description: "scale on which the roll-rate bias may wander"}
          arctan: {type: object, additionalProperties: false, default: {}}
          pendulum: {type: object, additionalProperties: false, default: {}}
      simplified_speed: {enum: [accel, signals], default: accel, description: "speed for the Simplified Algorithm: the adjusted accelerometer integral (as the thesis) or the conditioned speed signal"}
      refined:
        type: object
        additionalProperties: false
        default: {}
        properties:
          formula: {enum: [E.2, E.3], default: E.3}
          r1_m: {type: number, exclusiveMinimum: 0, default: 0.23, description: "torus major radius r1 (E.1) [m]; the nominal catalogue value (r1 + r2 = simulation.wheel_radius_rear_m), not a simulated run's drawn tyre"}
          r2_m: {type: number, minimum: 0, default: 0.09, description: "torus minor radius r2 (E.1) [m]; nominal catalogue value (= simulation.crown_radius_rear_m)"}
          roll_model: {enum: [pendulum, slab, avery, arctan, toroidal], default: pendulum}
  score:
    description: Metrics against the survey and, where the log has one, the reference trajectory.
    type: object
    additionalProperties: false
    default: {}
    properties:
      alignment: {enum: [none, origin, se2], default: none, description: "alignment of the path to the reference before ATE (se2 = best rigid fit, Umeyama)"}
      align_seconds: {type: [number, "null"], exclusiveMinimum: 0, default: 30.0, description: "se2 alignment uses the first this many seconds (null = the whole run)"}
      drift_segments_m: {type: array, items: {type: number, exclusiveMinimum: 0}, default: [100.0, 200.0, 400.0], description: "KITTI-style drift segment lengths along the reference"}
      corner_window_m: {type: number, exclusiveMinimum: 0, default: 25.0, description: "half-length of the centreline window around each corner for corner cutting"}
      window:
        description: "Score only the path's first max_s seconds and max_m metres (from its start: the first moment of steady motion under navigate.initial_pose reference); null = no limit."
        type: object
        additionalProperties: false
        default: {}
        properties:
          max_s: {type: [number, "null"], exclusiveMinimum: 0, default: null}
          max_m: {type: [number, "null"], exclusiveMinimum: 0, default: null}
  sweep:
    type: object
    additionalProperties: false
    default: {}
    properties:
      lambda:
        type: object
        additionalProperties: false
        default: {}
        properties:
          start: {type: number, exclusiveMinimum: 0, default: 0.8}
          stop: {type: number, exclusiveMinimum: 0, default: 1.6}
          step: {type: number, exclusiveMinimum: 0, default: 0.02}
      cutoff_hz:
        description: Low-pass cutoffs to sweep (the run is re-conditioned for each); empty = the condition stage's cutoff.
        type: array
        items: {type: number, exclusiveMinimum: 0}
        default: []
      fused_crossover_hz:
        description: Crossover frequencies of the fused roll models (navigate.roll_models fused, fused_kf) swept beside the lambda grid.
        type: array
        items: {type: number, exclusiveMinimum: 0}
        default: [0.01, 0.02, 0.03, 0.05, 0.1, 0.2]
      objective:
        description: "What the best lambda minimises: xte = XTE RMS against the survey; position = mean position error against the reference (in score.window); outage = the p95 end error of outages of outages.objective_length_s (issue #27; for logs with a reference and no survey); auto = xte where the runs have a survey, else position."
        enum: [auto, xte, position, outage]
        default: auto
      algorithms:
        description: Algorithms scored beside the lambda grid (every roll model of navigate.roll_models for basic); empty = navigate.algorithms.
        type: array
        items: {enum: [basic, noroll, simplified, complete, refined]}
        default: []
  calibration:
    type: object
    additionalProperties: false
    default: {}
    description: "Issue #27: what to fit from the reference (rule calibrate, pipeline/stages/calibrate.py), and on what; a score never uses the samples its calibration used."
    properties:
      fit:
        description: "What to fit: speed_scale (reference ground distance over the logged speed's), gyro_bias (residual yaw-gyro bias, eq. 1), gyro_scale (with the bias, a line), lambda (the Basic yaw rate against the course rate, eqs. 2, 3), fused_crossover (the crossover of each fused roll model in navigate.roll_models, by the same yaw-rate fit, on a log grid over 0.01-2 Hz widened to sweep.fused_crossover_hz). Empty: no calibration (the rule is not run)."
        type: array
        items: {enum: [speed_scale, gyro_bias, gyro_scale, lambda, fused_crossover]}
        default: []
      split:
        description: "window: the run's first `seconds` of motion calibrate, the rest is scored; blocks: alternating `block_s` blocks; other_runs: the other runs of the same vehicle (runs.<run>.vehicle), leave-one-run-out (a vehicle with one run falls back to window)."
        enum: [window, blocks, other_runs]
        default: window
      seconds: {type: number, exclusiveMinimum: 0, default: 60.0, description: "for split window: seconds of motion that calibrate"}
      block_s: {type: number, exclusiveMinimum: 0, default: 120.0, description: "for split blocks: block length [s] (an outage longer than this always overlaps a calibration block)"}
      jackknife_block_s: {type: number, exclusiveMinimum: 0, default: 5.0, description: "block length [s] of the delete-one-block jackknife that gives each value's ±"}
      min_speed_mps: {type: number, minimum: 0, default: 1.5, description: "calibration samples: the reference moves faster than this (and the logged speed faster than 1 m/s)"}
  outages:
    type: object
    additionalProperties: false
    default: {}
    description: "Issue #27: the GNSS-outage score (rule outages, pipeline/stages/outages.py) of every run with a reference."
    properties:
      enabled: {type: boolean, default: true, description: "score simulated outages where a run has a reference"}
      lengths_s:
        type: array
        items: {type: number, exclusiveMinimum: 0}
        minItems: 1
        default: [10.0, 30.0, 60.0, 100.0]
        description: outage lengths [s]
      every_s: {type: number, exclusiveMinimum: 0, default: 10.0, description: "an outage starts every this many seconds of the reference's motion"}
      min_speed_mps: {type: number, minimum: 0, default: 1.5, description: "the reference moves above this speed (the naive bar's 1.5 m/s)"}
      variants:
        type: array
        items: {enum: [basic, basic-fused, basic-fused_kf, basic-toroidal, basic-avery, basic-slab, basic-arctan]}
        default: [basic, basic-fused]
        description: "path variants dead-reckoned through each outage (each also uncalibrated when a calibration is applied), beside the constant-velocity and naive baselines"
      objective_length_s: {type: number, exclusiveMinimum: 0, default: 30.0, description: "for sweep.objective outage: the outage length whose p95 end error the sweep minimises"}
  report:
    type: object
    additionalProperties: false
    default: {}
    properties:
      simulation_sections: {enum: [auto, "on", "off"], default: auto, description: "model tracking, the error-analysis Monte Carlo and the lambda(u, omega) table fitted to the truth: auto = when the campaign has a simulated run"}
  error_analysis:
    description: Appendix E - the gyro budget of eq. E.17 and Monte-Carlo error growth.
    type: object
    additionalProperties: false
    default: {}
    properties:
      lateral_error_m: {type: array, items: {type: number, exclusiveMinimum: 0}, default: [1.0, 3.65]}
      distance_m: {type: array, items: {type: number, exclusiveMinimum: 0}, default: [100.0, 250.0, 500.0, 1000.0]}
      speed_mps: {type: number, exclusiveMinimum: 0, default: 7.0}
      monte_carlo_runs: {type: integer, minimum: 2, default: 40}
      duration_s: {type: number, exclusiveMinimum: 0, default: 300.0}
      seed: {type: integer, minimum: 0, default: 17}
  lambda_study:
    description: "The λ decomposition and sensitivity study (rule lambda_study, pipeline/stages/lambda_study.py): the simulated block runs re-simulated in memory with each effect off, each uncertain parameter moved, and one run per direction over several seeds."
    type: object
    additionalProperties: false
    default: {}
    properties:
      lambda_step: {type: number, exclusiveMinimum: 0, default: 0.005, description: "step of the λ grid 0.7-1.7 on which λ* is found"}
      max_runs: {type: integer, minimum: 0, default: 6, description: "at most this many of the campaign's simulated block runs are re-simulated (0: all): both directions, each direction's seed template first, the rest evenly spaced; the study simulates each run it uses about 28 times, so without a limit a 96-run campaign makes it the longest job by far"}
      max_laps: {type: number, exclusiveMinimum: 0, default: 2.0, description: "each re-simulated run is cut to at most this many laps (its memory and time are those of a run this long)"}
      seeds_per_direction: {type: integer, minimum: 0, default: 10, description: "seeds per direction for the cw/ccw comparison (0 or 1: skipped)"}
      seed_base: {type: integer, minimum: 0, default: 5000, description: "first seed of the cw runs (ccw: + 1000)"}
      cases_per_job: {type: integer, minimum: 1, default: 5, description: "consecutive cases of the study per job (rule lambda_study_case): 5 (the default campaign's 30 cases in 6 jobs) pays a job's start-up (imports, compiled kernels, the survey grid: about 2 s) once per 5 cases of about 3 s; 1 runs every case as its own job, for a cluster with many more cores than cases"}
      seed_templates:
        type: object
        additionalProperties: false
        default: {cw: cw1, ccw: ccw1}
        properties:
          cw: {type: string}
          ccw: {type: string}
  simulation:
    description: Parameters of the built-in simulator shared by all simulated runs.
    type: object
    additionalProperties: false
    default: {}
    properties:
      imu_rate_hz: {type: number, exclusiveMinimum: 0, default: 100.0}
      lane_offset_m: {type: number, default: 0.5, description: "rider's line to the right of the centreline"}
      wander_m: {type: number, minimum: 0, default: 0.25}
      corner_transition_m: {type: number, exclusiveMinimum: 0, default: 4.0}
      max_lateral_accel_g: {type: number, exclusiveMinimum: 0, default: 0.35}
      com_height_m: {type: number, exclusiveMinimum: 0, default: 0.55, description: "catalogue (nominal) values from here to wheel_radius_rear_m: what the estimator is told; each run's machine is drawn around them (simulation.draws)"}
      crown_radius_front_m: {type: number, minimum: 0, default: 0.06}
      crown_radius_rear_m: {type: number, minimum: 0, default: 0.09}
      wheel_radius_rear_m: {type: number, exclusiveMinimum: 0, default: 0.32}
      roll_natural_freq_rad_s: {type: number, exclusiveMinimum: 0, default: 5.0, description: "unused since roll comes from the lean equation of motion (kept so old configs validate)"}
      epoch_ns: {type: integer, default: 1066212000000000000, description: "start time of the first run (2003-10-15 10:00 UTC)"}
      sideslip_per_g_rad: {type: number, minimum: 0, default: 0.09, description: "body sideslip per g of lateral acceleration (about 1/11 rad: the load-normalised cornering stiffness of Sharp 1971); the nose points into the turn"}
      stops: {type: array, items: {type: number, minimum: 0}, default: [], description: "mid-run stops: distances along the route [m] where the rider comes to rest"}
      stop_s: {type: number, minimum: 0, default: 5.0, description: "duration of each mid-run stop"}
      effects:
        description: "Physical effects of the simulator, each switchable off for a study (pipeline/sim/effects.py)."
        type: object
        additionalProperties: false
        default: {}
        properties:
          lean_dynamics: {type: boolean, default: true, description: "roll from the lean equation of motion and a path-following rider; false: the steady toroidal lean, no lead"}
          sideslip: {type: boolean, default: true}
          leaned_wheel_radius: {type: boolean, default: true, description: "false: the wheel turns on its upright radius whatever the lean"}
          braking_pitch: {type: boolean, default: true}
          sensor_errors: {type: boolean, default: true, description: "false: ideal IMU and speed circuit, no calibration, mounting or start-heading error"}
          vibration: {type: boolean, default: true, description: "engine and road vibration on the IMU"}
          road: {type: boolean, default: true, description: "false: a flat smooth road (no grade, camber, roughness)"}
          lever_arm: {type: boolean, default: true, description: "false: the IMU at the centre of mass"}
          rider_lean: {type: boolean, default: true, description: "false: rider and frame lean together"}
          machine_draws: {type: boolean, default: true, description: "false: the simulated machine is exactly the catalogue one (no tyre/crown/CoM draws)"}
      draws:
        description: "Per-run draws of the simulated machine and sensors about the catalogue values above (truth kept from the estimator; recorded in the MCAP metadata)."
        type: object
        additionalProperties: false
        default: {}
        properties:
          tyre_radius_sigma: {type: number, minimum: 0, default: 0.005, description: "relative 1-sigma of the rear rolling radius (pressure, wear, load)"}
          crown_radius_sigma: {type: number, minimum: 0, default: 0.1, description: "relative 1-sigma of each crown radius"}
          com_height_sigma_m: {type: number, minimum: 0, default: 0.02}
          speed_calibration_sigma: {type: number, minimum: 0, default: 0.015, description: "relative 1-sigma of the radius the speed circuit is calibrated on"}
          start_heading_sigma_deg: {type: number, minimum: 0, default: 1.0, description: "rider's start heading minus the surveyed side's direction"}
          rider_lean_ratio_mean: {type: number, default: 0.0, description: "rider lean relative to the frame per unit lean (>0 leans in)"}
          rider_lean_ratio_sigma: {type: number, minimum: 0, default: 0.3}
      imu_lever_arm_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, default: [0.2, 0.0, -0.15], description: "IMU position from the centre of mass, body FRD (forward, right, down)"}
      road:
        description: "Road of a block route (pipeline/sim/road.py); sides in the survey's order (0 = the first side, then clockwise)."
        type: object
        additionalProperties: false
        default: {}
        properties:
          grade_pct: {type: array, items: {type: number}, minItems: 4, maxItems: 4, default: [0, 0, 0, 0], description: "grade along each side in the survey's clockwise direction, uphill positive [%]; shifted by a common amount if it does not close"}
          camber_pct: {type: array, items: {type: number}, minItems: 4, maxItems: 4, default: [0, 0, 0, 0], description: "cross slope of each side falling towards the block's outside [%]"}
          roughness_gd_n0_m3: {type: number, minimum: 0, default: 1.6e-5, description: "ISO 8608 displacement PSD at 0.1 cycle/m (class A 16e-6, B 64e-6)"}
          blend_m: {type: number, exclusiveMinimum: 0, default: 15.0}
          heave_hz: {type: number, exclusiveMinimum: 0, default: 1.5}
          pitch_hz: {type: number, exclusiveMinimum: 0, default: 2.0}
          suspension_damping_ratio: {type: number, exclusiveMinimum: 0, default: 0.35}
      vibration:
        description: "Engine and road vibration on the IMU (pipeline/sim/vibration.py); all priors."
        type: object
        additionalProperties: false
        default: {}
        properties:
          internal_rate_hz: {type: number, exclusiveMinimum: 0, default: 4000.0}
          idle_rpm: {type: number, exclusiveMinimum: 0, default: 1100.0}
          shift_rpm: {type: number, exclusiveMinimum: 0, default: 4500.0}
          engine_accel_mps2: {type: array, items: {type: number, minimum: 0}, minItems: 3, maxItems: 3, default: [0.4, 0.6, 1.2], description: "firing-frequency amplitude per FRD axis at 3000 rpm"}
          engine_gyro_rad_s: {type: array, items: {type: number, minimum: 0}, minItems: 3, maxItems: 3, default: [0.006, 0.004, 0.003]}
          road_accel_rms_mps2: {type: array, items: {type: number, minimum: 0}, minItems: 3, maxItems: 3, default: [0.15, 0.2, 0.6], description: "rms at 10 m/s (scales with speed)"}
          road_gyro_rms_rad_s: {type: array, items: {type: number, minimum: 0}, minItems: 3, maxItems: 3, default: [0.01, 0.01, 0.004]}
      rider:
        description: "The path-following rider (pipeline/sim/vehicle.py RiderParams)."
        type: object
        additionalProperties: false
        default: {}
        properties:
          preview_s: {type: number, minimum: 0, default: 0.5}
          lean_natural_freq_rad_s: {type: number, exclusiveMinimum: 0, default: 3.5}
          lean_damping_ratio: {type: number, exclusiveMinimum: 0, default: 1.0, description: "critically damped: no lean overshoot past upright at a corner exit"}
          path_natural_freq_rad_s: {type: number, exclusiveMinimum: 0, default: 0.8}
          path_damping_ratio: {type: number, exclusiveMinimum: 0, default: 0.9}
          steer_lag_s: {type: number, exclusiveMinimum: 0, default: 0.05}
      imu:
        description: "Crossbow IMU300CC-100 error model (pipeline/sim/imu_sensor.py). Defaults are priors, not datasheet values (none was found): see the module docstring for their sources."
        type: object
        additionalProperties: false
        default: {}
        properties:
          gyro_turn_on_bias_deg_s: {type: number, minimum: 0, default: 0.5}
          gyro_bias_instability_deg_h: {type: number, minimum: 0, default: 18.0, description: "Gauss-Markov steady-state sigma"}
          gyro_bias_tau_s: {type: number, exclusiveMinimum: 0, default: 300.0}
          gyro_arw_deg_rt_h: {type: number, minimum: 0, default: 1.5, description: "angle random walk"}
          gyro_scale_factor_sigma: {type: number, minimum: 0, default: 0.002}
          gyro_cross_axis_sigma: {type: number, minimum: 0, default: 0.001}
          accel_turn_on_bias_mg: {type: number, minimum: 0, default: 10.0}
          accel_bias_instability_mg: {type: number, minimum: 0, default: 1.2}
          accel_vrw_mg_rt_hz: {type: number, minimum: 0, default: 0.5}
          misalignment_deg: {type: number, minimum: 0, default: 1.0, description: "1-sigma IMU mounting error per axis, drawn per run (issue #16: about 1 deg)"}
          anti_alias_hz: {type: number, exclusiveMinimum: 0, default: 50.0, description: "the IMU's anti-alias low-pass (2-pole Butterworth) corner; a prior, no IMU300CC figure found (pipeline/sim/vibration.py)"}
      speed_circuit:
        type: object
        additionalProperties: false
        default: {}
        properties:
          pulses_per_rev: {type: integer, minimum: 1, default: 48}
          rate_hz: {type: number, exclusiveMinimum: 0, default: 50.0}
          window_s: {type: number, exclusiveMinimum: 0, default: 0.05}
          residual_probability: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "chance that a stop shows the residual velocity (Fig. 16)"}
          residual_tau_s: {type: number, exclusiveMinimum: 0, default: 1.5}
