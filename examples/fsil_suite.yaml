# An example suite for `mars-deploy fsil examples/fsil_suite.yaml`: the nominal design point,
# dispersion corners, limits tightened until one is violated, the release sequencer's faults and
# the contact cliff that the fixed delay falls off and the closed loop does not. Each expect is
# the verdict sim_core's evaluation gives the scenario (the offline `simulate` agrees);
# tests/test_fsil.py runs this suite through the node graph. On the shipped defaults (the
# `hardware` preset, docs/calibration.md part 3) the design point deploys safely: a rate damper
# slows each wing before its latch.
description: nominal, T_SR / F / gust / pitch / height corners, a violated limit, each fault
scenarios:
  - name: nominal
    tags: [design_point, events]
    description: the design point deploys safely, the hinge moment well under its 18 N m
    expect:
      status: success
      margins: {hinge_moment: {min: 2.0}, load_factor: {min: 1.0}, wing_bending: {min: 5.0}}
      events:  # the paper's schedule (T_SL 0, T_SR 1 s), no actuator latency
        - {event: release.left, within: [0, 0.001]}
        - {event: release.right, within: [1.0, 1.001]}
        - {event: lock.left, before: release.right}
        - {event: contact, count: 0}
      order: [release.left, lock.left, release.right, lock.right]
      holds:  # the latched wing stays within 1 deg of aligned (the latch's own give)
        - {signal: theta.left, min: 179, max: 181, from: lock.left, to: finished}
  - name: t_sr_0.0
    tags: [schedule, contact, events]
    description: both wings at once by schedule (T_SR = T_SL = 0), the tips touch
    config: {deployment.T_SR: 0.0}
    expect:
      status: failure
      failure_contains: "wing contact"
      events:
        - {event: contact, before: 0.1}
        - {event: lock.left, count: 0}
  - name: t_sr_2.0_f_0.3
    tags: [schedule, torque, deadline]
    description: a weak spring (F 0.3) released 2 s late, the right wing still moving at T_SR + 2 s
    config: {deployment.T_SR: 2.0, deployment.F: 0.3}
    expect: {status: failure, failure_contains: "right wing not locked"}
  - name: f_0.3
    tags: [torque]
    description: a weaker spring scale F = 0.3 still deploys both wings safely, more slowly
    config: {deployment.F: 0.3}
    expect:
      status: success
      events: [{event: lock.left, after: 0.8}]
  - name: f_1.5
    tags: [torque]
    description: a stronger spring scale F = 1.5; the damper keeps the arrival under the limit
    config: {deployment.F: 1.5}
    expect: {status: success, events: [{event: lock.left, before: 0.4}]}
  - name: hinge_limit_5Nm
    tags: [limits, no_gust]
    description: without the gust, the hinge moment limit tightened from 18 to 5 N m (peak 11)
    config: {gust.speed_mps: 0.0, limits.hinge_moment_max_Nm: 5.0}
    expect: {status: danger, failure_contains: "hinge_moment"}
  - name: load_factor_limit_1.4
    tags: [limits, no_gust]
    description: without the gust, the load factor limit lowered from 5 to 1.4 (peak 1.63)
    config: {gust.speed_mps: 0.0, limits.load_factor_max: 1.4}
    expect: {status: danger, failure_contains: "load_factor"}
  - name: fault_both_at_once
    tags: [fault, release, contact]
    config: {faults.both_at_once: true}
    expect: {status: failure, failure_contains: "contact"}
  - name: fault_never_right
    tags: [fault, release]
    config: {faults.release_right.kind: stuck}
    expect: {status: failure, failure_contains: "not locked"}
  - name: no_gust
    tags: [gust, no_gust]
    description: without the gust the design point deploys safely (hinge moment about 11 N m)
    config: {gust.speed_mps: 0.0}
    expect:
      status: success
      margins: {hinge_moment: {min: 2.0}, wing_bending: {min: 5.0}}  # safe with room to spare
  - name: gust_plus_1sigma
    tags: [gust, dispersion]
    config: {gust.speed_mps: 36.0}
    expect: {status: success, margins: {hinge_moment: {min: 2.0}}}
  - name: pitch_plus_10deg
    tags: [pitch, dispersion, contact, cliff]
    description: nose 10 deg up, the air holds the left wing; the fixed delay releases the right one into it
    config: {initial.pitch_deg: 10.0}
    expect:
      status: failure
      failure_contains: "contact"
      events: [{event: lock.left, count: 0}, {event: contact, after: release.right}]
  - name: pitch_plus_10deg_closed_loop
    tags: [pitch, dispersion, closed_loop, cliff, events]
    description: the same, the closed loop waits for the held left wing and both deploy
    sequencer: closed_loop
    config: {initial.pitch_deg: 10.0}
    expect:
      status: success
      events:  # past the 1 s timeout, the left wing seen short of its trigger is waited for
        - {event: release_command.right, after: 2.0}
        - {event: contact, count: 0}
      order: [release.left, release.right, lock.left, lock.right]
  - name: pitch_minus_10deg
    tags: [pitch, dispersion]
    config: {initial.pitch_deg: -10.0}
    expect: {status: success}
  - name: height_6400m
    tags: [height, dispersion]
    config: {initial.height_m: 6400.0}
    expect: {status: success}
  - name: closed_loop
    tags: [closed_loop, events]
    description: the sensor-driven sequencer (right wing after the left encoder reads its trigger)
    sequencer: closed_loop
    expect:
      status: success
      crossings:  # flight_software.closed_loop.trigger_angle_deg
        left_past_trigger: {signal: encoder.left, above: 150}
      events:
        - {event: release_command.right, after: left_past_trigger}
        - {event: release_command.right, before: 1.0}  # before the fixed schedule's T_SR
        - {event: release_command.left, count: 1}  # never a second release of a wing
        - {event: release_command.right, count: 1}
        - {event: contact, count: 0, between: [release.right, finished]}
  - name: closed_loop_encoder_dropout
    tags: [closed_loop, fault, sensor, events]
    description: the left encoder drops out; the closed loop releases on the left latch switch
    sequencer: closed_loop
    config: {faults.sensor: {kind: dropout, channel: encoder_left, t_start_s: 0.0, t_end_s: 10.0}}
    expect:
      status: success
      events:  # the switch closes over the last 2 deg, just before the lock; then the margin
        - {event: release_command.right, after: lock.left - 0.1, before: lock.left + 0.05}
  - name: closed_loop_encoder_lost_after_command
    tags: [closed_loop, fault, sensor, events]
    description: the left encoder drops out 5 ms after the left release command; the latch switch still triggers
    sequencer: closed_loop
    config:
      faults.sensor: {kind: dropout, channel: encoder_left, trigger: release_command.left,
                      delay_s: 0.005, duration_s: 0.5}
    expect:
      status: success
      events:
        - {event: release_command.right, after: lock.left - 0.1, before: lock.left + 0.05}
  - name: closed_loop_encoder_intermittent
    tags: [closed_loop, fault, sensor, events]
    description: a third of the left encoder's samples lost at random (seeded); the right wing still follows
    sequencer: closed_loop
    seed: 4
    config:
      faults.sensor: {kind: intermittent, channel: encoder_left, trigger: time, t_start_s: 0.0,
                      t_end_s: 10.0, probability: 0.3}
    expect:
      status: success
      events:
        - {event: release_command.right, before: 0.5}
        - {event: release_command.right, count: 1}
  - name: actuator_latency
    tags: [actuator]
    description: 20 ms release latency with up to 10 ms jitter on each command
    config: {actuators.latency_s: 0.02, actuators.jitter_s: 0.01}
    expect:
      status: success
      events: [{event: release.left, within: [0.02, 0.03]}]
  - name: fault_right_late
    tags: [fault, release, events]
    description: the right release fires 0.8 s late (T_SR 1.0 s becomes 1.8 s); the wing locks just in time
    config: {faults.release_right: {kind: late, late_s: 0.8}}
    expect:
      status: success
      events:  # commanded on time, released late, locked before the run's end at 3.8 s
        - {event: release_command.right, within: [1.0, 1.001]}
        - {event: release.right, within: [release_command.right + 0.8, release_command.right + 0.801]}
        - {event: lock.right, before: finished}
  - name: fault_left_weak_spring
    tags: [fault, spring]
    description: the left hinge spring at 30 % of T_deploy; the gust still brings the wing out
    config: {faults.release_left: {kind: weak_spring, spring_fraction: 0.3}}
    expect: {status: success, events: [{event: lock.left, after: 0.9}]}
  - name: gust_sweep
    tags: [gust, sweep, events]
    description: the gust's speed against the sequencer, one case each; no contact, one command per wing
    seed: {per_case: 11}  # each case its own sensor noise, kept when cases are added
    matrix:
      gust.speed_mps: [24.0, 36.0]
      sequencer: [fixed, closed_loop]
    expect:
      status: success
      events:
        - {event: contact, count: 0}
        - {event: release_command.right, count: 1}
