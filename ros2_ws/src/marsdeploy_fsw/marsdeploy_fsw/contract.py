"""What a flight software in its own process sees of the graph: names, types and QoS.

Plain data, no rclpy. This is the external side of the simulator's contract
(``sim_core.interface.contract``, its ``EXTERNAL_*`` entries and ``QOS_SPEC``), written out so
that this package needs nothing of marsdeploy; a test pins every value here to that module.
"""

from __future__ import annotations

NODE_NAME = "release_sequencer"  # the node the simulator waits for (contract.EXTERNAL_NODE)
WINGS = ("right", "left")  # contract.WINGS; each wing's release topic below

SCENARIO = "/deployment/scenario"  # std_msgs/String JSON, LATCHED: one per scenario of a suite
CLOCK = "/clock"  # rosgraph_msgs/Clock, STREAM: sim time; a scenario starts at t = 0
NODE_CONFIG = "/deployment/node_config"  # std_msgs/String JSON, EVENT_LOG: the ready answer
RELEASE = {w: f"/deployment/release/{w}" for w in WINGS}  # std_msgs/Header, LATCHED
FSW_HEARTBEAT = "/deployment/fsw_heartbeat"  # std_msgs/Header, STREAM: the lockstep grant
SCENARIO_MARK = "@"  # frame_id of a release or a grant: its content, "@", the scenario's index

# The sensors (docs/fsil.md, "Sensors"): short name -> (topic, message type "pkg/msg/Type").
# Every one is published at every sample from t = 0 under --sequencer-cmd, stamped with the
# sample's sim time, in base_link (FLU) axes; encoders: ("right_hinge", "left_hinge"), position in
# rad (0 folded, pi deployed), NaN when invalid.
SENSORS = {
    "imu": ("/aircraft/imu", "sensor_msgs/msg/Imu"),
    "encoders": ("/aircraft/encoders", "sensor_msgs/msg/JointState"),
    "pressure_static": ("/aircraft/pressure/static", "sensor_msgs/msg/FluidPressure"),
    "pressure_dynamic": ("/aircraft/pressure/dynamic", "sensor_msgs/msg/FluidPressure"),
}
# Not offered: the latch switches (/aircraft/latch/<wing>, std_msgs/Bool) carry no stamp, so no
# sample time can be paired with a /clock (DDS keeps no order across topics); read the encoders.
UNPAIRED_SENSORS = ("/aircraft/latch/right", "/aircraft/latch/left")

# QoS (contract.QOS_SPEC): topic -> profile name; profile -> its settings
QOS = {
    "STREAM": {"history": "keep_all", "depth": 0, "reliability": "reliable",
               "durability": "transient_local"},
    "LATCHED": {"history": "keep_last", "depth": 1, "reliability": "reliable",
                "durability": "transient_local"},
    "EVENT_LOG": {"history": "keep_last", "depth": 100, "reliability": "reliable",
                  "durability": "transient_local"},
}  # fmt: skip
TOPIC_QOS = {
    SCENARIO: "LATCHED",
    CLOCK: "STREAM",
    NODE_CONFIG: "EVENT_LOG",
    FSW_HEARTBEAT: "STREAM",
    **{topic: "LATCHED" for topic in RELEASE.values()},
    **{topic: "STREAM" for topic, _ in SENSORS.values()},
}

# The lockstep grant: the simulator publishes no /clock beyond the latest grant's stamp until a
# newer one comes, and goes on past a /clock only once the grant is later than it.
JUST_AFTER_S = 1e-6  # s: "act again at the next clock" (far below the 5 ms sample period)
FAR_S = 1e9  # s: "nothing more to do" (both wings released)
