"""release_sequencer: the flight software under test. On sim time it releases the left wing at
T_SL and the right wing at T_SR of its configuration (one std_msgs/Header on
/deployment/release/<wing> each); the configuration comes in the same parameters as every node's
(config_file, overrides, shorthands such as T_SR).

``fault`` injects the failures a monitor must catch: ``both_at_once`` releases both wings at
T_SL, ``never_right`` never releases the right wing.

With ``suite`` it stays alive for a suite of scenarios: each /deployment/scenario message resets
it (its configuration from the scenario's file, the scenario's fault) and it announces itself
ready on /deployment/node_config with the scenario id.
"""

from __future__ import annotations

import json

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from sim_core.interface import contract as C

from . import qos as Q
from .common import (
    ParameterError,
    announce_config,
    declare,
    declare_config,
    reload_config,
    run_node,
    seconds,
    stamp,
)

FAULTS = ("none", "both_at_once", "never_right")


class ReleaseSequencer(Node):
    def __init__(self) -> None:
        super().__init__("release_sequencer")
        self.cfg = declare_config(self)  # T_SL, T_SR: deployment.T_SL / T_SR of the config
        self.fault = declare(self, "fault", "none", f"fault injection: one of {', '.join(FAULTS)}")
        if self.fault not in FAULTS:
            raise ParameterError(f"parameter 'fault' must be one of {FAULTS}, got '{self.fault}'")
        self.heartbeat = declare(
            self,
            "heartbeat",
            True,
            "publish /deployment/fsw_heartbeat after each /clock (lockstep)",
        )
        self.suite = declare(self, "suite", False, "wait for /deployment/scenario resets")
        self.pubs = {w: self.create_publisher(Header, C.RELEASE[w], Q.LATCHED) for w in C.WINGS}
        self.pub_hb = self.create_publisher(Header, C.FSW_HEARTBEAT, Q.STREAM)
        self.scenario: str | None = None
        self.reset(self.cfg, self.fault)
        self.create_subscription(Clock, C.CLOCK, self.on_clock, Q.STREAM)
        if self.suite:
            self.pub_config = self.create_publisher(String, C.NODE_CONFIG, Q.EVENT_LOG)
            self.create_subscription(String, C.SCENARIO, self.on_scenario, Q.LATCHED)
        else:
            self.pub_config = announce_config(self, self.cfg)

    # ---- the flight-software logic -------------------------------------------------------------
    def reset(self, cfg, fault: str) -> None:
        """A new run: the schedule of this configuration and fault, nothing sent yet."""
        self.cfg, self.fault = cfg, fault
        self.T_SL, self.T_SR = cfg.deployment.T_SL, cfg.deployment.T_SR
        self.schedule = {"left": self.T_SL, "right": self.T_SR}
        if fault == "both_at_once":
            self.schedule["right"] = self.T_SL
        elif fault == "never_right":
            self.schedule.pop("right")
        self.sent: set[str] = set()
        self.last_beat: tuple[float, str] | None = None
        self.started = not self.suite  # in a suite: from the scenario's first /clock (t = 0)

    def commands_for(self, t: float) -> list[str]:
        """The wings to release on the /clock of time ``t`` (today's fixed schedule; the place a
        sim_core Sequencer's step() plugs in)."""
        return [w for w, tc in self.schedule.items() if w not in self.sent and t >= tc - 1e-9]

    def next_action(self) -> float:
        """The earliest sim time this sequencer may act (the lockstep grant)."""
        return min((tc for w, tc in self.schedule.items() if w not in self.sent), default=1e9)

    # ---- callbacks -----------------------------------------------------------------------------
    def on_scenario(self, msg: String) -> None:
        sc = json.loads(msg.data)
        try:
            cfg = reload_config(self, sc["config_file"])
        except Exception as exc:  # reported; the monitor then sees no confirmation
            self.get_logger().error(f"scenario {sc.get('id')}: {exc}")
            return
        fault = sc.get("fault") or self.fault
        if fault not in FAULTS:
            self.get_logger().error(f"scenario {sc.get('id')}: unknown fault '{fault}'")
            return
        self.reset(cfg, fault)
        self.scenario = sc["id"]
        announce_config(self, cfg, self.scenario, self.pub_config)

    def on_clock(self, msg: Clock) -> None:
        t = seconds(msg.clock)
        if not self.started:
            # clocks of the previous scenario still queued are > 0; its t = 0 was processed
            # before the simulator moved on (lockstep), so a t = 0 clock starts this scenario
            if t > 1e-12 or self.scenario is None:
                return
            self.started = True
        for wing in self.commands_for(t):
            self.pubs[wing].publish(Header(stamp=msg.clock, frame_id=wing))
            self.sent.add(wing)
            self.get_logger().info(f"released the {wing} wing at t = {t:.3f} s")
        if self.heartbeat:  # grant: nothing to do before the next scheduled release
            beat = (self.next_action(), ",".join(sorted(self.sent)))
            if beat != self.last_beat:  # a grant only changes when a release is due
                self.pub_hb.publish(Header(stamp=stamp(beat[0]), frame_id=beat[1]))
                self.last_beat = beat


def main() -> None:
    raise SystemExit(run_node(ReleaseSequencer))


if __name__ == "__main__":
    main()
