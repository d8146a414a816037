# marsdeploy defaults. Every value names its source: "Table N" / "Eq. N" / "Sec. N" refer to
# Fujita & Nagai (2017); "assumption" marks a choice the paper does not make, with the reason.
# Each key's unit, bounds or options and reason are declared on its field in sim_core/config.py;
# docs/configuration.md lists them all.
#
# Design frame used for geometry below (the paper's Table 3 footnote): origin on the leading edge,
# upper surface, spanwise centre of the centre wing; x aft, y towards the right wing (B), z up.

bodies:
  A:  # centre body: centre wing, fuselage, tail (Table 3)
    mass_kg: 4.3                      # Table 3
    cg_m: [0.2, 0.0, 0.0]             # Table 3 (X_CG, Y_CG, Z_CG)
    inertia_kgm2:                     # Table 3, about the CG, body axes (X fwd, Y right, Z down)
      xx: 0.20
      yy: 1.1
      zz: 1.2
      xy: 0.0
      xz: -0.088                      # Table 3 I_XZ, taken as the tensor element J_xz
      yz: 0.0
  B:  # right wing (Table 3)
    mass_kg: 0.16
    cg_m: [0.2, 0.80, 0.0]
    inertia_kgm2: {xx: 0.0087, yy: 0.0039, zz: 0.012, xy: 0.0, xz: 0.0, yz: 0.0}
  C:  # left wing (Table 3)
    mass_kg: 0.16
    cg_m: [0.2, -0.80, 0.0]
    inertia_kgm2: {xx: 0.0087, yy: 0.0039, zz: 0.012, xy: 0.0, xz: 0.0, yz: 0.0}

geometry:
  chord_m: 0.51                       # Table 3
  span_centre_m: 0.80                 # Table 3, b_A
  span_outer_m: 0.80                  # Table 3, b_out = b/3 (Sec. 5.2)
  plate_thickness_m: 0.05             # Sec. 5.3, the paper's inertia assumption

hinges:
  # Hinge axes are parallel to body X (chordwise, Sec. 3) through (y, z) in the design frame.
  # assumption: the folded wings lie stacked under the fuselage; a hinge at depth z folds its wing
  # to depth 2z. Left wing C (released first) is the outermost (lowest), 6 cm below B, leaving a
  # 1 cm gap between the 5 cm plates.
  right_y_m: 0.40                     # b_A / 2 (Table 3 spans)
  right_z_m: -0.05                    # assumption: B folds to z = -0.10 m
  left_y_m: -0.40
  left_z_m: -0.08                     # assumption: C folds to z = -0.16 m
  # The end of the stroke in two parts, as a deployable hinge is built (docs/model.md, "End of
  # stroke"): an arrival absorber that takes the wing's kinetic energy over the last part of the
  # stroke, and a latch that engages at aligned and then holds the wing with structural stiffness.
  # Energy bound: holding the peak hinge moment near M needs E / M of travel; the gust-driven left
  # wing brings about 14-17 J, so 0.8-1 rad (45-60 deg) or more for M = 17 N m.
  lock:
    model: latch                      # assumption: latch | kinematic (a rigid lock after a plastic
                                      # impact) | linear_stop (the two-sided stop below, alone)
  # The defaults are the `hardware` preset (sim_core/data/presets/hardware.yaml; `mars-deploy
  # presets` lists every preset). The values marked "calibrated (study 3)" come from
  # docs/calibration.md, part 3: the search of docs/calibration_plan_3.md over the stated ranges,
  # fitted on the paper's S01 and S08 only, the best-ranked candidate (30) that passed the plan's
  # direct guards. A rate damper over most of the stroke slows the wing before the latch.
  absorber:
    law: progressive_damper           # assumption: progressive_damper | none
    stroke_deg: 132.2                 # calibrated (study 3, range 30-180): engaged over the last
                                      # 132 deg of the stroke, a rate damper more than an absorber
    c_max_Nms_per_rad: 2.383          # calibrated (study 3, range 0.1-5): coefficient at full
                                      # engagement
    exponent: 2.527                   # calibrated (study 3, range 0-3): c = c_max x^p, x the
                                      # engagement: light at first, heavy near aligned
  latch:
    stiffness_Nm_per_rad: 1866.0      # calibrated (study 3, range 1031-5000): 0.55 deg under
                                      # 18 N m; a latch may give at most 1 deg
    damping_ratio: 0.1                # assumption (range 0.02-0.3): structural damping of the
                                      # latched wing, of the critical 2 sqrt(k I_hinge)
    damping_ramp_deg: 0.2             # assumption: damping grows over the first 0.2 deg of latch
                                      # deflection (no torque jump at engagement)
  stop:
    # lock.model linear_stop only (the model of earlier versions): one two-sided spring-damper
    # about 180 deg does both jobs, absorbing the arrival and holding the wing, with the
    # stiffness of the wing's first flapwise mode, k = I_hinge (2 pi f1)^2, f1 = 4 Hz.
    stiffness_Nm_per_rad: 22.0
    damping_ratio: 0.2                # an elastomer stop pad plus structural damping
    damping_ramp_deg: 1.0             # damping grows over the first 1 deg of compression
  seat:
    # assumption: a released wing pushed beyond folded (theta < 0) by the air rests on the
    # fuselage (B) or on the folded wing B (C) along its whole span; a stiff support (0.1 deg
    # under 2 N m), same damping-ramp law as the stop, and it can only push.
    stiffness_Nm_per_rad: 1000.0
    damping_ratio: 0.5

