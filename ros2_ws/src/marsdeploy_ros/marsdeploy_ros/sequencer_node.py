"""release_sequencer: the flight software under test, a ``sim_core.sequencers.Sequencer`` run in
the graph. The class comes from ``flight_software.sequencer`` of the node's configuration
(``fixed``: the left wing at T_SL, the right at T_SR; ``closed_loop``; or ``module:Class``), the
same object the offline loop drives, behind the same guard (``sequencers.GuardedSequencer``). On
each /clock it gets a ``SensorFrame`` built from the sensor topics of that sample time (only
when it needs sensors) and publishes each of its release commands as one std_msgs/Header on
/deployment/release/<wing>, stamped with the commanded time. In lockstep its heartbeat grants
the simulator up to the sequencer's ``next_action``.

A sequencer that raises, or issues a command that cannot be carried out, is reported on
/deployment/node_error (its exception, message and file:line) and then does nothing more: the
simulator ends the scenario as an error. A /clock that goes back within a scenario (another
simulator on this domain) is reported the same way.

The release faults (late, stuck, both at once) and the latency are the actuator's
(``sim_core.actuators`` in the simulator node), set in the configuration's ``faults`` and
``actuators`` sections, not here.

With ``suite_file`` (a suite's job) it stays alive for the suite's scenarios: at start it loads
every sequencer the job's scenarios name and runs it once on a frame of the time alone (imports
and compiled code done before any scenario's clock starts), and subscribes to the sensor topics
if any of them reads sensors; each /deployment/scenario message of its run resets it (its
configuration from the scenario's file) and it announces itself ready on
/deployment/node_config with the scenario id.
"""

from __future__ import annotations

import json

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from sim_core.interface import contract as C
from sim_core.interface import names as N
from sim_core.interface.messages import frame_from_messages, scenario_frame
from sim_core.interface.sensors import time_frame
from sim_core.sequencers import GuardedSequencer, SequencerError, load_guarded

from . import qos as Q
from .common import (
    SENSOR_TYPES,
    announce_config,
    declare,
    declare_config,
    declare_run,
    extra_publishers,
    log_scenario,
    of_this_run,
    reload_config,
    run_node,
    seconds,
    stamp,
    tag,
    to_dict,
)

STAMPED = (C.IMU, C.ENCODERS, C.PRESSURE_STATIC, C.PRESSURE_DYNAMIC)  # published every sample


def warm_up(spec: str, cfg) -> GuardedSequencer:
    """Load the sequencer ``spec`` names, reset it with ``cfg`` and run it once on a frame of
    t = 0 alone (every channel invalid), so its imports and any code compiled on first use are
    done before a scenario's clock starts. An exception of the import or the reset is raised
    (SequencerError); one of that first step is not (a real frame may differ)."""
    seq = load_guarded(spec)
    seq.reset(cfg)
    try:
        seq.step(time_frame(0.0))
        seq.next_action(0.0)
    except SequencerError:
        pass
    return seq


