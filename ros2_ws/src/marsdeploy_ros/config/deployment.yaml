# Parameters of the deployment graph (ros2 launch marsdeploy_ros deployment_launch.py, or
# mars-deploy graph). Each node declares and validates these; docs/graph.md (Parameters) lists
# all of them.
# The deployment itself (F, T_SR, T_SL, dispersions, limits) is sim_core configuration: every
# node reads it from the same config_file / overrides (mars-deploy graph passes one resolved
# file), so it is not repeated here.
simulator:
  ros__parameters:
    config_file: ""            # sim_core YAML ("" = shipped defaults)
    rate_hz: 200.0             # publish rate, Hz of sim time
    real_time_factor: 1.0      # 1 = real time, 0 = as fast as possible
    wait_for: ["release_sequencer", "monitor", "recorder"]
    startup_timeout: 30.0      # s to wait for the subscribers of wait_for
    scenario_timeout: 120.0    # s of wall time the run may take, start-up included
release_sequencer:
  ros__parameters:
    heartbeat: true            # lockstep grants on /deployment/fsw_heartbeat
monitor:
  ros__parameters:
    stall_timeout: 2.0         # s of wall time
    diagnostics_every: 20      # samples (10 Hz of sim time at 200 Hz)
    warn_fraction: 0.1
recorder:
  ros__parameters:
    output: "deployment.mcap"
    discover: true
    chunk_size: 65536
