# The 20-scenario suite of benchmarks/bench_fsil.py: examples/fsil_suite.yaml's 14 and six more
# corners (expected verdicts from the offline simulate on the defaults).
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
    description: a weaker spring scale F = 0.3 deploys both wings, the hinge moment 8.4 N m
    config: {deployment.F: 0.3}
    expect: {status: success}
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
    expect: {status: failure, failure_contains: "wing contact"}
  - name: fault_never_right
    config: {faults.release_right.kind: stuck}
    expect: {status: failure, failure_contains: "right wing not locked"}
  - name: no_gust
    config: {gust.speed_mps: 0.0}
    expect: {status: success}
  - name: gust_plus_1sigma
    config: {gust.speed_mps: 36.0}
    expect: {status: success}
  - name: pitch_plus_10deg
    config: {initial.pitch_deg: 10.0}
    expect: {status: failure, failure_contains: "wing contact"}
  - name: pitch_minus_10deg
    config: {initial.pitch_deg: -10.0}
    expect: {status: success}
  - name: height_6400m
    config: {initial.height_m: 6400.0}
    expect: {status: success}
  - name: t_sr_0.5
    config: {deployment.T_SR: 0.5}
    expect: {status: success}
  - name: t_sr_1.5
    config: {deployment.T_SR: 1.5}
    expect: {status: success}
  - name: f_1.0
    config: {deployment.F: 1.0}
    expect: {status: success}
  - name: gust_minus_1sigma
    config: {gust.speed_mps: 24.0}
    expect: {status: success}
  - name: pitch_plus_5deg
    config: {initial.pitch_deg: 5.0}
    expect: {status: success}
  - name: height_9600m
    config: {initial.height_m: 9600.0}
    expect: {status: success}