class ReleaseSequencer(Node):
    def __init__(self) -> None:
        super().__init__("release_sequencer")
        self.cfg = declare_config(self)
        declare_run(self)
        self.heartbeat = declare(
            self,
            "heartbeat",
            True,
            "publish /deployment/fsw_heartbeat after each /clock (lockstep)",
        )
        self.suite = declare(self, "suite", False, "wait for /deployment/scenario resets")
        suite_file = declare(
            self, "suite_file", "", "the job's scenarios (JSON): sequencers loaded at start"
        )
        self.pubs = {w: self.create_publisher(Header, C.RELEASE[w], Q.LATCHED) for w in C.WINGS}
        self.pub_hb = self.create_publisher(Header, C.FSW_HEARTBEAT, Q.STREAM)
        self.pub_error = self.create_publisher(String, C.NODE_ERROR, Q.EVENT_LOG)
        self.scenario: str | None = None
        self.scenario_index: int | None = None  # marks this scenario's answers (a suite's)
        self.latest: dict[str, object] = {}
        # every sequencer of the run, loaded once: spec -> the sequencer, or its load error
        self.loaded: dict[str, GuardedSequencer | SequencerError] = {}
        configs = [self.cfg]
        if suite_file:
            with open(suite_file) as fh:
                configs = [
                    reload_config(self, sc["config_file"]) for sc in json.load(fh)["scenarios"]
                ]
        for cfg in configs:
            self.load(cfg)
        # the sensor subscriptions are made now, before the simulator publishes anything: one
        # made later would first receive the whole kept history of every earlier scenario
        reads = any(getattr(s, "needs_sensors", False) for s in self.loaded.values())
        self.sensor_subs = [
            self.create_subscription(ty, t, lambda m, t=t: self.on_sensor(t, m), Q.STREAM)
            for t, ty in SENSOR_TYPES.items()
            if reads
        ]
        self.reset(self.cfg)
        # the sensor subscriptions come before the clock's: the executor then hands this /clock's
        # samples to on_sensor before on_clock sees the clock
        self.create_subscription(Clock, C.CLOCK, self.on_clock, Q.STREAM)
        self.pub_config = self.create_publisher(String, C.NODE_CONFIG, Q.EVENT_LOG)
        self.unannounced: tuple | None = None  # (cfg, scenario) whose ready waits (below)
        self.create_timer(0.02, self.announce_when_matched)
        if self.suite:
            self.create_subscription(String, C.SCENARIO, self.on_scenario, Q.LATCHED)
        elif not self.failed:
            self.announce(self.cfg, None)

    # ---- the flight-software logic -------------------------------------------------------------
    def reset(self, cfg) -> None:
        """A new run: the configured Sequencer (loaded once per run), reset; nothing sent yet."""
        self.cfg = cfg
        self.failed = False
        self.latest.clear()
        self.clock_t: float | None = None  # a /clock waiting for its sensor samples
        self.last_clock = -1.0
        self.last_beat: tuple[float, str] | None = None
        self.started = not self.suite  # in a suite: from the scenario's first /clock (t = 0)
        seq = self.load(cfg)
        try:
            if isinstance(seq, SequencerError):
                raise seq
            self.seq = seq
            self.seq.reset(cfg)
        except SequencerError as exc:
            self.seq = None
            if self.suite and self.scenario is None:
                return  # a suite's start: reported when a scenario that uses it comes
            self.report(exc.to_dict())

    def load(self, cfg) -> GuardedSequencer | SequencerError:
        """The sequencer ``cfg`` names, loaded and warmed up once per run (or why it cannot be)."""
        spec = cfg.flight_software.sequencer
        if spec not in self.loaded:
            try:
                self.loaded[spec] = warm_up(spec, cfg)
            except SequencerError as exc:
                self.loaded[spec] = exc
        return self.loaded[spec]

    def report(self, error: dict) -> None:
        """The run cannot go on: say why on /deployment/node_error; act no more."""
        self.failed = True
        d = {**error, "node": self.get_name(), "scenario": self.scenario}
        self.pub_error.publish(tag(self, d))
        self.get_logger().error(error.get("text", str(error)))
        if error.get("traceback"):
            self.get_logger().error(error["traceback"])

    def _stamped_at(self, topic: str, t: float) -> dict | None:
        d = self.latest.get(topic)
        if d is None:
            return None
        st = d["header"]["stamp"]
        return d if abs(st["sec"] + st["nanosec"] * 1e-9 - t) < 1e-9 else None

    def frame(self, t: float):
        """The SensorFrame of sample time ``t``, or None while a stamped sample of ``t`` has not
        arrived (the simulator publishes every one before the /clock of ``t``, but DDS keeps no
        order across topics, so the clock may come first and waits for them here; a latch
        switch's message, unstamped, is published first, and none at all is an invalid
        channel)."""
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
        if not of_this_run(self, sc, C.SCENARIO):
            return
        log_scenario(self, sc["id"])
        try:
            cfg = reload_config(self, sc["config_file"])
        except Exception as exc:  # reported; the monitor then sees no confirmation
            self.get_logger().error(f"scenario {sc.get('id')}: {exc}")
            return
        self.scenario, self.scenario_index = sc["id"], int(sc["index"])
        self.reset(cfg)
        if not self.failed:
            self.announce(cfg, self.scenario)

    def announce(self, cfg, scenario: str | None) -> None:
        """This node's ready (its configuration report): at once, or, when it reads sensors,
        once each sensor subscription has matched the simulator's publisher (so no sample of the
        run can be missed)."""
        self.unannounced = (cfg, scenario)
        self.announce_when_matched()

    def announce_when_matched(self) -> None:
        if self.unannounced is None:
            return
        if any(sub.get_publisher_count() < 1 for sub in self.sensor_subs):
            return  # the timer tries again
        cfg, scenario = self.unannounced
        self.unannounced = None
        announce_config(self, cfg, scenario, self.pub_config)

    def on_clock(self, msg: Clock) -> None:
        t = seconds(msg.clock)
        if not self.started:
            # clocks of the previous scenario still queued are > 0; its t = 0 was processed
            # before the simulator moved on (lockstep), so a t = 0 clock starts this scenario
            if t > 1e-12 or self.scenario is None:
                return
            self.started = True
        if self.failed:
            return
        if t < self.last_clock - 1e-12:
            others = extra_publishers(self, {C.CLOCK: 1})
            self.report(
                N.run_error(
                    N.INTERFERENCE,
                    f"/clock went back from t = {self.last_clock:.6g} s to {t:.6g} s within a "
                    "scenario: another simulator publishes on this ROS domain"
                    + (f" ({'; '.join(others)})" if others else ""),
                    t=self.last_clock,
                )
            )
            return
        self.last_clock = t
        self.clock_t = t
        self.act(t)

    def act(self, t: float) -> None:
        """Step the sequencer on the /clock of ``t`` once its sensor frame is complete; publish
        its commands, then the heartbeat that lets the simulator go on."""
        if self.failed:
            return
        frame = self.frame(t)
        if frame is None:
            return
        self.clock_t = None
        try:
            commands = self.seq.step(frame)
            grant = self.seq.next_action(t)
        except SequencerError as exc:
            self.report(exc.to_dict())
            return
        for cmd in commands:  # checked, one per wing (GuardedSequencer)
            frame = scenario_frame(cmd.wing, self.scenario_index)
            self.pubs[cmd.wing].publish(Header(stamp=stamp(cmd.t), frame_id=frame))
            self.get_logger().info(
                f"commanded the {cmd.wing} wing at t = {t:.3f} s for {cmd.t:.3f} s"
            )
        if self.heartbeat:  # grant: the sequencer may act next at next_action
            beat = (grant, ",".join(sorted(self.seq.sent)))
            if beat != self.last_beat:  # a grant only changes when a release is due
                frame = scenario_frame(beat[1], self.scenario_index)
                self.pub_hb.publish(Header(stamp=stamp(min(beat[0], 1e9)), frame_id=frame))
                self.last_beat = beat


def main() -> None:
    raise SystemExit(run_node(ReleaseSequencer))


if __name__ == "__main__":
    main()
