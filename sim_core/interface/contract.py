"""The graph's interface in one place: topics, message types and QoS.

Plain data, no rclpy: the nodes, the offline MCAP writer and the readers all import it.
A replacement flight-software node must only honour this contract (docs/graph.md, "Replacing
the release sequencer"): subscribe to ``/clock`` and publish one ``std_msgs/msg/Header`` on
``/deployment/release/left`` and ``/deployment/release/right`` (reliable, transient local); and,
for the simulator's lockstep mode, a ``std_msgs/msg/Header`` on ``/deployment/fsw_heartbeat``
after each ``/clock`` it has processed: stamp = the earliest sim time at which it may act next
(just after the clock it processed if it cannot tell; far in the future when it is done), frame_id
= the wings commanded so far, comma-separated. The simulator never publishes a /clock beyond the
latest such stamp before a newer heartbeat, so the run is deterministic and only waits where the
flight software may act.
"""

from __future__ import annotations

from .names import BODY_NAMES, WING_NAMES

FRAME_INERTIAL = "deploy_inertial"  # X0 down, Y0 east, Z0 south (the paper's Euler reference)
BODY_FRAMES = BODY_NAMES  # body frames: origin at the CG, X forward, Y right, Z down
WINGS = WING_NAMES

CLOCK = "/clock"
# truth: the simulator's exact state and loads, for the monitor and the recording (never for the
# flight software, which sees only the sensor topics below)
ODOM = {b: f"/truth/{b}/odom" for b in BODY_FRAMES}
HINGES = "/truth/hinges"
LOADS = "/truth/loads"
# sensors (sim_core.sensors, one interface.sensors.SensorFrame per sample at sensors.rate_hz), the
# only inputs of the flight software. Frames (REP 103 / REP 105): the IMU and the air data are in
# FRAME_BASE_LINK, the aircraft's body frame by REP 105's name with REP 103's axes (origin at A's
# CG, X forward, Y left, Z up, FLU); the model's own body frame A is FRD (X forward, Y right, Z
# down), so a vector v_A reads (v_x, -v_y, -v_z) in base_link (FRD_TO_FLU). The SensorFrame a
# Sequencer sees stays in A's axes: messages.imu and messages.frame_from_messages convert once.
# Stamps: the sample's sim time (the /clock time base).
FRAME_BASE_LINK = "base_link"
FRD_TO_FLU = (1.0, -1.0, -1.0)  # the axis signs from body A (FRD) to base_link (FLU)
# The frame tree of a recording (transforms: tf2_msgs/TFMessage on TF and TF_STATIC):
#   FRAME_WORLD -> FRAME_INERTIAL -> A -> FRAME_BASE_LINK
#                                 -> B
#                                 -> C
# FRAME_WORLD: a world-fixed frame with Z up (REP 105's "map"; REP 103's ENU axes: X east,
# Y north, Z up), the same origin as FRAME_INERTIAL (on the ground below the drop point), so a
# display with Z up shows the aircraft falling down the screen and "map" is RViz's default fixed
# frame. The inertial frame is fixed in it; each body frame is in the inertial frame at every
# sample (the pose its odometry carries: one parent per body, no composition); base_link is fixed
# in A. Quaternions (w, x, y, z), child axes to parent axes:
FRAME_WORLD = "map"
INERTIAL_IN_WORLD = (0.5, 0.5, 0.5, -0.5)  # X0 down = -Z, Y0 east = X, Z0 south = -Y of map
BASE_LINK_IN_A = (0.0, 1.0, 0.0, 0.0)  # half a turn about X: FLU from FRD (FRD_TO_FLU)
IMU = "/aircraft/imu"  # sensor_msgs/Imu, frame base_link (FLU): linear_acceleration = specific force (m/s^2,
# gravity not included), angular_velocity (rad/s); orientation not measured (its covariance[0]
# = -1, the message's convention); a channel without data: NaN and its covariance[0] = -1
ENCODERS = "/aircraft/encoders"  # sensor_msgs/JointState: HINGE_NAMES, position only (rad); NaN
# when invalid
LATCH = {w: f"/aircraft/latch/{w}" for w in WINGS}  # std_msgs/Bool: closed; nothing when invalid
PRESSURE_STATIC = "/aircraft/pressure/static"  # sensor_msgs/FluidPressure (Pa), base_link
PRESSURE_DYNAMIC = "/aircraft/pressure/dynamic"  # sensor_msgs/FluidPressure: the pitot's q (Pa)
SENSOR_TOPICS = (IMU, ENCODERS, *LATCH.values(), PRESSURE_STATIC, PRESSURE_DYNAMIC)
RELEASE = {w: f"/deployment/release/{w}" for w in WINGS}
RELEASE_APPLIED = {w: f"/deployment/release_applied/{w}" for w in WINGS}
FSW_HEARTBEAT = "/deployment/fsw_heartbeat"  # lockstep: stamp = the sim time of the sender's
# next possible action (the simulator publishes no /clock beyond it before a newer heartbeat);
# frame_id = comma-separated wings commanded so far
# In a suite, a heartbeat and a release command also name the scenario they answer: frame_id +
# SCENARIO_MARK + the scenario's "index" (from SCENARIO), e.g. "left,right@3" or "right@3". The
# simulator drops one of another scenario: the flight software may still be working off the
# previous scenario's clocks when the next one starts, and its late answers must not reach it.
SCENARIO_MARK = "@"
EVENTS = "/deployment/events"
NODE_CONFIG = "/deployment/node_config"  # each node, once at start: JSON {"node", "config_hash",
# "F", "T_SL", "T_SR"} of the configuration it loaded (the monitor checks that they agree)
VERDICT = "/deployment/verdict"
# the aircraft's shape: visualization_msgs/MarkerArray, one CUBE per plate in its body's frame and
# the hinge lines in A's (sim_core.geometry, interface.messages.geometry_markers); published once
# per run, latched (a display that joins later still gets it)
GEOMETRY = "/aircraft/geometry"
# transforms (tf2_msgs/TFMessage): TF per sample (each body in FRAME_INERTIAL), TF_STATIC once
# (FRAME_INERTIAL in FRAME_WORLD, FRAME_BASE_LINK in A). In a recording only (no node publishes
# them live; tf2_msgs is not among the PyPI message packages, and `make` builds it only for
# `mcap replay`: marsdeploy_tools.msgbuild): the offline writer writes them from the samples and
# the graph's recorder derives them from the odometry it records (DERIVED_TOPIC_SPECS).
TF = "/tf"
TF_STATIC = "/tf_static"
DIAGNOSTICS = "/diagnostics"