tail:
  # assumption: the paper gives only the horizontal-tail incidence. Arms and chords are typical
  # of the aircraft's fuselage; the horizontal-tail area is sized so the deployed glide trims at the
  # paper's 8.8 deg (sim_core.trim.size_horizontal_tail); the vertical tail to a volume coefficient
  # of 0.04.
  horizontal:
    area_m2: 0.233                    # sized: trims at 8.8 deg, 65.0 m/s (sim_core.trim)
    chord_m: 0.25
    x_m: 1.10                         # design-frame x of the tail's mid-chord (0.9 m behind the CG)
    z_m: 0.0
    incidence_deg: 5.0                # Sec. 3: 5 deg, leading edge down positive
  vertical:
    area_m2: 0.131
    chord_m: 0.25
    x_m: 1.10
    z_m: 0.15                         # centre of the fin above the wing plane

aero:
  enabled: true                       # false turns every aerodynamic force and moment off
  table_file: flat_plate_360_gentle.csv  # assumption: the shipped substitute for Okamoto et al.
                                      # with no post-stall loss of normal force (their plates at
                                      # Re 1e3-1e4 and low-aspect-ratio plates stall gently);
                                      # flat_plate_360.csv: the same with the post-stall dip; a
                                      # path replaces it
  sideslip: crossflow                 # assumption: crossflow (independence principle) | isotropic
  spanwise_friction_cd: 0.0175        # assumption: sideslip by the cross-flow principle; the
                                      # spanwise velocity adds laminar friction only (2 x 1.328/sqrt(Re), Re ~ 2.3e4)
  fuselage_drag_area_m2: 0.003        # assumption: 0.1 m x 0.1 m fuselage, CD 0.3, at A's CG; small
  C_L_W_max: 1.0                      # Eq. (1), the paper's maximum lift coefficient

atmosphere:
  # NASA Glenn "Mars Atmosphere Model - Metric Units" (Mars Global Surveyor fit); h in metres
  T_low_c0: -31.0                     # degC, h < h_break
  T_low_slope: -0.000998              # degC/m
  T_high_c0: -23.4                    # degC, h >= h_break
  T_high_slope: -0.00222              # degC/m
  h_break_m: 7000.0
  p0_kPa: 0.699
  p_decay_per_m: 0.00009
  gas_constant_kJ_per_kgK: 0.1921

gravity:
  enabled: true                       # false turns gravity off
  g0_mps2: 3.71                       # Mars surface gravity; "law of gravity" (Sec. 3), 3.69 at 8 km
  radius_m: 3389500.0                 # Mars mean radius

initial:
  height_m: 8000.0                    # Table 4 h0
  speed_mps: 65.0                     # Table 4 U_A0 (flight-path angle -90 deg, nose down)
  pitch_deg: 0.0                      # Table 4 theta_A0; velocity stays vertical (Sec. 5.4)

