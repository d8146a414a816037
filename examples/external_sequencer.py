"""A flight-software release sequencer in its own process, speaking only the graph's topics.

It imports nothing of marsdeploy: what it needs is the contract (docs/fsil.md, "An external
sequencer"), spelled out here as topic names and QoS, so the same logic could be written in C++
or any language with a DDS binding. Run a suite with it in place of the shipped sequencer:

    mars-deploy fsil examples/fsil_suite.yaml --sequencer-cmd "python examples/external_sequencer.py"

Per scenario it reads /deployment/scenario (JSON: id, run, T_SL, T_SR, config_hash), answers
"ready" on /deployment/node_config (with the scenario's id and run), then on each /clock releases
a wing when its time has come (std_msgs/Header on /deployment/release/<wing>) and grants the
simulator's lockstep on /deployment/fsw_heartbeat (stamp = the next sim time it may act,
frame_id = wings commanded). Each release and heartbeat names the scenario it answers: "@" and
the scenario's index after its frame_id. Every subscription is made before the first scenario is
answered.

DDS stays on loopback: `mars-deploy fsil` starts it with the project's loopback Fast DDS profile
in FASTRTPS_DEFAULT_PROFILES_FILE; started by hand without one, it uses the repository's copy
(sim_core/interface/fastdds_loopback.xml), and refuses to start if it cannot find it.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

# The contract (sim_core/interface/contract.py): names and QoS
STREAM = QoSProfile(  # /clock, /deployment/fsw_heartbeat
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
LATCHED = QoSProfile(  # /deployment/release/<wing>, /deployment/scenario
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
EVENT_LOG = QoSProfile(  # /deployment/node_config
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
WINGS = ("right", "left")
FAR = 1e9  # a grant "far in the future": nothing more to do


def stamp_of(t: float):
    from builtin_interfaces.msg import Time

    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(int(round((t - sec) * 1e9)), 999_999_999))


class ExternalSequencer(Node):
    def __init__(self) -> None:
        super().__init__("release_sequencer")  # the name the simulator waits for
        self.release = {
            w: self.create_publisher(Header, f"/deployment/release/{w}", LATCHED) for w in WINGS
        }
        self.heartbeat = self.create_publisher(Header, "/deployment/fsw_heartbeat", STREAM)
        self.ready = self.create_publisher(String, "/deployment/node_config", EVENT_LOG)
        self.create_subscription(String, "/deployment/scenario", self.on_scenario, LATCHED)
        self.create_subscription(Clock, "/clock", self.on_clock, STREAM)
        self.schedule: dict[str, float] = {}
        self.sent: set[str] = set()
        self.running = False
        self.last_grant = None
        self.mark = ""

    def on_scenario(self, msg: String) -> None:
        sc = json.loads(msg.data)
        self.schedule = {"left": sc["T_SL"], "right": sc["T_SR"]}
        self.mark = f"@{sc['index']}"  # every answer names the scenario it belongs to
        self.sent, self.running, self.last_grant = set(), False, None
        # "ready", with the configuration hash it was given (it runs that scenario's schedule)
        ready = {"node": self.get_name(), "scenario": sc["id"], "config_hash": sc["config_hash"]}
        ready.update(F=None, T_SL=sc["T_SL"], T_SR=sc["T_SR"])
        ready["run"] = sc.get(
            "run", ""
        )  # the run it answers (runs sharing a domain are told apart)
        self.ready.publish(String(data=json.dumps(ready)))

    def on_clock(self, msg: Clock) -> None:
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        if not self.running:  # a scenario starts at t = 0; older clocks are the previous one's
            if t > 1e-12 or not self.schedule:
                return
            self.running = True
        for wing, t_cmd in self.schedule.items():
            if wing not in self.sent and t >= t_cmd - 1e-9:
                self.release[wing].publish(Header(stamp=msg.clock, frame_id=wing + self.mark))
                self.sent.add(wing)
        nxt = min((tc for w, tc in self.schedule.items() if w not in self.sent), default=FAR)
        grant = (nxt, ",".join(sorted(self.sent)))
        if grant != self.last_grant:  # the simulator runs freely up to the grant
            self.heartbeat.publish(Header(stamp=stamp_of(nxt), frame_id=grant[1] + self.mark))
            self.last_grant = grant


LOOPBACK_PROFILE = Path(__file__).resolve().parents[1] / "sim_core/interface/fastdds_loopback.xml"


def use_loopback() -> None:
    """Keep DDS on 127.0.0.1: a profile named in the environment, else the repository's."""
    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or os.environ.get(
        "FASTDDS_DEFAULT_PROFILES_FILE"
    ):
        return
    if not LOOPBACK_PROFILE.is_file():
        sys.exit(
            "external_sequencer: no Fast DDS profile: set FASTRTPS_DEFAULT_PROFILES_FILE "
            f"(the loopback one is {LOOPBACK_PROFILE.name} in sim_core/interface)"
        )
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LOOPBACK_PROFILE)
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")


def main() -> None:
    use_loopback()
    rclpy.init()
    node = ExternalSequencer()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
