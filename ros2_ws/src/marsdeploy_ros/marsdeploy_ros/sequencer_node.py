"""release_sequencer: the flight software under test, a ``sim_core.sequencers.Sequencer`` run in
the graph. The class comes from ``flight_software.sequencer`` of the node's configuration
(``fixed``: the left wing at T_SL, the right at T_SR; ``closed_loop``; or ``module:Class``), the
same object the offline loop drives. On each /clock it gets a ``SensorFrame`` built from the
sensor topics of that sample time (only when it needs sensors: it then subscribes to them) and
publishes each of its release commands as one std_msgs/Header on /deployment/release/<wing>,
stamped with the commanded time. In lockstep its heartbeat grants the simulator up to the
sequencer's ``next_action``.

The release faults (late, stuck, both at once) and the latency are the actuator's
(``sim_core.actuators`` in the simulator node), set in the configuration's ``faults`` and
``actuators`` sections, not here.

With ``suite`` it stays alive for a suite of scenarios: each /deployment/scenario message resets
it (its configuration from the scenario's file) and it announces itself ready on
/deployment/node_config with the scenario id.
"""

from __future__ import annotations

import json

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from sim_core.interface import contract as C
from sim_core.interface.messages import frame_from_messages
from sim_core.interface.sensors import time_frame
from sim_core.sequencers import load_sequencer

from . import qos as Q
from .common import (
    SENSOR_TYPES,
    announce_config,
    declare,
    declare_config,
    reload_config,
    run_node,
    seconds,
    stamp,
    to_dict,
)

STAMPED = (C.IMU, C.ENCODERS, C.PRESSURE_STATIC, C.PRESSURE_DYNAMIC)  # published every sample


class ReleaseSequencer(Node):
    def __init__(self) -> None:
        super().__init__("release_sequencer")
        self.cfg = declare_config(self)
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
        self.latest: dict[str, object] = {}
        self.sensor_subs: list = []
        self.reset(self.cfg)
        # the sensor subscriptions (made by reset) come before the clock's: the executor then
        # hands this /clock's samples to on_sensor before on_clock sees the clock
        self.create_subscription(Clock, C.CLOCK, self.on_clock, Q.STREAM)
        if self.suite:
            self.pub_config = self.create_publisher(String, C.NODE_CONFIG, Q.EVENT_LOG)
            self.create_subscription(String, C.SCENARIO, self.on_scenario, Q.LATCHED)
        else:
            self.pub_config = announce_config(self, self.cfg)

    # ---- the flight-software logic -------------------------------------------------------------
    def reset(self, cfg) -> None:
        """A new run: the configured Sequencer, reset; nothing sent yet."""
        self.cfg = cfg
        self.seq = load_sequencer(cfg.flight_software.sequencer)
        self.seq.reset(cfg)
        if self.seq.needs_sensors and not self.sensor_subs:
            self.sensor_subs = [
                self.create_subscription(ty, t, lambda m, t=t: self.on_sensor(t, m), Q.STREAM)
                for t, ty in SENSOR_TYPES.items()
            ]
        self.latest.clear()
        self.clock_t: float | None = None  # a /clock waiting for its sensor samples
        self.sent: set[str] = set()
        self.last_beat: tuple[float, str] | None = None
        self.started = not self.suite  # in a suite: from the scenario's first /clock (t = 0)

    def _stamped_at(self, topic: str, t: float) -> dict | None:
        d = self.latest.get(topic)
        if d is None:
            return None
        st = d["header"]["stamp"]
        return d if abs(st["sec"] + st["nanosec"] * 1e-9 - t) < 1e-9 else None

    def frame(self, t: float):
        """The SensorFrame of sample time ``t``, or None while a stamped sample of ``t`` has not
        arrived (the simulator publishes every one before the /clock of ``t``; a latch switch's
        message, unstamped, comes first, and none at all is an invalid channel)."""
        if not self.seq.needs_sensors:
            return time_frame(t)
        stamped = {topic: self._stamped_at(topic, t) for topic in STAMPED}
        if any(v is None for v in stamped.values()):
            return None
        return frame_from_messages(
            t,
            imu_msg=stamped[C.IMU],
            encoders_msg=stamped[C.ENCODERS],
            latch_msgs={w: self.latest.pop(C.LATCH[w], None) for w in C.WINGS},
            static_msg=stamped[C.PRESSURE_STATIC],
            dynamic_msg=stamped[C.PRESSURE_DYNAMIC],
        )

    # ---- callbacks -----------------------------------------------------------------------------
    def on_sensor(self, topic: str, msg) -> None:
        self.latest[topic] = to_dict(msg)
        if self.clock_t is not None and topic in STAMPED:
            self.act(self.clock_t)

    def on_scenario(self, msg: String) -> None:
        sc = json.loads(msg.data)
        try:
            cfg = reload_config(self, sc["config_file"])
            self.reset(cfg)
        except Exception as exc:  # reported; the monitor then sees no confirmation
            self.get_logger().error(f"scenario {sc.get('id')}: {exc}")
            return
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
        self.clock_t = t
        self.act(t)

    def act(self, t: float) -> None:
        """Step the sequencer on the /clock of ``t`` once its sensor frame is complete; publish
        its commands, then the heartbeat that lets the simulator go on."""
        frame = self.frame(t)
        if frame is None:
            return
        self.clock_t = None
        for cmd in self.seq.step(frame):
            if cmd.wing in self.sent:
                continue
            self.pubs[cmd.wing].publish(Header(stamp=stamp(cmd.t), frame_id=cmd.wing))
            self.sent.add(cmd.wing)
            self.get_logger().info(
                f"commanded the {cmd.wing} wing at t = {t:.3f} s for {cmd.t:.3f} s"
            )
        if self.heartbeat:  # grant: the sequencer may act next at next_action
            beat = (self.seq.next_action(t), ",".join(sorted(self.sent)))
            if beat != self.last_beat:  # a grant only changes when a release is due
                self.pub_hb.publish(Header(stamp=stamp(min(beat[0], 1e9)), frame_id=beat[1]))
                self.last_beat = beat


def main() -> None:
    raise SystemExit(run_node(ReleaseSequencer))


if __name__ == "__main__":
    main()
