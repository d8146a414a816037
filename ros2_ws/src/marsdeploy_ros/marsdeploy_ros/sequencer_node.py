"""release_sequencer: the flight software under test. On sim time it releases the left wing at
T_SL and the right wing at T_SR of its configuration (one std_msgs/Header on
/deployment/release/<wing> each); the configuration comes in the same parameters as every node's
(config_file, overrides, shorthands such as T_SR).

``fault`` injects the failures a monitor must catch: ``both_at_once`` releases both wings at
T_SL, ``never_right`` never releases the right wing.
"""

from __future__ import annotations

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from sim_core.interface import contract as C

from . import qos as Q
from .common import (
    ParameterError,
    announce_config,
    declare,
    declare_config,
    run_node,
    seconds,
    stamp,
)

FAULTS = ("none", "both_at_once", "never_right")


class ReleaseSequencer(Node):
    def __init__(self) -> None:
        super().__init__("release_sequencer")
        self.cfg = declare_config(self)  # T_SL, T_SR: deployment.T_SL / T_SR of the config
        self.T_SL, self.T_SR = self.cfg.deployment.T_SL, self.cfg.deployment.T_SR
        self.fault = declare(self, "fault", "none", f"fault injection: one of {', '.join(FAULTS)}")
        if self.fault not in FAULTS:
            raise ParameterError(f"parameter 'fault' must be one of {FAULTS}, got '{self.fault}'")
        self.schedule = {"left": self.T_SL, "right": self.T_SR}
        if self.fault == "both_at_once":
            self.schedule["right"] = self.T_SL
        elif self.fault == "never_right":
            self.schedule.pop("right")
        self.heartbeat = declare(
            self,
            "heartbeat",
            True,
            "publish /deployment/fsw_heartbeat after each /clock (lockstep)",
        )
        self.pubs = {w: self.create_publisher(Header, C.RELEASE[w], Q.LATCHED) for w in C.WINGS}
        self.pub_hb = self.create_publisher(Header, C.FSW_HEARTBEAT, Q.STREAM)
        self.sent: set[str] = set()
        self.last_beat: tuple[float, str] | None = None
        self.create_subscription(Clock, C.CLOCK, self.on_clock, Q.STREAM)
        self.pub_config = announce_config(self, self.cfg)

    def on_clock(self, msg: Clock) -> None:
        t = seconds(msg.clock)
        for wing, t_cmd in self.schedule.items():
            if wing not in self.sent and t >= t_cmd - 1e-9:
                self.pubs[wing].publish(Header(stamp=msg.clock, frame_id=wing))
                self.sent.add(wing)
                self.get_logger().info(f"released the {wing} wing at t = {t:.3f} s")
        if self.heartbeat:  # grant: nothing to do before the next scheduled release
            nxt = min((tc for w, tc in self.schedule.items() if w not in self.sent), default=1e9)
            beat = (nxt, ",".join(sorted(self.sent)))
            if beat != self.last_beat:  # a grant only changes when a release is due
                self.pub_hb.publish(Header(stamp=stamp(nxt), frame_id=beat[1]))
                self.last_beat = beat


def main() -> None:
    raise SystemExit(run_node(ReleaseSequencer))


if __name__ == "__main__":
    main()
