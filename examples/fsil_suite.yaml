# An example suite for `mars-deploy fsil examples/fsil_suite.yaml`: the nominal design point,
# dispersion corners, limits tightened until one is violated and the release sequencer's faults.
# Each expect is the verdict sim_core's evaluation gives the scenario (the offline `simulate`
# agrees); tests/test_fsil.py runs this suite through the node graph.
description: nominal, T_SR / F / gust / pitch / height corners, a violated limit, each fault
scenarios:
  - name: nominal
    expect: {status: success}
  - name: t_sr_0.0
    description: both wings at once by schedule (T_SR = T_SL = 0), the tips touch
    config: {deployment.T_SR: 0.0}
    expect: {status: failure, failure_contains: "wing contact"}
  - name: t_sr_2.0
    config: {deployment.T_SR: 2.0}
    expect: {status: success}
  - name: f_0.3
    description: a weak right-wing spring scale F = 0.3 cannot lock the wing against the gust
    config: {deployment.F: 0.3}
    expect: {status: failure, failure_contains: "right wing not locked"}
  - name: f_1.5
    config: {deployment.F: 1.5}
    expect: {status: success}
  - name: hinge_limit_5Nm
    description: the hinge moment limit tightened from 18 to 5 N m; the peak exceeds it
    config: {limits.hinge_moment_max_Nm: 5.0}
    expect: {status: danger, failure_contains: "hinge_moment"}
  - name: load_factor_limit_1.5
    config: {limits.load_factor_max: 1.5}
    expect: {status: danger, failure_contains: "load_factor"}
  - name: fault_both_at_once
    config: {faults.both_at_once: true}
    expect: {status: failure, failure_contains: "contact"}
  - name: fault_never_right
    config: {faults.release_right.kind: stuck}
    expect: {status: failure, failure_contains: "not locked"}
  - name: no_gust
    config: {gust.speed_mps: 0.0}
    expect: {status: success}
  - name: gust_plus_1sigma
    config: {gust.speed_mps: 36.0}
    expect: {status: success}
  - name: pitch_plus_10deg
    config: {initial.pitch_deg: 10.0}
    expect: {status: success}
  - name: pitch_minus_10deg
    config: {initial.pitch_deg: -10.0}
    expect: {status: failure, failure_contains: "not locked"}
  - name: height_6400m
    config: {initial.height_m: 6400.0}
    expect: {status: success}
  - name: closed_loop
    description: the sensor-driven sequencer (right wing after the left encoder reads its trigger)
    sequencer: closed_loop
    expect: {status: success}
  - name: closed_loop_encoder_dropout
    description: the left encoder drops out; the closed loop falls back to its timeout
    sequencer: closed_loop
    config: {faults.sensor: {kind: dropout, channel: encoder_left, t_start_s: 0.0, t_end_s: 10.0}}
    expect: {status: success}
  - name: actuator_latency
    description: 20 ms release latency with up to 10 ms jitter on each command
    config: {actuators.latency_s: 0.02, actuators.jitter_s: 0.01}
    expect: {status: success}
  - name: fault_right_late
    description: the right release fires 0.8 s late (T_SR 1.0 s becomes 1.8 s)
    config: {faults.release_right: {kind: late, late_s: 0.8}}
    expect: {status: success}
  - name: fault_left_weak_spring
    description: the left hinge spring at 30 % of T_deploy cannot bring the wing out in time
    config: {faults.release_left: {kind: weak_spring, spring_fraction: 0.3}}
    expect: {status: failure, failure_contains: "not locked"}