# the named scalar channels of LOADS (sensor_msgs/JointState: name[i] -> position[i])
LOAD_NAMES = (
    "load_factor",  # -, the evaluated definition (evaluation.load_factor of the configuration)
    "M_hinge_B",  # N m, right hinge, positive into the stop
    "M_hinge_C",  # N m, left hinge, negative into the stop
    "hinge_moment",  # N m, max(M_hinge_B, -M_hinge_C), the evaluated value
    "M_bending",  # N m, Eq. (15)
    "F_ZAw",  # N, upward aerodynamic force on the centre wing
    "load_factor_aero",  # -, total aerodynamic force along -Z_A / total weight (aero_normal)
    "load_factor_lift",  # -, total aerodynamic force normal to A's airflow / total weight
    "load_factor_accel",  # -, accelerometer at A's CG along -Z_A / g
    "h",  # m, height
    "airspeed",  # m/s
    "alpha_A",  # deg
    "beta_A",  # deg
    # peak hold: the refined extremes over the integrator's steps since the previous sample, the
    # steps ending at it included (evaluation.hold_rows, interval_extremes; NaN: none)
    "load_factor_min",
    "load_factor_max",
    "hinge_moment_min",
    "hinge_moment_max",  # N m
    "M_bending_min",
    "M_bending_max",  # N m
)
HINGE_NAMES = ("right_hinge", "left_hinge")  # JointState: position rad, velocity rad/s, effort N m

# QoS ---------------------------------------------------------------------------------------------
# Plain data (so offline tools need no rclpy); marsdeploy_ros.qos builds the rclpy QoSProfiles
# STREAM, LATCHED and EVENT_LOG from it.
QOS_SPEC = {
    # states, loads, clock: nothing may be lost. Transient local although a stream: discovery is
    # asymmetric, and a reader that has not yet matched a writer which already sees it would
    # otherwise miss the first samples; a keep-all writer replays them to a late-matched reader.
    "STREAM": {"history": "keep_all", "depth": 0, "reliability": "reliable",
               "durability": "transient_local"},
    # commands, applied releases, verdict: late joiners still get the last one
    "LATCHED": {"history": "keep_last", "depth": 1, "reliability": "reliable",
                "durability": "transient_local"},
    "EVENT_LOG": {"history": "keep_last", "depth": 100, "reliability": "reliable",
                  "durability": "transient_local"},
}  # fmt: skip