gust:
  # Sec. 5.4: horizontal, from the right-wing side to the left-wing side of the aircraft at t = 0
  # (the paper's worst case). How it meets the aircraft is not in the paper (docs/model.md):
  speed_mps: 30.0                     # Sec. 5.4 mean; the amplitude U
  model: steady                       # a priori (docs/calibration_plan_2.md, section 1): steady
                                      # (U from t = 0, the aircraft at rest sideways: Table 4's
                                      # V_A0 = W_A0 = 0, the gust "in the initial condition") |
                                      # one_minus_cos (the aircraft drifts with the air and meets a
                                      # discrete gust U/2 (1 - cos(pi s / H)), s the distance
                                      # fallen, 0 <= s <= 2 H; CS-25.341's shape) | ramp_hold (the
                                      # same rise over H, then U held)
  gradient_m: 80.64                   # one_minus_cos and ramp_hold only: H, m of fall (the first
                                      # study's calibrated value, range 15-90)
  axis: inertial                      # assumption: inertial | body (along A's current -Y)

deployment:
  F: 0.7                              # Eq. (1) deployment torque scale; the paper's design point
  T_SR: 1.0                           # s, right-wing deployment delay; the paper's design point
  T_SL: 0.0                           # s, left-wing delay (Table 4)
  design_height_m: 8000.0             # assumption: T_aero of Eq. (1) at the nominal condition,
  design_speed_mps: 65.0              # held fixed while the dispersions vary (it is hardware)

evaluation:
  # Evaluation-only choices: `mars-deploy grid rescore` applies another value to an existing store.
  load_factor: aero_normal            # assumption (the paper does not define it): aero_normal (the
                                      # total aerodynamic force along -Z_A over the total weight: the
                                      # standard structural load factor, on which Table 2's limits
                                      # are built) | aero_lift (normal to A's airflow) |
                                      # accelerometer (specific force at A's CG along -Z_A over g)
  failure_cause:                      # why a failed run failed (docs/robustness.md, "Failure causes")
    lock_horizon_s: 2.0               # assumption: a wing not locked at the end whose remaining
                                      # angle at its end rate takes at most 2 s (one more of the
                                      # paper's windows) is "still moving at the end"; else held
    min_rate_deg_s: 5.0               # assumption: a slower wing is stopped (held by the air)

limits:                               # Table 2
  load_factor_min: -3.0
  load_factor_max: 5.0
  hinge_moment_max_Nm: 18.0
  bending_min_Nm: -16.0
  bending_max_Nm: 26.0

simulation:
  duration_after_last_release_s: 2.0  # Sec. 5.3: the run ends at T_SR + 2 s
  contact_enabled: true               # right-wing-tip / left-wing contact ends the run as a failure

integrator:
  method: abm                         # abm (Adams-Bashforth-Moulton PECE, the paper's) or dop853
  rtol: 1.0e-6                        # assumption: the step study (docs/model.md): rtol 1e-5
                                      # moves 2 % of the grid's runs beyond its bounds
  atol: 1.0e-6
  h_init_s: 0.0005                    # first step of the RK4 starting procedure
  h_min_s: 1.0e-7                     # a smaller step is reported as numerical divergence
  h_max_s: 0.004                      # keeps events and load peaks sampled at >= 250 Hz
  latched_wing: rigid                 # assumption: once both wings have latched and rung down,
                                      # they are held rigid with A (docs/model.md, "Integrator"):
                                      # the same verdicts as the latch resolved to the end
                                      # (docs/model.md, "The step study"), fewer steps
  latch_settle_s: 0.2                 # assumption: 4.6 time constants of the latch's ringing
                                      # (zeta 0.1 at about 37 Hz: 1/(zeta omega) = 0.043 s), 1 %
                                      # of the arrival's ring left

output:
  dt_s: 0.005                         # timeseries.csv sample interval (200 Hz); 0 = every step

dispersions:
  # Sec. 5.4. Each sets the config key it names to mean (nominal run) and to mean + step (the
  # perturbed run of Eq. 6; also mean - step with central differences), step =
  # robustness.step_sigma x sigma. The means override the keys' own values in robustness runs.
  drop_speed: {key: initial.speed_mps, mean: 65.0, sigma: 6.5}     # sigma 10 % of the mean
  gust: {key: gust.speed_mps, mean: 30.0, sigma: 6.0}              # 20 %
  pitch: {key: initial.pitch_deg, mean: 0.0, sigma: 10.0}          # 10 deg
  height: {key: initial.height_m, mean: 8000.0, sigma: 1600.0}     # 20 %