TOPIC_SPECS = (
    [(CLOCK, "rosgraph_msgs/msg/Clock", "STREAM")]
    + [(ODOM[b], "nav_msgs/msg/Odometry", "STREAM") for b in BODY_FRAMES]
    + [(HINGES, "sensor_msgs/msg/JointState", "STREAM"),
       (LOADS, "sensor_msgs/msg/JointState", "STREAM")]
    + [(RELEASE[w], "std_msgs/msg/Header", "LATCHED") for w in WINGS]
    + [(RELEASE_APPLIED[w], "std_msgs/msg/Header", "LATCHED") for w in WINGS]
    + [(FSW_HEARTBEAT, "std_msgs/msg/Header", "STREAM")]
    + [(EVENTS, "std_msgs/msg/String", "EVENT_LOG"), (VERDICT, "std_msgs/msg/String", "LATCHED")]
    + [(NODE_CONFIG, "std_msgs/msg/String", "EVENT_LOG")]
    + [(GEOMETRY, "visualization_msgs/msg/MarkerArray", "LATCHED")]
    + [(DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", "STREAM")]
    + [(IMU, "sensor_msgs/msg/Imu", "STREAM"), (ENCODERS, "sensor_msgs/msg/JointState", "STREAM")]
    + [(LATCH[w], "std_msgs/msg/Bool", "STREAM") for w in WINGS]
    + [(PRESSURE_STATIC, "sensor_msgs/msg/FluidPressure", "STREAM"),
       (PRESSURE_DYNAMIC, "sensor_msgs/msg/FluidPressure", "STREAM")]
)  # fmt: skip


# which topics each node of the shipped graph subscribes to (the simulator waits for them)
SUBSCRIBES = {
    "release_sequencer": [CLOCK],
    "monitor": [LOADS, EVENTS, NODE_CONFIG, *RELEASE_APPLIED.values()],
    "recorder": [t for t, _, _ in TOPIC_SPECS],
}


# topics a recording carries that no node of the graph publishes: the recorder writes them (TF
# from the recorded odometry of each sample, TF_STATIC once when it opens a file), as the offline
# writer does; the QoS is what their rosbag2 channel metadata states
TF_TYPE = "tf2_msgs/msg/TFMessage"
DERIVED_TOPIC_SPECS = ((TF, TF_TYPE, "STREAM"), (TF_STATIC, TF_TYPE, "LATCHED"))
RECORDED_TOPIC_SPECS = (*TOPIC_SPECS, *DERIVED_TOPIC_SPECS)  # everything a recording may hold

TOPIC_TYPES = {name: type_name for name, type_name, _ in RECORDED_TOPIC_SPECS}
TOPIC_QOS = {name: qos for name, _, qos in RECORDED_TOPIC_SPECS}
MONITOR_OUTPUTS = (VERDICT, DIAGNOSTICS)  # what the monitor publishes (a replay leaves them out)


# The suite protocol (mars-deploy fsil) -----------------------------------------------------------
# A suite starts the graph once; the simulator then conducts it: for each scenario it publishes
# SCENARIO (JSON {"id", "index", "config_file", "config_hash", "T_SL", "T_SR", "record",
# "verdict_file"}), every node reloads its configuration from config_file, resets its state and
# re-announces on NODE_CONFIG with "scenario": id (that is its "ready"); the simulator starts
# t = 0 when the nodes it waits for are ready, the monitor's verdict carries "scenario": id, and
# the recorder, which writes one MCAP per scenario, reports on RECORDER_STATUS (JSON {"scenario",
# "state": "open" (its ready) | "closed", "path", "counts"}). The simulator sends the next
# scenario only after the verdict (and the closed recording) of the previous one. These topics are
# not part of a recording.
SCENARIO = "/deployment/scenario"
RECORDER_STATUS = "/deployment/recorder_status"
# a node's report of an error that ends the scenario (JSON: names.run_error plus "node",
# "scenario", "run"): the shipped release sequencer's exception or impossible command, another
# run's messages seen; the simulator ends the scenario on it
NODE_ERROR = "/deployment/node_error"
SUITE_TOPIC_SPECS = (
    (SCENARIO, "std_msgs/msg/String", "LATCHED"),
    (RECORDER_STATUS, "std_msgs/msg/String", "EVENT_LOG"),
    (NODE_ERROR, "std_msgs/msg/String", "EVENT_LOG"),
)

# Runs are told apart: every JSON message of the graph (NODE_CONFIG, SCENARIO, EVENTS, VERDICT,
# RECORDER_STATUS, NODE_ERROR) carries RUN_KEY, the run's id, and every subscriber ignores (and
# reports) one of another run; the typed streams cannot carry it, so a subscriber checks that
# each stream it reads has the one publisher it expects (a second one is another run on the same
# domain: names.INTERFERENCE) and that its stamps only move forward within a scenario.
RUN_KEY = "run"

# What a flight software in its own process (``mars-deploy fsil --sequencer-cmd``) must do: its
# node is named EXTERNAL_NODE; it subscribes to EXTERNAL_SUBSCRIBES (all of them, created before it
# answers the first scenario), may subscribe to any of the sensor topics (every one is published
# at every sample from t = 0 under --sequencer-cmd, whoever subscribes), and publishes
# EXTERNAL_PUBLISHES: on NODE_CONFIG its ready for each scenario ({"node", "scenario", "run",
# "config_hash"} of that scenario), on RELEASE one Header per wing it releases (stamp = the sim
# time it commands), on FSW_HEARTBEAT its lockstep grant after each /clock. It answers each /clock
# within the scenario's timeout, or the scenario ends as an error (names.NO_ANSWER).
EXTERNAL_NODE = "release_sequencer"
EXTERNAL_SUBSCRIBES = (SCENARIO, CLOCK)
EXTERNAL_MAY_SUBSCRIBE = SENSOR_TOPICS
EXTERNAL_PUBLISHES = (NODE_CONFIG, *RELEASE.values(), FSW_HEARTBEAT)