robustness:
  difference: forward                 # Eq. (6) forward differences, as the paper; or central
  step_sigma: 0.674                   # a priori (the paper gives no step; docs/calibration_plan_2.md
                                      # section 1): the forward secant to the median deviation of
                                      # a normal input on its side (0.674 sigma), the slope the
                                      # dispersed inputs meet; 0.1 (a derivative) and 1 (the
                                      # stress view) are reported as sensitivity
  sigma_target: 5.0                   # sigma level the recommended design point must hold

# ---- flight software in the loop (docs/fsil.md) ----------------------------------------------------
sensors:
  rate_hz: 200.0                      # issue #11: >= 200 Hz; the graph's sensor topics' rate
  seed: 0                             # seeds the sensor noise and the actuator jitter
  imu:                                # a small MEMS IMU on A (Bosch BMI088 datasheet typicals)
    accel_noise_density_ug_per_rtHz: 175.0  # BMI088 datasheet: accelerometer noise density
    accel_bias_mg: 20.0               # BMI088 datasheet: zero-g offset
    accel_bias_walk_ug_per_s_rtHz: 20.0     # assumption: not in the datasheet
    gyro_noise_density_dps_per_rtHz: 0.014  # BMI088 datasheet: gyroscope rate noise density
    gyro_bias_dps: 1.0                # BMI088 datasheet: zero-rate offset
    gyro_bias_walk_dps_per_s_rtHz: 0.001    # assumption: not in the datasheet
    accel_range_g: 24.0               # BMI088: largest accelerometer range
    gyro_range_dps: 2000.0            # BMI088: largest gyroscope range
  encoder:
    resolution_deg: 0.02197265625     # 14-bit absolute encoder (AS5047P class): 360 / 16384
    noise_deg: 0.02                   # assumption: about one count
  latch_switch:
    travel_deg: 2.0                   # assumption: a microswitch closing over the last 2 deg
  pressure:
    static_noise_Pa: 0.5              # assumption: 0.05 % of a 0-1200 Pa Mars barometer
    dynamic_noise_Pa: 0.2             # assumption: about 1 % of q (16 Pa) at 65 m/s, 8 km

actuators:
  latency_s: 0.0                      # assumption: the paper's instantaneous release
  jitter_s: 0.0                       # uniform in [0, jitter_s], added to the latency

faults:
  release_right: {kind: none, late_s: 0.0, spring_fraction: 1.0}
  release_left: {kind: none, late_s: 0.0, spring_fraction: 1.0}
  both_at_once: false                 # one release command frees both hinges
  sensor:
    kind: none
    channel: imu
    trigger: time                     # or release_command.W, release.W, lock.W, condition
    t_start_s: 0.0
    t_end_s: 0.0
    delay_s: 0.0                      # an event trigger: the fault starts this long after it
    duration_s: 60.0                  # ... and lasts this long (60: the rest of the run)
    condition_signal: p               # trigger condition: |p| (roll rate of A) ...
    condition_above_dps: 0.0          # ... above this
    bias: 0.0
    probability: 0.0                  # kind intermittent: chance of dropping an active sample
    limit_dps: 2000.0                 # kind saturate: the gyro's clip (2000: the BMI088 range)

flight_software:
  sequencer: fixed                    # fixed | closed_loop | module:Class
  closed_loop:
    trigger_angle_deg: 150.0          # assumption: the left wing far enough out (about 0.7 s)
    margin_s: 0.05                    # assumption: a short wait after the trigger
    timeout_s: 1.0                    # the fallback's time: from T_SL + 1.0 s (the paper's T_SR)
    fallback: sensed                  # assumption: past the timeout, the right wing goes only if
                                      # the left one cannot be seen (no valid left encoder or latch
                                      # switch); a left wing seen short of the trigger (held by the
                                      # air) is waited for, never released into | timeout: at the
                                      # timeout whatever the sensors say
    debounce_samples: 2               # the trigger holds on 2 consecutive samples
  params: {}                          # free keys for a module:Class sequencer (its Params)
  max_time_s: 10.0                    # a run whose sequencer never commands both wings ends here
